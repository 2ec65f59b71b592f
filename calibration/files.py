"""Hand-eye pose files (JSON) and calibration files (YAML), as DESIGN.md fixes them.

Pose file: {"setup": "eye-to-hand" | "eye-in-hand", "pairs": [{"T_base_gripper": 4x4,
"T_camera_target": 4x4}, ...]}, nested lists, metres.

Calibration file:

    base_frame: panda_link0
    cameras:
      cam_robot:
        setup: eye-to-hand
        T_base_camera: [[...], [...], [...], [0, 0, 0, 1]]   # T_gripper_camera for eye-in-hand
        gripper_frame: panda_hand                              # eye-in-hand only
        method: tsai
        residuals: {rotation_rms_deg: ..., translation_rms_m: ..., reprojection_rms_mrad: ..., n_pairs: ...}
        width: 320
        height: 240
        distortion_model: plumb_bob
        K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
        D: [k1, k2, p1, p2, k3]
        R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        P: [[fx, 0, cx, 0], [0, fy, cy, 0], [0, 0, 1, 0]]

The camera_info fields are there when the intrinsics are known. The reader takes K, R
and P as nested or flat (camera_info order) lists. Files are data: `yaml.safe_load`.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from hrcdata.calibration.handeye import HandEyeData, PosePair, check_rigid_transform, check_setup
from hrcdata.errors import BadInputError
from hrcdata.fileio import read_yaml_document, write_text_atomically
from hrcdata.geometry import CameraIntrinsics

# A calibration whose focal length or principal point is this far (relative / pixels)
# from a recording's camera_info was made for another camera (or another zoom).
FOCAL_TOLERANCE = 0.05
PRINCIPAL_POINT_TOLERANCE_PX = 0.05  # of the image width


# ----------------------------------------------------------------------------- pose files
def read_pose_file(path: str | os.PathLike) -> HandEyeData:
    """Pose pairs of a hand-eye pose file, checked (see HandEyeData); one BadInputError
    line for anything unusable."""
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise BadInputError(f"{where}: no such pose file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(f"{where}: cannot read the pose file ({err})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise BadInputError(f"{where}: not JSON ({err.msg} at line {err.lineno}); a pose file is "
                            '{"setup": ..., "pairs": [{"T_base_gripper": 4x4, "T_camera_target": 4x4}, ...]}') from None
    if not isinstance(doc, dict) or "setup" not in doc or "pairs" not in doc:
        raise BadInputError(f'{where}: a pose file is a JSON object with "setup" and "pairs"')
    setup = check_setup(doc["setup"], where)
    if not isinstance(doc["pairs"], list):
        raise BadInputError(f'{where}: "pairs" must be a list of {{"T_base_gripper", "T_camera_target"}} objects')
    pairs = []
    for k, pair in enumerate(doc["pairs"]):
        if not isinstance(pair, dict) or not {"T_base_gripper", "T_camera_target"} <= set(pair):
            raise BadInputError(f'{where}: pair {k} must have "T_base_gripper" and "T_camera_target"')
        pairs.append(PosePair(check_rigid_transform(pair["T_base_gripper"], f"{where}: pair {k} T_base_gripper"),
                              check_rigid_transform(pair["T_camera_target"], f"{where}: pair {k} T_camera_target")))
    return HandEyeData(setup, tuple(pairs), source=where)


def write_pose_file(path: str | os.PathLike, data: HandEyeData) -> Path:
    doc = {"setup": data.setup, "pairs": [{"T_base_gripper": np.asarray(p.T_base_gripper).tolist(),
                                           "T_camera_target": np.asarray(p.T_camera_target).tolist()} for p in data.pairs]}
    return write_text_atomically(path, json.dumps(doc, indent=1) + "\n")


# ----------------------------------------------------------------------------- calibration files
@dataclass(frozen=True)
class CameraCalibration:
    """One camera's entry: its extrinsic (T_base_camera, or T_gripper_camera on a wrist),
    how it was found, and its intrinsics when known."""

    setup: str
    transform: np.ndarray
    method: str
    residuals: dict = field(default_factory=dict)
    intrinsics: CameraIntrinsics | None = None
    gripper_frame: str | None = None

    def __post_init__(self):
        check_setup(self.setup)
        object.__setattr__(self, "transform", check_rigid_transform(self.transform, f"{self.transform_key}"))

    @property
    def transform_key(self) -> str:
        return "T_base_camera" if self.setup == "eye-to-hand" else "T_gripper_camera"


@dataclass(frozen=True)
class Calibration:
    """A calibration file: the robot base frame and one entry per camera."""

    base_frame: str
    cameras: dict[str, CameraCalibration]
    source: str = "calibration"

    def camera(self, name: str, intrinsics: CameraIntrinsics | None = None) -> CameraCalibration:
        """The entry for `name`, checked against the intrinsics a recording publishes for
        it (same resolution, focal length within 5 %): a calibration made for another
        camera or resolution is refused in one line."""
        if name not in self.cameras:
            raise BadInputError(f"{self.source}: no camera {name!r} (it has {', '.join(sorted(self.cameras)) or 'none'}); "
                                "calibrate that camera, or pass the right calibration file")
        entry = self.cameras[name]
        known = entry.intrinsics
        if intrinsics is not None and known is not None:
            check_same_camera(known, intrinsics, f"{self.source}: camera {name!r}")
        return entry


def check_same_camera(calibrated: CameraIntrinsics, seen: CameraIntrinsics, where: str) -> None:
    if (calibrated.width, calibrated.height) != (seen.width, seen.height):
        raise BadInputError(f"{where} was calibrated at {calibrated.width}x{calibrated.height} but the images are "
                            f"{seen.width}x{seen.height}; calibrate at the recording's resolution")
    focal = max(abs(calibrated.fx / seen.fx - 1), abs(calibrated.fy / seen.fy - 1))
    centre = max(abs(calibrated.cx - seen.cx), abs(calibrated.cy - seen.cy)) / seen.width
    if focal > FOCAL_TOLERANCE or centre > PRINCIPAL_POINT_TOLERANCE_PX:
        raise BadInputError(f"{where}: its intrinsics (fx {calibrated.fx:.1f}, cx {calibrated.cx:.1f}) do not match the "
                            f"recording's camera_info (fx {seen.fx:.1f}, cx {seen.cx:.1f}); it is another camera's calibration")


def _plain(value):
    """numpy and tuples -> plain lists / floats, so the YAML has no python tags."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return value


