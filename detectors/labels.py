"""Detector labels for free: the true boxes of every camera frame of a recording.

The sorting cell publishes, per tick, what each camera sees (/groundtruth/cameras,
`hrcdata.sim.rig`): per onion its visible pixels, the box of those pixels and whether
its blemish shows (`blemish_visible`: at least 4 blemish pixels), and per body group
the glove's pixels and box. `frame_labels` turns one camera's truth into boxes and
class indices of `LABELS`:

- an onion is `onion_blemished` in a frame only when its blemish is visible in that
  frame, else `onion_good` (a hidden blemish is the prediction noise the observation
  model measures later, not a detector error);
- the glove is one box over its visible pixels;
- a box is a box over the visible pixels, so a partly hidden object's box is the
  part that shows.

Boxes of fewer than `MIN_VISIBLE_PX` visible pixels are kept but marked `ignore`:
a sliver of an onion behind a hand (under ~25 pixels is 5 x 5 at 640 x 480) cannot
be classified by anyone, so evaluation neither asks for it (no miss) nor punishes a
detection of it (no false positive; COCO's crowd regions), and training does not
push its centre down or up (no heatmap target). The rig's boxes are inclusive pixel
indices [u0, u1]; labels use pixel edges, (u0 - 0.5, u1 + 0.5), with pixel centres at
integers as the intrinsics have them, so a box's centre is the visible part's centre.

`labelled_frames(path)` reads a recording's synchronised frames and pairs each
camera frame with the truth of the same stamp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from hrcdata.detectors.base import LABELS
from hrcdata.errors import BadInputError

MIN_VISIBLE_PX = 25
CLASS_INDEX = {name: k for k, name in enumerate(LABELS)}


@dataclass(frozen=True)
class FrameLabels:
    """The true boxes of one camera frame: boxes [N, 4] (u0, v0, u1, v1 pixel edges),
    classes [N] (index into LABELS), ignore [N] (too few visible pixels to ask for)."""

    boxes: np.ndarray
    classes: np.ndarray
    ignore: np.ndarray
    object_ids: tuple[str, ...] = ()

    def __post_init__(self):
        n = len(self.classes)
        if self.boxes.shape != (n, 4) or self.ignore.shape != (n,):
            raise ValueError(f"boxes [N, 4], classes [N] and ignore [N] must agree, got {self.boxes.shape}, "
                             f"{self.classes.shape}, {self.ignore.shape}")

    @property
    def kept(self) -> "FrameLabels":
        """The boxes that are not ignored."""
        keep = ~self.ignore
        return FrameLabels(self.boxes[keep], self.classes[keep], self.ignore[keep],
                           tuple(i for i, k in zip(self.object_ids, keep) if k) if self.object_ids else ())

    def scaled(self, factor: float) -> "FrameLabels":
        return FrameLabels(self.boxes * factor, self.classes, self.ignore, self.object_ids)


def _edges(box) -> list[float]:
    u0, v0, u1, v1 = (float(c) for c in box)
    return [u0 - 0.5, v0 - 0.5, u1 + 0.5, v1 + 0.5]


def frame_labels(camera_truth: dict, min_visible_px: int = MIN_VISIBLE_PX) -> FrameLabels:
    """Boxes and classes of one camera's truth (module docstring)."""
    boxes, classes, ignore, ids = [], [], [], []
    for obj in camera_truth.get("objects", ()):
        if not obj.get("visible") or obj.get("box") is None:
            continue
        boxes.append(_edges(obj["box"]))
        classes.append(CLASS_INDEX["onion_blemished" if obj.get("blemish_visible") else "onion_good"])
        ignore.append(int(obj["pixels"]) < min_visible_px)
        ids.append(str(obj["id"]))
    glove = camera_truth.get("bodies", {}).get("glove")
    if glove and glove.get("visible") and glove.get("box") is not None:
        boxes.append(_edges(glove["box"]))
        classes.append(CLASS_INDEX["glove"])
        ignore.append(int(glove["pixels"]) < min_visible_px)
        ids.append("glove")
    return FrameLabels(np.asarray(boxes, np.float32).reshape(-1, 4), np.asarray(classes, np.int64),
                       np.asarray(ignore, bool), tuple(ids))


@dataclass(frozen=True)
class LabelledFrame:
    """One camera frame and its true boxes."""

    camera: str
    stamp_ns: int
    color: np.ndarray            # [H, W, 3] uint8 RGB
    depth_m: np.ndarray          # [H, W] float32, NaN = no depth
    labels: FrameLabels


def labelled_frames(path, cameras: tuple[str, ...] | None = None, every: int = 1,
                    min_visible_px: int = MIN_VISIBLE_PX) -> Iterator[LabelledFrame]:
    """Every `every`-th synchronised frame of `path`, per camera, with its true boxes.

    A frame whose stamp has no /groundtruth/cameras message within the recording's
    sync tolerance is skipped. BadInputError when the recording has no
    /groundtruth/cameras (a real rig's bag: nothing to train or evaluate on)."""
    from hrcdata.recording import Recording

    if every < 1:
        raise BadInputError(f"every must be >= 1, got {every}")
    with Recording(path) as rec:
        if "cameras" not in rec.groundtruth_keys():
            raise BadInputError(f"{path}: no /groundtruth/cameras to label frames with (a recording from the "
                                "simulator has it; a real rig's bag cannot train or evaluate a detector)")
        wanted = tuple(cameras) if cameras else rec.camera_names
        missing = [c for c in wanted if c not in rec.camera_names]
        if missing:
            raise BadInputError(f"{path}: no camera {', '.join(missing)} (cameras: {', '.join(rec.camera_names)})")
        truth = {m.stamp_ns: m.data for m in rec.groundtruth(["cameras"])}
        stamps = np.array(sorted(truth), np.int64)
        tolerance = rec.sync_tolerance_ns
        for k, synced in enumerate(rec.frames()):
            if k % every:
                continue
            for camera in wanted:
                frame = synced[camera]
                i = int(np.searchsorted(stamps, frame.stamp_ns))
                near = [j for j in (i - 1, i) if 0 <= j < len(stamps)]
                if not near:
                    continue
                j = min(near, key=lambda j: abs(int(stamps[j]) - frame.stamp_ns))
                if abs(int(stamps[j]) - frame.stamp_ns) > tolerance:
                    continue
                cam_truth = truth[int(stamps[j])].get(camera)
                if cam_truth is None:
                    continue
                yield LabelledFrame(camera, frame.stamp_ns, frame.color, frame.depth_m,
                                    frame_labels(cam_truth, min_visible_px))
