"""The assembly parts as textured trimesh geometry: boxes whose faces carry AprilTag
36h11 tags (`cv2.aruco.generateImageMarker`), and the screws.

A part's texture is one atlas (PyBullet gives a body one texture): every face gets a
region of it at `PIXELS_PER_M`, wood-coloured with a faint grain, and each tag is
drawn into its face's region with a white quiet zone of one tag cell. The mesh has
four vertices per face (so each face has UVs of its own), built as a
`trimesh.Trimesh` and written as OBJ; its collision shape is the box. Texture v runs up
the image (OBJ), a face's "down" axis down it (`config.FACE_AXES`), so the marker
image's top-left corner lands where `config.tag_corners` says.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import trimesh

from hrcdata.sim.cells.assembly.config import (FACE_AXES, FACES, SCREW_LENGTH_M, SCREW_RADIUS_M, TAG_FAMILY,
                                               PartSpec, TagPlacement, tag_ids)

PIXELS_PER_M = 1600.0   # 16 texels a centimetre: a 4 cm tag's cell is 8 texels
ATLAS_MAX_WIDTH = 2048
TAG_CELLS = 8           # a 36h11 marker with its one-cell black border


def tag_dictionary():
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, TAG_FAMILY))


def face_extent(part: PartSpec, face: str) -> tuple[float, float]:
    """Half sizes of a face along its right and down axes."""
    _, r, d = (np.abs(np.asarray(a, float)) for a in FACE_AXES[face])
    half = np.asarray(part.half)
    return float(r @ half), float(d @ half)


def _pack(sizes: list[tuple[int, int]]) -> tuple[list[tuple[int, int]], int, int]:
    """Shelf packing of (w, h) rectangles: their top-left corners and the atlas size."""
    order = sorted(range(len(sizes)), key=lambda i: -sizes[i][1])
    origins = [(0, 0)] * len(sizes)
    x = y = shelf = width = 0
    for i in order:
        w, h = sizes[i]
        if x and x + w > ATLAS_MAX_WIDTH:
            x, y, shelf = 0, y + shelf, 0
        origins[i] = (x, y)
        x += w
        shelf = max(shelf, h)
        width = max(width, x)
    return origins, width, y + shelf


def part_texture(part: PartSpec, rng: np.random.Generator, ids=None) -> tuple[np.ndarray, dict]:
    """(RGB atlas, face -> (x0, y0, w, h) in atlas pixels) of a part, its tags drawn in;
    ids: the id of each of its tags (default: `config.tag_ids`)."""
    ppm = PIXELS_PER_M
    sizes = []
    for face in FACES:
        hr, hd = face_extent(part, face)
        sizes.append((max(2, int(round(2 * hr * ppm))), max(2, int(round(2 * hd * ppm)))))
    origins, W, H = _pack(sizes)
    wood = np.asarray(part.color) * 255
    # A faint grain along the atlas rows: wood, not a flat colour (nothing a tag detector keys on).
    grain = 1.0 + 0.05 * np.sin(np.arange(H)[:, None] * 0.37 + rng.uniform(0, 6)) + rng.normal(0, 0.02, (H, W))
    atlas = np.clip(grain[..., None] * wood, 0, 255).astype(np.uint8)
    regions = {face: (*origins[k], *sizes[k]) for k, face in enumerate(FACES)}
    dictionary = tag_dictionary()
    if ids is None:
        table = tag_ids()
        ids = [table[(part.name, k)] for k in range(len(part.tags))]
    for k, tag in enumerate(part.tags):
        x0, y0, w, h = regions[tag.face]
        side = int(round(tag.size_m * ppm / TAG_CELLS)) * TAG_CELLS
        if abs(side - tag.size_m * ppm) > 0.01:
            raise ValueError(f"{part.name}: a {tag.size_m} m tag is not a whole number of {TAG_CELLS}-texel cells "
                             f"at {ppm} texels a metre")
        marker = cv2.aruco.generateImageMarker(dictionary, int(ids[k]), side, borderBits=1)
        cu = x0 + w / 2 + tag.centre[0] * ppm
        cv = y0 + h / 2 + tag.centre[1] * ppm
        u0, v0 = int(round(cu - side / 2)), int(round(cv - side / 2))
        quiet = side // TAG_CELLS
        qu0, qv0 = max(x0, u0 - quiet), max(y0, v0 - quiet)
        qu1, qv1 = min(x0 + w, u0 + side + quiet), min(y0 + h, v0 + side + quiet)
        atlas[qv0:qv1, qu0:qu1] = 255
        atlas[v0:v0 + side, u0:u0 + side] = marker[..., None]
    return atlas, regions


def part_mesh(part: PartSpec, regions: dict, atlas_size: tuple[int, int]) -> trimesh.Trimesh:
    """The part's box, four vertices a face, UV-mapped onto its atlas regions."""
    W, H = atlas_size
    half = np.asarray(part.half)
    vertices, uv, faces = [], [], []
    for face in FACES:
        n, r, d = (np.asarray(a, float) for a in FACE_AXES[face])
        hr, hd = face_extent(part, face)
        centre = n * (np.abs(n) @ half)
        x0, y0, w, h = regions[face]
        base = len(vertices)
        # top-left, top-right, bottom-right, bottom-left as the texture shows the face
        for sr, sd in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            vertices.append(centre + sr * hr * r + sd * hd * d)
            col = x0 + (sr + 1) / 2 * w
            row = y0 + (sd + 1) / 2 * h
            uv.append((col / W, 1.0 - row / H))
        # Counter-clockwise seen from outside (right to the right, down downwards).
        faces += [(base, base + 3, base + 2), (base, base + 2, base + 1)]
    mesh = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), visual=trimesh.visual.TextureVisuals(uv=np.asarray(uv)),
                           process=False)
    return mesh


