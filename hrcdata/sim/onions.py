"""Irregular onion meshes (trimesh) and their PyBullet bodies.

Every onion is an icosphere with low-frequency radial noise, slightly elongated along
its axis, so no two look alike. A blemished onion carries dark patches on one side
only: a second visual link (fixed joint) made of the surface faces around one
direction, pushed out by a millimetre. Lying on the belt with that side down, the
blemish is hidden; it shows when the onion is turned during inspection.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class OnionShape:
    """A generated onion: mesh files and what the simulator needs to know about it."""

    mesh_path: str
    blemish_path: str | None          # None for an unblemished onion
    blemish_direction: tuple[float, float, float] | None  # unit vector, onion frame
    vertices: np.ndarray              # [N, 3] onion frame, for resting height / grasp
    color: tuple[float, float, float, float]

    @property
    def blemished(self) -> bool:
        return self.blemish_path is not None


ONION_SKIN_COLORS = ((0.80, 0.62, 0.36), (0.74, 0.52, 0.30), (0.85, 0.70, 0.45), (0.62, 0.30, 0.28))
BLEMISH_COLOR = (0.16, 0.11, 0.05, 1.0)


def onion_vertices_and_faces(rng: np.random.Generator, radius: float) -> tuple[np.ndarray, np.ndarray]:
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    unit = np.asarray(sphere.vertices)
    # Low-frequency radial noise: a few random plane waves over the sphere.
    bump = np.zeros(len(unit))
    for _ in range(4):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        bump += rng.uniform(0.02, 0.05) * np.sin(rng.uniform(1.5, 3.0) * unit @ direction + rng.uniform(0, 2 * np.pi))
    # Onion-like: elongated along z and a little pointed at the top.
    elongation = rng.uniform(1.05, 1.25)
    taper = 1.0 + rng.uniform(0.0, 0.12) * np.clip(unit[:, 2], 0, None) ** 2
    scale = np.stack([np.ones(len(unit)), np.ones(len(unit)), np.full(len(unit), elongation) * taper], axis=1)
    vertices = unit * scale * (radius * (1.0 + bump))[:, None]
    return vertices, np.asarray(sphere.faces)


def blemish_patch(vertices: np.ndarray, faces: np.ndarray, direction: np.ndarray,
                  rng: np.random.Generator) -> trimesh.Trimesh:
    """Dark patches: faces around `direction` (and 1-2 satellites), offset outward 1 mm."""
    unit = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    centres = [direction]
    for _ in range(rng.integers(1, 3)):
        d = direction + rng.normal(scale=0.35, size=3)
        centres.append(d / np.linalg.norm(d))
    keep = np.zeros(len(vertices), dtype=bool)
    for k, c in enumerate(centres):
        cos_limit = np.cos(np.deg2rad(rng.uniform(22, 35) if k == 0 else rng.uniform(10, 18)))
        keep |= unit @ c > cos_limit
    face_mask = keep[faces].all(axis=1)
    patch = trimesh.Trimesh(vertices + unit * 0.001, faces[face_mask], process=False)
    patch.remove_unreferenced_vertices()
    return patch


def make_onion_shape(directory: str, index: int, blemished: bool, rng: np.random.Generator,
                     radius_range=(0.032, 0.042)) -> OnionShape:
    """Generate one onion, write its .obj files into `directory` and describe it."""
    radius = rng.uniform(*radius_range)
    vertices, faces = onion_vertices_and_faces(rng, radius)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh_path = os.path.join(directory, f"onion_{index:03d}.obj")
    mesh.export(mesh_path)
    skin = np.asarray(ONION_SKIN_COLORS[rng.integers(len(ONION_SKIN_COLORS))]) * rng.uniform(0.92, 1.05)
    color = (*np.clip(skin, 0, 1).tolist(), 1.0)
    blemish_path, direction = None, None
    if blemished:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        patch = blemish_patch(vertices, faces, d, rng)
        blemish_path = os.path.join(directory, f"onion_{index:03d}_blemish.obj")
        patch.export(blemish_path)
        direction = tuple(float(x) for x in d)
    return OnionShape(mesh_path, blemish_path, direction, vertices.astype(np.float64), color)


def create_onion_body(pb, shape: OnionShape, client: int) -> int:
    """A PyBullet body for the onion (mass 0: moved kinematically), blemish as a fixed link."""
    visual = pb.createVisualShape(pb.GEOM_MESH, fileName=shape.mesh_path, rgbaColor=shape.color,
                                  specularColor=[0.1, 0.1, 0.1], physicsClientId=client)
    collision = pb.createCollisionShape(pb.GEOM_MESH, fileName=shape.mesh_path, physicsClientId=client)
    if not shape.blemished:
        return pb.createMultiBody(0, collision, visual, [0, 0, -5], physicsClientId=client)
    blemish_visual = pb.createVisualShape(pb.GEOM_MESH, fileName=shape.blemish_path, rgbaColor=BLEMISH_COLOR,
                                          specularColor=[0, 0, 0], physicsClientId=client)
    return pb.createMultiBody(
        0, collision, visual, [0, 0, -5],
        linkMasses=[0], linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[blemish_visual],
        linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]], linkInertialFramePositions=[[0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]], linkParentIndices=[0], linkJointTypes=[pb.JOINT_FIXED],
        linkJointAxis=[[0, 0, 1]], physicsClientId=client)
