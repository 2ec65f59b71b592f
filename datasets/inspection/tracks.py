"""tracks.parquet (DESIGN.md "Perception outputs"), read, checked against its
recording, and drawn: boxes on the camera's image, localised objects in the base frame.

One row per detection per camera frame: stamp_ns (the image stamp), camera, track_id,
label, score, u0, v0, u1, v1 (pixels), x, y, z (metres in the base frame, NaN without
depth), frame (the base frame's name).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
import rerun as rr

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform, transform_points
from hrcdata.datasets.inspection import layout

TRACK_COLUMNS = ("stamp_ns", "camera", "track_id", "label", "score", "u0", "v0", "u1", "v1", "x", "y", "z", "frame")
_BOX = ("u0", "v0", "u1", "v1")
# A localised detection must project into its box, grown by this share of its size
# (and at least _MARGIN_PX): the point comes from depth inside the box.
_GROW, _MARGIN_PX = 0.5, 4.0
# Tracks are refused as another camera's when more than this share of their
# localised detections project outside their boxes.
_MISFIT_SHARE = 0.5


@dataclass(frozen=True)
class FrameDetections:
    """One camera frame's detections, as arrays ready to log."""

    boxes: np.ndarray   # [n, 4] u0, v0, u1, v1
    labels: tuple[str, ...]
    names: tuple[str, ...]  # "#<track id> <label>"
    points: np.ndarray  # [n, 3], NaN where not localised


@dataclass
class Tracks:
    """A checked tracks table; `rows_at(camera, stamp)` gives one frame's detections."""

    path: Path
    rows: pd.DataFrame

    def __post_init__(self):
        self._by_frame = {}
        for key, group in self.rows.groupby(["camera", "stamp_ns"], sort=False):
            labels = tuple(group["label"])
            self._by_frame[key] = FrameDetections(
                group[list(_BOX)].to_numpy(), labels, tuple(f"#{t} {label}" for t, label in zip(group["track_id"], labels)),
                group[["x", "y", "z"]].to_numpy())

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(sorted(self.rows["camera"].unique()))

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(sorted(self.rows["label"].unique()))

    @property
    def frame(self) -> str | None:
        frames = self.rows["frame"].unique()
        return str(frames[0]) if len(frames) else None

    def rows_at(self, camera: str, stamp_ns: int) -> FrameDetections | None:
        return self._by_frame.get((camera, int(stamp_ns)))

    def stamp_range(self) -> tuple[int, int] | None:
        stamps = self.rows["stamp_ns"]
        return (int(stamps.min()), int(stamps.max())) if len(stamps) else None


def _rows_of_recording(rows: pd.DataFrame, path: Path, recording: str | Path) -> pd.DataFrame:
    """A batch's tracks file (`hrcdata perceive A B ...`: its `recording` column names
    several) narrowed to the rows of `recording`, matched by path, else by file name."""
    names = rows["recording"].astype(str)
    held = sorted(names.unique())
    if len(held) <= 1:
        return rows   # one recording's tracks: check_tracks_fit judges whether they fit
    wanted = Path(recording)
    same_path = names.map(lambda n: Path(n).resolve() == wanted.resolve())
    keep = same_path if same_path.any() else names.map(lambda n: Path(n).name == wanted.name)
    if not keep.any():
        shown = ", ".join(Path(n).name for n in held[:3]) + (", ..." if len(held) > 3 else "")
        raise BadInputError(f"{path}: holds the tracks of {len(held)} recordings ({shown}), none of them {wanted}")
    if names[keep].nunique() > 1:
        raise BadInputError(f"{path}: several of its recordings are called {wanted.name}; pass the recording by "
                            f"the path the tracks name")
    return rows[keep]