def write_obj(mesh: trimesh.Trimesh, path: str) -> str:
    """The mesh as OBJ with its UVs and normals, without a material file (the texture is
    loaded on its own, `pb.loadTexture`)."""
    text = trimesh.exchange.obj.export_obj(mesh, include_normals=True, include_texture=True, return_texture=False,
                                           mtl_name="unused.mtl")
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("mtllib", "usemtl"))) + "\n"
    with open(path, "w") as f:
        f.write(text)
    return path


def _textured_body(pb, client: int, part: PartSpec, directory: str, rng: np.random.Generator, ids=None,
                   collision: bool = True) -> int:
    atlas, regions = part_texture(part, rng, ids)
    texture_path = os.path.join(directory, f"{part.name}.png")
    cv2.imwrite(texture_path, cv2.cvtColor(atlas, cv2.COLOR_RGB2BGR))
    mesh_path = write_obj(part_mesh(part, regions, (atlas.shape[1], atlas.shape[0])),
                          os.path.join(directory, f"{part.name}.obj"))
    visual = pb.createVisualShape(pb.GEOM_MESH, fileName=mesh_path, rgbaColor=[1, 1, 1, 1], specularColor=[0.05] * 3,
                                  physicsClientId=client)
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(part.half), physicsClientId=client) if collision else -1
    uid = pb.createMultiBody(0, shape, visual, [0, 0, -5], physicsClientId=client)
    texture = pb.loadTexture(texture_path, physicsClientId=client)
    pb.changeVisualShape(uid, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return uid


def create_part_body(pb, client: int, part: PartSpec, directory: str, rng: np.random.Generator) -> int:
    """A static (mass 0) textured body of the part with its box as collision shape."""
    return _textured_body(pb, client, part, directory, rng)


def create_tag_plate(pb, client: int, tag_id: int, size_m: float, directory: str, name: str) -> int:
    """A thin white plate (frame at its centre, face +z) carrying one tag."""
    margin = size_m / TAG_CELLS * 1.5
    plate = PartSpec(name, "plate", (size_m / 2 + margin, size_m / 2 + margin, 0.003),
                     (TagPlacement("+z", (0.0, 0.0), size_m),), color=(0.95, 0.95, 0.93))
    return _textured_body(pb, client, plate, directory, np.random.default_rng(0), ids=[tag_id], collision=False)


def create_screw_body(pb, client: int, directory: str, index: int) -> int:
    """A screw: a trimesh cylinder (axis along z, centre at its middle) with a head."""
    shank = trimesh.creation.cylinder(radius=SCREW_RADIUS_M, height=SCREW_LENGTH_M, sections=12)
    head = trimesh.creation.cylinder(radius=SCREW_RADIUS_M * 1.9, height=0.004, sections=12)
    head.apply_translation([0, 0, SCREW_LENGTH_M / 2])
    mesh = trimesh.util.concatenate([shank, head])
    path = os.path.join(directory, f"screw_{index}.obj")
    mesh.export(path, file_type="obj", include_texture=False)
    visual = pb.createVisualShape(pb.GEOM_MESH, fileName=path, rgbaColor=[0.62, 0.63, 0.66, 1], specularColor=[0.3] * 3,
                                  physicsClientId=client)
    collision = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=SCREW_RADIUS_M * 1.9, height=SCREW_LENGTH_M,
                                        physicsClientId=client)
    return pb.createMultiBody(0, collision, visual, [0, 0, -5], physicsClientId=client)
