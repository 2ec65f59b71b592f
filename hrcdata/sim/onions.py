"""Irregular, textured onion meshes (trimesh) and their PyBullet bodies.

Every onion is an icosphere with low-frequency radial noise, slightly elongated along
its axis, so no two look alike. Its skin is a seeded texture (`onion_skin_texture`:
longitudinal streaks and veins running pole to pole, colour varying around the onion
and darker towards neck and root), written as a PNG next to the mesh and mapped by
spherical UVs about the onion's axis (`spherical_uvs`). A blemished onion carries dark
patches on one side only: a second visual link (fixed joint) made of the surface faces
around one direction (`OnionShape.blemish_direction`, published as ground truth),
pushed out by a millimetre. Lying on the belt with that side down, the blemish is
hidden; it shows when the onion is turned during inspection.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np
import trimesh


@dataclass(frozen=True)
class OnionShape:
    """A generated onion: mesh files and what the simulator needs to know about it."""

    mesh_path: str
    texture_path: str                 # PNG skin, mapped by `uvs`
    faces: np.ndarray                 # [F, 3] vertex indices
    uvs: np.ndarray                   # [N, 2] texture coordinates per vertex
    normals: np.ndarray               # [N, 3] vertex normals
    blemish_path: str | None          # None for an unblemished onion
    blemish_direction: tuple[float, float, float] | None  # unit vector, onion frame
    vertices: np.ndarray              # [N, 3] onion frame, for resting height / grasp
    color: tuple[float, float, float, float]

    @property
    def blemished(self) -> bool:
        return self.blemish_path is not None


ONION_SKIN_COLORS = ((0.80, 0.62, 0.36), (0.74, 0.52, 0.30), (0.85, 0.70, 0.45), (0.62, 0.30, 0.28))
BLEMISH_COLOR = (0.16, 0.11, 0.05, 1.0)
TEXTURE_SIZE = (64, 128)  # rows (pole to pole), columns (half way round, mirrored)


def spherical_uvs(vertices: np.ndarray) -> np.ndarray:
    """Texture coordinates about the onion's (z) axis: u = |azimuth| / pi, v = polar angle / pi.

    The azimuth is folded (u runs 0 -> 1 -> 0 around the onion, the texture mirrored
    on the far half), so no face straddles a seam where u jumps from 1 back to 0.
    """
    unit = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    u = np.abs(np.arctan2(unit[:, 1], unit[:, 0])) / np.pi
    v = np.arccos(np.clip(unit[:, 2], -1.0, 1.0)) / np.pi
    return np.stack([u, v], axis=1)


def onion_skin_texture(rng: np.random.Generator, color, size=TEXTURE_SIZE) -> np.ndarray:
    """An RGB uint8 onion skin: streaks and veins along v (pole to pole), colour variation.

    Columns are positions around the onion, rows run from one pole to the other, so
    constant-column lines are the skin's longitudinal veins.
    """
    rows, cols = size
    u = np.linspace(0.0, 1.0, cols)
    v = np.linspace(0.0, 1.0, rows)[:, None]
    # Broad bands of lighter and darker skin around the onion.
    shade = np.zeros(cols)
    for _ in range(3):
        shade += rng.uniform(0.04, 0.09) * np.sin(2 * np.pi * rng.uniform(1.0, 4.0) * u + rng.uniform(0, 2 * np.pi))
    # Fine streaks: random per-column brightness, smoothed a little, plus a few dark veins.
    streaks = cv2.GaussianBlur(rng.normal(0.0, 0.09, (1, cols)).astype(np.float32), (5, 1), 0)[0]
    veins = np.zeros(cols)
    for c in rng.choice(cols, size=rng.integers(6, 11), replace=False):
        veins[c] -= rng.uniform(0.18, 0.35)
    veins = np.convolve(veins, [0.35, 1.0, 0.35], mode="same")
    # Darker, redder neck and root; a little blotchiness along each vein.
    poles = 0.25 * (np.abs(2 * v - 1) ** 3)
    blotch = cv2.GaussianBlur(rng.normal(0.0, 0.06, (rows, cols)).astype(np.float32), (0, 0), 2.0)
    brightness = 1.0 + shade + streaks + veins + blotch - poles
    tint = np.array([1.0, 0.93, 0.85]) * np.asarray(color[:3])
    rgb = brightness[..., None] * tint + (poles[..., None] * np.array([0.10, 0.0, -0.02]))
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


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


# Widest an onion may be across its equator: the Panda's fingers open 80 mm, and an
# onion lying any way up has a horizontal direction across its equator to grasp along.
MAX_EQUATORIAL_RADIUS = 0.0365


def make_onion_shape(directory: str, index: int, blemished: bool, rng: np.random.Generator,
                     radius_range=(0.031, 0.038)) -> OnionShape:
    """Generate one onion, write its .obj files into `directory` and describe it."""
    radius = rng.uniform(*radius_range)
    vertices, faces = onion_vertices_and_faces(rng, radius)
    equatorial = float(np.linalg.norm(vertices[:, :2], axis=1).max())
    if equatorial > MAX_EQUATORIAL_RADIUS:
        vertices[:, :2] *= MAX_EQUATORIAL_RADIUS / equatorial
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh_path = os.path.join(directory, f"onion_{index:03d}.obj")
    mesh.export(mesh_path)
    skin = np.asarray(ONION_SKIN_COLORS[rng.integers(len(ONION_SKIN_COLORS))]) * rng.uniform(0.92, 1.05)
    color = (*np.clip(skin, 0, 1).tolist(), 1.0)
    texture_path = os.path.join(directory, f"onion_{index:03d}_skin.png")
    cv2.imwrite(texture_path, cv2.cvtColor(onion_skin_texture(rng, color), cv2.COLOR_RGB2BGR))
    blemish_path, direction = None, None
    if blemished:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        patch = blemish_patch(vertices, faces, d, rng)
        blemish_path = os.path.join(directory, f"onion_{index:03d}_blemish.obj")
        patch.export(blemish_path)
        direction = tuple(float(x) for x in d)
    return OnionShape(mesh_path, texture_path, np.asarray(faces), spherical_uvs(vertices),
                      np.asarray(mesh.vertex_normals, dtype=np.float64), blemish_path, direction,
                      vertices.astype(np.float64), color)


def create_onion_body(pb, shape: OnionShape, client: int) -> int:
    """A PyBullet body for the onion (mass 0: moved kinematically) with its skin texture,
    blemish as a fixed link."""
    uid = _onion_multibody(pb, shape, client)
    texture = pb.loadTexture(shape.texture_path, physicsClientId=client)
    # The texture carries the colour; white keeps TinyRenderer from tinting it twice.
    pb.changeVisualShape(uid, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return uid


def _onion_multibody(pb, shape: OnionShape, client: int) -> int:
    visual = pb.createVisualShape(pb.GEOM_MESH, vertices=shape.vertices.tolist(), indices=shape.faces.ravel().tolist(),
                                  uvs=shape.uvs.tolist(), normals=shape.normals.tolist(), rgbaColor=shape.color,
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
