"""What every detector returns and the one interface they share.

A detector turns one camera frame (colour, and depth where it has any) into
`Detection`s: a box in pixels of the published (distorted) image, a class label
(`LABELS`), a score in [0, 1] and optionally an appearance embedding for the tracker.
The learned CenterNet-style detector and the classical colour + depth baseline both
implement `Detector`, so perception, evaluation and the CLI take either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hrcdata.tasks import task_spec

# The classes the shipped detectors label, in the order every detector indexes them:
# the sorting task's objects (`TaskSpec.object_labels`), which their weights are trained on.
LABELS = task_spec("sorting").object_labels
ONION_LABELS = tuple(label for label in LABELS if label.startswith("onion_"))


def label_group(label: str) -> str:
    """What an object is regardless of the class a detector gives it: onions of either
    class are one group (a blemish shows from some sides only), any other label its own."""
    return "onion" if label in ONION_LABELS else label


@dataclass(frozen=True)
class Detection:
    """One detector output: box (u0, v0, u1, v1) pixels, score, class label, and an
    optional unit appearance embedding (computed from the image when absent).

    `objectness`: how sure the detector is that an object is there at all, where that
    differs from `score` (a second-stage classifier folds its class confidence into the
    score, which ranks the class for AP; whether to track the object is the first
    stage's call); None: the score."""

    box: tuple[float, float, float, float]
    score: float = 1.0
    label: str = ""
    embedding: np.ndarray | None = None
    objectness: float | None = None

    @property
    def presence(self) -> float:
        """The detector's confidence that the object is there (`objectness`, else `score`)."""
        return self.score if self.objectness is None else self.objectness

    def __post_init__(self):
        u0, v0, u1, v1 = (float(c) for c in self.box)
        if not (np.isfinite([u0, v0, u1, v1]).all() and u1 > u0 and v1 > v0):
            raise ValueError(f"a box needs u1 > u0 and v1 > v0, got {self.box}")
        object.__setattr__(self, "box", (u0, v0, u1, v1))


class Detector(Protocol):
    """`detect(color, depth_m)`: color [H, W, 3] uint8 RGB, depth_m [H, W] float metres
    (NaN = no depth) or None; returns the frame's detections, best first.

    A detector may say, as `min_track_presence`, how sure of it a whole onion track must
    be on average (`Detection.presence`, whose scale is the detector's own); perception
    drops weaker onion tracks (`track_presence`; 0 when the detector says nothing)."""

    name: str

    def detect(self, color: np.ndarray, depth_m: np.ndarray | None = None) -> list[Detection]: ...


def track_presence(detector) -> float:
    """The least mean presence a detector asks of an onion track (0: any)."""
    return float(getattr(detector, "min_track_presence", 0.0))