def read_tracks(path: str | Path, recording: str | Path | None = None) -> Tracks:
    """Read and check a tracks.parquet file; bad input raises BadInputError (one line).
    With `recording`, a batch's file keeps only that recording's rows."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such tracks file")
    try:
        rows = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for corrupt files
        raise BadInputError(f"{path}: not a readable parquet file ({type(err).__name__}: {err})") from None
    missing = [c for c in TRACK_COLUMNS if c not in rows.columns]
    if missing:
        raise BadInputError(f"{path}: not a tracks file: it lacks the columns {missing} "
                            f"(tracks.parquet of `hrcdata perceive` has {', '.join(TRACK_COLUMNS)})")
    if recording is not None and "recording" in rows.columns:
        rows = _rows_of_recording(rows, path, recording)
    rows = rows.loc[:, list(TRACK_COLUMNS)].reset_index(drop=True)
    for col in ("stamp_ns", "track_id"):
        if not pd.api.types.is_integer_dtype(rows[col].dtype):
            raise BadInputError(f"{path}: column {col} must hold integers, it holds {rows[col].dtype}")
        rows[col] = rows[col].astype(np.int64)
    for col in ("score", *_BOX, "x", "y", "z"):
        try:
            rows[col] = rows[col].astype(np.float64)
        except (TypeError, ValueError):
            raise BadInputError(f"{path}: column {col} must hold numbers, it holds {rows[col].dtype}") from None
    for col in ("camera", "label", "frame"):
        rows[col] = rows[col].astype(str)
    box = rows[list(_BOX)].to_numpy()
    bad = ~np.isfinite(box).all(axis=1) | (box[:, 2] < box[:, 0]) | (box[:, 3] < box[:, 1])
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise BadInputError(f"{path}: row {k} has no box (u0, v0, u1, v1 = {box[k].tolist()}); "
                            f"a box needs finite corners with u1 >= u0 and v1 >= v0")
    if rows["frame"].nunique() > 1:
        raise BadInputError(f"{path}: its points are in several frames ({', '.join(sorted(rows['frame'].unique()))}); "
                            f"a tracks file has one base frame")
    if rows.duplicated(["camera", "stamp_ns", "track_id"]).any():
        raise BadInputError(f"{path}: a track id appears twice in one camera frame; the file is corrupt")
    return Tracks(path, rows)


def check_tracks_fit(tracks: Tracks, recording_path: Path, cameras: Mapping[str, CameraIntrinsics],
                     time_range: tuple[int, int] | None, camera_poses: Mapping[str, np.ndarray | None],
                     slack_ns: int) -> None:
    """Refuse tracks made from another recording or another camera, before any work.

    cameras: the recording's colour intrinsics; camera_poses: T_base_camera where known
    (static). Stamps must lie within the recording's time (widened by `slack_ns`); each
    localised detection, projected with the recording's camera pose and intrinsics,
    must land in or near its box."""
    where = f"{tracks.path} (tracks for {recording_path})"
    foreign = [c for c in tracks.cameras if c not in cameras]
    if foreign:
        raise BadInputError(f"{where}: camera {foreign[0]!r} is not in the recording (cameras: {', '.join(cameras)}); "
                            f"are these tracks of another recording?")
    span = tracks.stamp_range()
    if span and time_range and (span[1] < time_range[0] - slack_ns or span[0] > time_range[1] + slack_ns):
        raise BadInputError(f"{where}: its stamps ({span[0]}..{span[1]} ns) lie outside the recording's "
                            f"({time_range[0]}..{time_range[1]} ns); are these tracks of another recording?")
    for camera in tracks.cameras:
        rows = tracks.rows[tracks.rows["camera"] == camera]
        K = cameras[camera]
        box = rows[list(_BOX)].to_numpy()
        if (box[:, 2] > K.width + 1).any() or (box[:, 3] > K.height + 1).any() or (box[:, :2] < -1).any():
            raise BadInputError(f"{where}: boxes of camera {camera!r} reach outside its {K.width}x{K.height} image; "
                                f"are these tracks of another camera?")
        T_base_camera = camera_poses.get(camera)
        points = rows[["x", "y", "z"]].to_numpy()
        located = np.isfinite(points).all(axis=1)
        if T_base_camera is None or not located.any():
            continue
        in_camera = transform_points(invert_transform(T_base_camera), points[located])
        ahead = in_camera[:, 2] > 1e-3
        uv = np.full((len(in_camera), 2), np.nan)
        uv[ahead] = K.project(in_camera[ahead])
        b = box[located]
        grow = np.maximum(_GROW * np.maximum(b[:, 2:] - b[:, :2], 1.0), _MARGIN_PX)
        inside = ahead & (uv >= b[:, :2] - grow).all(axis=1) & (uv <= b[:, 2:] + grow).all(axis=1)
        if (~inside).mean() > _MISFIT_SHARE:
            raise BadInputError(f"{where}: {int((~inside).sum())} of {len(inside)} localised detections of camera "
                                f"{camera!r} project outside their boxes with the recording's pose and intrinsics of "
                                f"that camera; are these tracks of another camera?")


def log_tracks_frame(stream: rr.RecordingStream, camera: str, detections: FrameDetections | None,
                     classes: layout.ClassTable) -> int:
    """Boxes (on the image) and localised points (base frame) of one camera frame; an
    empty frame logs empty batches, so the last frame's boxes do not linger. Returns
    the boxes logged."""
    paths = layout.CameraPaths.of(camera)
    if detections is None:
        stream.log(paths.boxes, rr.Boxes2D(array=np.empty((0, 4)), array_format=rr.Box2DFormat.XYXY))
        stream.log(paths.located, rr.Points3D(np.empty((0, 3))))
        return 0
    class_ids = np.array([classes.id_of(label) for label in detections.labels])
    stream.log(paths.boxes, rr.Boxes2D(array=detections.boxes, array_format=rr.Box2DFormat.XYXY, class_ids=class_ids,
                                       labels=detections.names))
    located = np.isfinite(detections.points).all(axis=1)
    stream.log(paths.located, rr.Points3D(detections.points[located], radii=0.012, class_ids=class_ids[located],
                                          labels=[n for n, keep in zip(detections.names, located) if keep]))
    return len(detections.labels)
