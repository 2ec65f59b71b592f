"""`load_detector(kind, weights)`: the one way perception, evaluation and the CLI get a detector.

kind "centernet" loads the learned detector from a weights file (default: the ones
shipped in the package, `detectors/weights/centernet.pt`); kind "classical" builds the
colour + depth baseline (it has no weights); kind "fused" runs both and fuses their
boxes (`detectors.fusion`; options such as score_threshold go to CenterNet). `blemish` puts the blemish classifier on
onion crops (`detectors.blemish`) behind either: True (the default) for the shipped
weights (`detectors/weights/blemish.pt`), a path for others, False for the detector's
own onion classes (it raised the held-out mAP@0.5 from 0.58 to 0.88 for CenterNet and
from 0.76 to 0.90 for the classical detector; BENCHMARKS.md). A missing or unreadable
weights file is one line of BadInputError. `resolve_kind` and `weight_files` say which
detector a choice means and which files it reads, for the CLI and `extract --resume`.
"""

from __future__ import annotations

from pathlib import Path

from hrcdata.detectors.base import Detector
from hrcdata.errors import BadInputError

KINDS = ("centernet", "classical", "fused")
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "centernet.pt"
DEFAULT_BLEMISH_WEIGHTS = Path(__file__).resolve().parent / "weights" / "blemish.pt"


def resolve_kind(kind: str | None, weights=None) -> str:
    """The detector a choice means: `kind`, else centernet when weights are given, else
    classical (it measured better; BENCHMARKS.md)."""
    return kind or ("centernet" if weights is not None else "classical")


def _blemish_file(blemish) -> Path | None:
    if blemish is False or blemish is None:
        return None
    return DEFAULT_BLEMISH_WEIGHTS if blemish is True else Path(blemish)


def weight_files(kind: str, weights=None, blemish=True) -> list[Path]:
    """The files `load_detector(kind, weights, blemish)` reads."""
    files = [Path(weights) if weights is not None else DEFAULT_WEIGHTS] if kind in ("centernet", "fused") else []
    return files + [p for p in (_blemish_file(blemish),) if p is not None]


def load_detector(kind: str = "centernet", weights=None, blemish=True, **options) -> Detector:
    """A `Detector` of `kind`; `options` go to the detector (e.g. score_threshold=)."""
    detector = _base_detector(kind, weights, **options)
    path = _blemish_file(blemish)
    if path is None:
        return detector
    from hrcdata.detectors.blemish import ClassifiedDetector, load_classifier

    classifier, _ = load_classifier(path)
    return ClassifiedDetector(detector, classifier)


_LOADED: dict = {}


def loaded_detector(kind: str, weights=None, blemish=True) -> Detector:
    """`load_detector`, once per process for each (kind, weights, blemish): a worker of a
    batch or of the closed loop reads its weights once for all its items."""
    key = (kind, None if weights is None else str(weights), blemish)
    if key not in _LOADED:
        _LOADED[key] = load_detector(kind, weights, blemish)
    return _LOADED[key]


def _base_detector(kind: str, weights, **options) -> Detector:
    if kind == "classical":
        if weights is not None:
            raise BadInputError("the classical detector takes no weights (drop --weights, or use kind 'centernet')")
        from hrcdata.detectors.classical import ClassicalConfig, ClassicalDetector

        return ClassicalDetector(ClassicalConfig(**options) if options else None)
    if kind == "centernet":
        from hrcdata.detectors.centernet import CenterNetDetector, load_weights

        model, config, extra = load_weights(Path(weights) if weights is not None else DEFAULT_WEIGHTS)
        return CenterNetDetector(model, config, **options)
    if kind == "fused":
        from hrcdata.detectors.fusion import FusedDetector

        return FusedDetector([_base_detector("classical", None), _base_detector("centernet", weights, **options)])
    raise BadInputError(f"unknown detector kind {kind!r}: one of {', '.join(KINDS)}")