def calibration_to_yaml(calibration: Calibration) -> str:
    cameras = {}
    for name, cam in calibration.cameras.items():
        entry = {"setup": cam.setup, cam.transform_key: cam.transform, "method": cam.method, "residuals": cam.residuals}
        if cam.gripper_frame:
            entry["gripper_frame"] = cam.gripper_frame
        k = cam.intrinsics
        if k is not None:
            entry.update(width=k.width, height=k.height, distortion_model="plumb_bob", K=k.K, D=list(k.distortion),
                         R=np.eye(3), P=k.P)
        cameras[name] = entry
    return yaml.safe_dump(_plain({"base_frame": calibration.base_frame, "cameras": cameras}), sort_keys=False,
                          default_flow_style=None)


def write_calibration(path: str | os.PathLike, calibration: Calibration) -> Path:
    return write_text_atomically(path, calibration_to_yaml(calibration))


def _matrix(value, shape, where: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadInputError(f"{where}: not a matrix of numbers") from None
    if m.size != math.prod(shape) or not np.isfinite(m).all():
        raise BadInputError(f"{where}: must hold {shape[0]}x{shape[1]} finite numbers")
    return m.reshape(shape)


def _intrinsics(entry: dict, where: str) -> CameraIntrinsics | None:
    if "K" not in entry:
        return None
    for key in ("width", "height"):
        if not isinstance(entry.get(key), int):
            raise BadInputError(f"{where}: has K but no integer {key}")
    K = _matrix(entry["K"], (3, 3), f"{where} K")
    D = entry.get("D") or []
    if not isinstance(D, list) or len(D) > 8:
        raise BadInputError(f"{where}: D must be a list of at most 8 distortion coefficients")
    if len(D) > 5 and any(abs(float(d)) > 0 for d in D[5:]):
        raise BadInputError(f"{where}: only plumb_bob distortion (5 coefficients) is supported")
    try:
        return CameraIntrinsics.from_K(K, entry["width"], entry["height"], [float(d) for d in D[:5]])
    except ValueError as err:
        raise BadInputError(f"{where}: {err}") from None


def read_calibration(path: str | os.PathLike) -> Calibration:
    """A calibration file, checked; one BadInputError line for anything unusable."""
    where = str(path)
    doc = read_yaml_document(path, "no such calibration file", "not a readable YAML calibration file")
    if not isinstance(doc, dict) or not isinstance(doc.get("base_frame"), str) or not isinstance(doc.get("cameras"), dict):
        raise BadInputError(f"{where}: a calibration file has base_frame (a frame name) and cameras: {{NAME: ...}}")
    cameras = {}
    for name, entry in doc["cameras"].items():
        at = f"{where}: camera {name!r}"
        if not isinstance(entry, dict):
            raise BadInputError(f"{at}: must be a mapping")
        keys = [k for k in ("T_base_camera", "T_gripper_camera") if k in entry]
        if len(keys) != 1:
            raise BadInputError(f"{at}: needs exactly one of T_base_camera (fixed camera) or T_gripper_camera (wrist)")
        setup = "eye-to-hand" if keys[0] == "T_base_camera" else "eye-in-hand"
        if entry.get("setup", setup) != setup:
            raise BadInputError(f"{at}: setup {entry.get('setup')!r} does not go with {keys[0]}")
        transform = check_rigid_transform(entry[keys[0]], f"{at} {keys[0]}")
        residuals = entry.get("residuals") or {}
        if not isinstance(residuals, dict):
            raise BadInputError(f"{at}: residuals must be a mapping")
        cameras[str(name)] = CameraCalibration(setup, transform, str(entry.get("method", "unknown")), residuals,
                                               _intrinsics(entry, at), entry.get("gripper_frame"))
    if not cameras:
        raise BadInputError(f"{where}: lists no cameras")
    return Calibration(doc["base_frame"], cameras, source=where)
