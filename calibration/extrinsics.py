"""Where cameras are: a transform tree over /tf_static (and /tf), and pose pairs from
board observations.

`TransformTree` answers T_a_b for any two connected frames (edges either way), which
is how a recording's /tf_static (world -> base, world -> camera optical frames) gives
T_base_camera when no calibration file is passed, and how a calibration recording's
/tf gives T_base_gripper. `hand_eye_data_from_views` turns (T_base_gripper, image)
views of a ChArUco board into checked pose pairs: the step a calibration-recording
reader feeds (board detection per image -> T_camera_target, /tf -> T_base_gripper).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from hrcdata.calibration.charuco import BoardDetector, CharucoTarget, estimate_board_pose
from hrcdata.calibration.handeye import HandEyeData, PosePair
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform
from hrcdata.types import Transform


class TransformTree:
    """Static transforms between named frames; `lookup(a, b)` gives T_a_b."""

    def __init__(self, transforms: Iterable[Transform] = (), source: str = "/tf_static"):
        self.source = source
        self._edges: dict[str, dict[str, np.ndarray]] = {}
        for tf in transforms:
            self.add(tf)

    def add(self, tf: Transform) -> None:
        T = np.asarray(tf.matrix, float)
        self._edges.setdefault(tf.parent, {})[tf.child] = T
        self._edges.setdefault(tf.child, {})[tf.parent] = invert_transform(T)

    @property
    def frames(self) -> tuple[str, ...]:
        return tuple(sorted(self._edges))

    def lookup(self, target: str, source: str) -> np.ndarray:
        """T_target_source (source-frame points into the target frame)."""
        if target == source:
            return np.eye(4)
        for name in (target, source):
            if name not in self._edges:
                raise BadInputError(f"{self.source}: no frame {name!r} (frames: {', '.join(self.frames) or 'none'}); "
                                    "pass a calibration file that places it")
        # Breadth-first from the target; T[f] = T_target_f.
        T = {target: np.eye(4)}
        queue = deque([target])
        while queue:
            frame = queue.popleft()
            for child, T_frame_child in self._edges[frame].items():
                if child not in T:
                    T[child] = T[frame] @ T_frame_child
                    if child == source:
                        return T[child]
                    queue.append(child)
        raise BadInputError(f"{self.source}: frames {target!r} and {source!r} are not connected; "
                            "pass a calibration file that relates them")


@dataclass(frozen=True)
class BoardView:
    """One robot pose of a calibration session and the image the camera took there."""

    T_base_gripper: np.ndarray
    image: np.ndarray
    stamp_ns: int = 0


def hand_eye_data_from_views(views: Iterable[BoardView], setup: str, target: CharucoTarget,
                             intrinsics: CameraIntrinsics, where: str = "calibration views",
                             max_reprojection_px: float = 2.0) -> HandEyeData:
    """Pose pairs from views of a ChArUco board: the board's pose per image by PnP,
    views without the board (or with a pose that reprojects worse than
    max_reprojection_px) left out; a board never seen raises BadInputError."""
    detector = BoardDetector(target)
    pairs, n_views = [], 0
    for view in views:
        n_views += 1
        corners = detector.detect(view.image)
        pose = estimate_board_pose(corners, intrinsics) if corners is not None else None
        if pose is not None and pose.reprojection_rms_px <= max_reprojection_px:
            pairs.append(PosePair(np.asarray(view.T_base_gripper, float), pose.T_camera_target))
    if not pairs:
        raise BadInputError(f"{where}: the board ({target.squares_x}x{target.squares_y}, {target.dictionary}) is seen in "
                            f"none of {n_views} views; check the board settings and that the camera sees it")
    return HandEyeData(setup, tuple(pairs), source=where)
