"""Ground truth for the perception benchmarks, from a recording's /groundtruth topics.

Shared by tools/bench_localisation.py and tools/bench_tracking.py (not part of the
library). Boxes come from projecting each ground-truth onion as a sphere of nominal
radius (ONION_RADIUS_M; the cell's onions are 3.2-4.2 cm, elongated up to 25 %, so
these boxes are a few pixels off the true silhouette, as a detector's are) with the
camera pose and K of /groundtruth/cameras. Whether an onion is visible is read off the
recorded depth: among its disc's pixels with depth, the share that lie at the onion
(within r + 5 cm of its centre's depth) rather than well in front of it (an occluder).
Needs /groundtruth/objects and /groundtruth/cameras, which any hrcdata cell publishes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.geometry import CameraIntrinsics, invert_transform, transform_points

ONION_RADIUS_M = 0.038
ON_BELT = ("on_belt", "returned_to_belt")
_SPHERE = None


def _sphere_points(n: int = 400) -> np.ndarray:
    global _SPHERE
    if _SPHERE is None:
        k = np.arange(n) + 0.5
        polar, azimuth = np.arccos(1 - 2 * k / n), np.pi * (1 + 5 ** 0.5) * k
        _SPHERE = np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)])
    return _SPHERE


@dataclass(frozen=True)
class TrueObject:
    object_id: str
    status: str
    position_world: np.ndarray
    box: tuple[float, float, float, float]   # projected sphere, clipped to the image
    visible_share: float                     # NaN when no pixel of its disc has depth
    depth_pixels: int


def read_groundtruth(recording) -> dict[int, dict]:
    """stamp_ns -> {"objects": [...], "cameras": {...}} of every tick."""
    by_stamp: dict[int, dict] = {}
    for gt in recording.groundtruth(["objects", "cameras"]):
        by_stamp.setdefault(gt.stamp_ns, {})[gt.key] = gt.data
    return by_stamp


def project_objects(objects, camera_truth: dict, depth_m: np.ndarray, radius: float = ONION_RADIUS_M) -> list[TrueObject]:
    """Every ground-truth object whose projected sphere lies in the image."""
    T_camera_world = invert_transform(np.asarray(camera_truth["T_world_camera"]))
    K = CameraIntrinsics.from_K(camera_truth["K"], camera_truth["width"], camera_truth["height"])
    h, w = depth_m.shape
    out = []
    for obj in objects:
        centre = transform_points(T_camera_world, np.asarray(obj["position"]))
        if centre[2] <= radius + 0.05:
            continue
        uv = K.project(centre + radius * _sphere_points())
        u0, v0 = uv.min(axis=0)
        u1, v1 = uv.max(axis=0)
        if u1 < 0 or v1 < 0 or u0 > w - 1 or v0 > h - 1:
            continue
        box = (max(u0, -0.5), max(v0, -0.5), min(u1, w - 0.5), min(v1, h - 0.5))
        if (box[2] - box[0]) < 0.6 * (u1 - u0) or (box[3] - box[1]) < 0.6 * (v1 - v0):
            continue  # mostly outside the image
        cu, cv = K.project(centre)
        r_px = 0.6 * 0.5 * (u1 - u0)
        r0, r1 = max(int(cv - r_px), 0), min(int(cv + r_px) + 2, h)
        c0, c1 = max(int(cu - r_px), 0), min(int(cu + r_px) + 2, w)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (cc - cu) ** 2 + (rr - cv) ** 2 <= r_px ** 2
        depths = depth_m[r0:r1, c0:c1][disc]
        depths = depths[np.isfinite(depths)]
        at_object = np.abs(depths - centre[2]) < radius + 0.05
        in_front = depths < centre[2] - radius - 0.05
        n = int(at_object.sum() + in_front.sum())
        out.append(TrueObject(obj["id"], obj["status"], np.asarray(obj["position"], float), tuple(float(b) for b in box),
                              float(at_object.sum() / n) if n else float("nan"), n))
    return out


class InstanceIds:
    """Ground-truth track ids: one per object, and a new one each time the object jumps
    (the cell puts an onion that reaches the belt's end back at its start: for a
    tracker that is a new object, not the old one moved 2 m in a frame)."""

    def __init__(self, max_step_m: float = 0.3):
        self.max_step_m = max_step_m
        self._last: dict[str, np.ndarray] = {}
        self._ids: dict[str, int] = {}
        self._next = 1

    def __call__(self, object_id: str, position_world: np.ndarray) -> int:
        last = self._last.get(object_id)
        if last is None or np.linalg.norm(position_world - last) > self.max_step_m:
            self._ids[object_id], self._next = self._next, self._next + 1
        self._last[object_id] = position_world
        return self._ids[object_id]


def recordings_or_record(paths: list[str], out_dir: Path, seed: int, episodes: int, seconds: float,
                         extra: tuple[str, ...] = ()) -> list[Path]:
    """The given recordings, or `hrcdata record sorting` ones made now (held-out seeds)."""
    if paths:
        return [Path(p) for p in paths]
    out_dir.mkdir(parents=True, exist_ok=True)
    hrcdata = Path(sys.executable).with_name("hrcdata")
    subprocess.run([str(hrcdata), "record", "sorting", "--episodes", str(episodes), "--seconds", str(seconds), "--seed",
                    str(seed), "--out", str(out_dir), "--quiet", *extra], check=True, stdout=subprocess.DEVNULL)
    return sorted(out_dir.glob("*.mcap"))


def recording_arguments(doc: str, episodes: int, seconds: float, seed: int) -> argparse.ArgumentParser:
    """The benchmarks' common options: recordings to read, or what to record."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("recordings", nargs="*", help="recordings to use (default: record new ones)")
    parser.add_argument("--episodes", type=int, default=episodes)
    parser.add_argument("--seconds", type=float, default=seconds)
    parser.add_argument("--seed", type=int, default=seed, help="recording seed (held out: not used by any test)")
    return parser
