"""`load_detector(kind, weights)`: the one way perception, evaluation and the CLI get a detector.

kind "centernet" loads the learned detector from a weights file (default: the ones
shipped in the package, `detectors/weights/centernet.pt`); kind "classical" builds the
colour + depth baseline (it has no weights). A missing or unreadable weights file is
one line of BadInputError.
"""

from __future__ import annotations

from pathlib import Path

from hrcdata.detectors.base import Detector
from hrcdata.errors import BadInputError

KINDS = ("centernet", "classical")
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "centernet.pt"


def load_detector(kind: str = "centernet", weights=None, **options) -> Detector:
    """A `Detector` of `kind`; `options` go to the detector (e.g. score_threshold=)."""
    if kind == "classical":
        if weights is not None:
            raise BadInputError("the classical detector takes no weights (drop --weights, or use kind 'centernet')")
        from hrcdata.detectors.classical import ClassicalConfig, ClassicalDetector

        return ClassicalDetector(ClassicalConfig(**options) if options else None)
    if kind == "centernet":
        from hrcdata.detectors.centernet import CenterNetDetector, load_weights

        model, config, extra = load_weights(Path(weights) if weights is not None else DEFAULT_WEIGHTS)
        return CenterNetDetector(model, config, **options)
    raise BadInputError(f"unknown detector kind {kind!r}: one of {', '.join(KINDS)}")
