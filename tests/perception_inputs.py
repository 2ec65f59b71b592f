"""A detector for tests and benchmarks of perception: boxes from the simulator's truth.

`TruthDetector(recording)` answers `detect(color, depth)` with the boxes the
recording's /groundtruth/cameras gives for that very image (`detectors.labels`: the
visible onions, blemished where the blemish shows, and the glove), found by the
image's bytes. It tests tracking, localisation and the scene frames without a
trained detector; it is never used to produce a library output.

No tests here; tests/test_perception.py imports it.
"""

from __future__ import annotations

import hashlib

from hrcdata.detectors.base import LABELS, Detection
from hrcdata.detectors.labels import labelled_frames


def _key(color) -> str:
    return hashlib.blake2b(color.tobytes(), digest_size=16).hexdigest()


class TruthDetector:
    """The detector's own training labels (`detectors.labels`) of every frame, ignored
    slivers left out; onions score 0.9, the glove 0.95."""

    name = "truth"

    def __init__(self, recording, cameras=None):
        self._by_image: dict[str, list[Detection]] = {}
        for frame in labelled_frames(recording, cameras):
            kept = frame.labels.kept
            self._by_image[_key(frame.color)] = [
                Detection(tuple(box), 0.95 if LABELS[c] == "glove" else 0.9, LABELS[c])
                for box, c in zip(kept.boxes.tolist(), kept.classes)]
        self.calls = 0

    def detect(self, color, depth_m=None):
        self.calls += 1
        return list(self._by_image.get(_key(color), []))
