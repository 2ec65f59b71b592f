"""hrcdata.detectors: object detectors (learned CenterNet-style and classical colour +
depth) behind one `Detector` interface, auto-labels from recordings, detection
evaluation, and multi-object tracking.

    from hrcdata.detectors import load_detector
    detector = load_detector("centernet")        # or "classical"; weights=PATH
    detections = detector.detect(frame.color, frame.depth_m)
"""

from hrcdata.detectors.base import LABELS, Detection, Detector
from hrcdata.detectors.loading import load_detector

__all__ = ["LABELS", "Detection", "Detector", "load_detector"]
