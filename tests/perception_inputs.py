"""A detector for tests and benchmarks of perception: boxes from the simulator's truth.

`TruthDetector(recording)` answers `detect(color, depth)` with the boxes the
recording's /groundtruth/cameras gives for that very image (segmentation boxes of the
visible onions, labelled blemished where the blemish shows, and the glove), found by
the image's bytes. It tests tracking, localisation and the scene frames without a
trained detector; it is never used to produce a library output.

No tests here; tests/test_perception.py imports it.
"""

from __future__ import annotations

import hashlib

from hrcdata.detectors.base import Detection
from hrcdata.recording import Recording


def _key(color) -> str:
    return hashlib.blake2b(color.tobytes(), digest_size=16).hexdigest()


def _box(b):
    u0, v0, u1, v1 = b
    return (float(u0), float(v0), float(u1) + 1.0, float(v1) + 1.0)  # inclusive pixel bounds -> edges


class TruthDetector:
    name = "truth"

    def __init__(self, recording, min_pixels: int = 20):
        self._by_image: dict[str, list[Detection]] = {}
        with Recording(recording) as rec:
            cameras = {gt.stamp_ns: gt.data for gt in rec.groundtruth(["cameras"])}
            for synced in rec.frames():
                for name, frame in synced.frames.items():
                    truth = cameras[synced.stamp_ns][name]
                    dets = [Detection(_box(o["box"]), 0.9, "onion_blemished" if o["blemish_visible"] else "onion_good")
                            for o in truth["objects"] if o["visible"] and o["box"] and o["pixels"] >= min_pixels]
                    glove = truth["bodies"]["glove"]
                    if glove["visible"] and glove["box"] and glove["pixels"] >= min_pixels:
                        dets.append(Detection(_box(glove["box"]), 0.95, "glove"))
                    self._by_image[_key(frame.color)] = dets
        self.calls = 0

    def detect(self, color, depth_m=None):
        self.calls += 1
        return list(self._by_image.get(_key(color), []))
