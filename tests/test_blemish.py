"""The blemish classifier on onion crops: crop geometry against a drawn image, training
on synthetic onions with and without a dark spot, the wrapper that relabels any
detector's onions, weights that round-trip, bad weights in one line, and the CLI on a
recording."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from hrcdata.detectors import load_detector
from hrcdata.detectors.base import Detection
from hrcdata.detectors.blemish import (BlemishClassifier, BlemishConfig, BlemishNet, BlemishTrainingConfig, CropSet,
                                       ClassifiedDetector, load_classifier, onion_crops, save_classifier,
                                       train_classifier)
from hrcdata.errors import BadInputError

CONFIG = BlemishConfig(crop=16, jitter=2, margin=0.15, channels=8)


def test_crops_cut_the_box_with_its_margin_and_replicate_the_border():
    img = np.zeros((60, 80, 3), np.uint8)
    img[20:40, 30:50] = (200, 120, 40)            # a 20 x 20 px square, pixels 30..49, 20..39
    img[29:31, 39:41] = (0, 0, 255)               # its centre
    config = BlemishConfig(crop=20, jitter=0, margin=0.0, channels=4)
    crop = onion_crops(img, [(30, 20, 49, 39)], config)[0]
    assert crop.shape == (20, 20, 3)
    assert (crop == (200, 120, 40)).all(axis=2).sum() == 396 and (crop[9:11, 9:11] == (0, 0, 255)).all()
    # With a margin the square shrinks inside the crop; at the image's corner the border is replicated.
    grown = onion_crops(img, [(30, 20, 49, 39)], dataclasses.replace(config, margin=0.25))[0]
    assert grown[0, 0].tolist() == [0, 0, 0] and grown[10, 10].tolist() != [0, 0, 0]
    corner = onion_crops(img, [(-5, -5, 4, 4)], config)[0]
    assert corner.shape == (20, 20, 3) and (corner == 0).all()


def synthetic_onions(n: int, seed: int) -> CropSet:
    """Orange ellipses on a green belt, half with a 2-4 px dark spot somewhere on the
    skin, in boxes jittered like a detector's, under random light."""
    rng = np.random.default_rng(seed)
    crops, labels = [], []
    for k in range(n):
        img = np.full((48, 48, 3), (40, 90, 50), np.uint8)
        cx, cy, ax, ay = 24 + rng.integers(-2, 3), 24 + rng.integers(-2, 3), rng.integers(8, 12), rng.integers(7, 11)
        skin = tuple(int(c) for c in rng.integers((170, 90, 20), (230, 140, 60)))
        cv2.ellipse(img, (int(cx), int(cy)), (int(ax), int(ay)), float(rng.uniform(0, 180)), 0, 360, skin, -1)
        blemished = k % 2 == 1
        if blemished:
            r = rng.uniform(0, 0.6)
            t = rng.uniform(0, 2 * np.pi)
            cv2.circle(img, (int(cx + r * ax * np.cos(t)), int(cy + r * ay * np.sin(t))), int(rng.integers(1, 3)),
                       (50, 35, 15), -1)
        img = np.clip(img * rng.uniform(0.7, 1.3) + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
        box = (cx - ax + rng.integers(-1, 2), cy - ay + rng.integers(-1, 2), cx + ax, cy + ay)
        crops.append(onion_crops(img, [box], CONFIG)[0])
        labels.append(blemished)
    return CropSet(np.stack(crops), np.array(labels))


def test_training_separates_spotted_from_clean_onions():
    train, held_out = synthetic_onions(600, seed=0), synthetic_onions(200, seed=1)
    model, record = train_classifier(train, CONFIG, BlemishTrainingConfig(epochs=8, batch=32, seed=0),
                                     progress=False)
    result = BlemishClassifier(model, CONFIG).accuracy(held_out)
    assert record["loss_per_epoch"][-1] < record["loss_per_epoch"][0]
    assert result["accuracy"] >= 0.9 and result["recall_blemished"] >= 0.85 and result["recall_good"] >= 0.85
    # Seeded: the same seed gives the same weights.
    again, _ = train_classifier(train, CONFIG, BlemishTrainingConfig(epochs=1, batch=32, seed=3), progress=False)
    twice, _ = train_classifier(train, CONFIG, BlemishTrainingConfig(epochs=1, batch=32, seed=3), progress=False)
    assert all(np.array_equal(a, b) for a, b in zip(again.state_dict().values(), twice.state_dict().values()))


def test_jpeg_copy_is_the_recorded_jpeg_round_trip():
    """A training frame's JPEG copy is what a compressed recording holds: the same
    pixels as OpenCV's own encode/decode of the BGR image at that quality."""
    from hrcdata.detectors.blemish import jpeg_copy

    rng = np.random.default_rng(0)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (0, 0), 2.0)
    for quality in (60, 95):
        ok, data = cv2.imencode(".jpg", rgb[:, :, ::-1].copy(), [cv2.IMWRITE_JPEG_QUALITY, quality])
        expected = cv2.imdecode(data, cv2.IMREAD_COLOR)[:, :, ::-1]
        assert ok and np.array_equal(jpeg_copy(rgb, quality), expected)
    # Lossy, and more so at the lower quality.
    err = {q: np.abs(jpeg_copy(rgb, q).astype(int) - rgb).mean() for q in (60, 95)}
    assert 0 < err[95] < err[60]
    with pytest.raises(ValueError, match="jpeg_quality_min"):
        BlemishTrainingConfig(jpeg_quality_min=90, jpeg_quality_max=80)


def test_training_refuses_one_class():
    data = synthetic_onions(10, seed=0)
    with pytest.raises(BadInputError, match="both classes"):
        train_classifier(CropSet(data.crops[::2], data.blemished[::2]), CONFIG, BlemishTrainingConfig(epochs=1))


class _Fixed:
    name = "fixed"

    def __init__(self, dets):
        self.dets = dets

    def detect(self, color, depth_m=None):
        return list(self.dets)


class _Half:
    """A classifier that calls the left half of the image blemished (p 0.9), the rest good (p 0.2)."""

    config = CONFIG

    def probabilities(self, color, boxes):
        return np.array([0.9 if (b[0] + b[2]) / 2 < color.shape[1] / 2 else 0.2 for b in boxes])


def test_classified_detector_relabels_onions_and_leaves_gloves():
    dets = [Detection((2, 2, 10, 10), 0.8, "onion_good"), Detection((50, 2, 60, 10), 0.9, "onion_blemished"),
            Detection((30, 30, 40, 40), 0.7, "glove")]
    out = ClassifiedDetector(_Fixed(dets), _Half()).detect(np.zeros((48, 64, 3), np.uint8))
    by_label = {d.label: d for d in out}
    assert set(by_label) == {"onion_good", "onion_blemished", "glove"}
    assert by_label["onion_blemished"].box == (2, 2, 10, 10) and by_label["onion_blemished"].score == pytest.approx(0.72)
    assert by_label["onion_good"].box == (50, 2, 60, 10) and by_label["onion_good"].score == pytest.approx(0.72)
    assert by_label["glove"].score == 0.7 and [d.score for d in out] == sorted([d.score for d in out], reverse=True)
    # The class confidence ranks, the detector's own score still says the onion is there.
    assert by_label["onion_blemished"].presence == pytest.approx(0.8) and by_label["glove"].presence == 0.7


def test_weights_round_trip_and_bad_weights_are_one_line(tmp_path):
    import torch

    torch.manual_seed(0)
    model = BlemishNet(CONFIG).eval()
    save_classifier(tmp_path / "b.pt", model, CONFIG, {"epochs": 1}, {}, "hrcdata detector train-blemish x --out b.pt")
    loaded, extra = load_classifier(tmp_path / "b.pt")
    img = np.random.default_rng(0).integers(0, 255, (40, 50, 3), dtype=np.uint8)
    boxes = [(5, 5, 20, 18), (30, 10, 45, 30)]
    assert np.allclose(loaded.probabilities(img, boxes), BlemishClassifier(model, CONFIG).probabilities(img, boxes))
    assert extra["command"].startswith("hrcdata detector train-blemish")
    (tmp_path / "junk.pt").write_bytes(b"not torch")
    for path, message in ((tmp_path / "junk.pt", "not readable"), (tmp_path / "none.pt", "no such blemish")):
        with pytest.raises(BadInputError, match=message) as err:
            load_classifier(path)
        assert "\n" not in str(err.value)
    det = load_detector("classical", blemish=tmp_path / "b.pt")
    assert det.name == "classical+blemish" and isinstance(det.detect(img), list)


def test_cli_trains_on_a_recording(tmp_path, capsys):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    rec = tmp_path / "r"
    assert main(["record", "sorting", "--seconds", "1.5", "--width", "320", "--height", "240", "--seed", "5",
                 "--blemished-fraction", "0.7", "--jobs", "1", "--quiet", "--out", str(rec)]) == 0
    path = next(rec.glob("*.mcap"))
    weights = tmp_path / "b.pt"
    code = main(["detector", "train-blemish", str(path), "--held-out", str(path), "--out", str(weights),
                 "--epochs", "1", "--channels", "4", "--crop", "16", "--min-pixels", "10", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0 and "held-out crops:" in out and weights.exists()
    _, extra = load_classifier(weights)
    assert extra["metrics"]["train_crops"] > 0 and "--crop 16" in extra["command"]
    # Each frame's crops once as recorded and once per JPEG copy (the default: one).
    from hrcdata.detectors.blemish import BlemishConfig as BC, collect_crops

    small = BC(crop=16, channels=4)
    plain = collect_crops([path], small, BlemishTrainingConfig(min_pixels=10, jpeg_copies=0))
    doubled = collect_crops([path], small, BlemishTrainingConfig(min_pixels=10))
    assert len(doubled) == 2 * len(plain) == extra["metrics"]["train_crops"]
    assert doubled.blemished.sum() == 2 * plain.blemished.sum()
    # The verbs that detect take the trained weights, or none, not both.
    assert main(["detector", "eval", str(path), "--classical", "--blemish-weights", str(weights), "--json",
                 "--quiet"]) == 0
    assert '"detector": "classical+blemish"' in capsys.readouterr().out
    assert main(["detector", "eval", str(path), "--classical", "--no-blemish", "--blemish-weights", str(weights)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "hrcdata: error: --no-blemish and --blemish-weights exclude each other"
    for verb in ("perceive", "extract"):
        assert main([verb, str(path), "--blemish-weights", str(tmp_path / "none.pt"), "--out", str(tmp_path / verb),
                     "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert "no such blemish classifier weights file" in err and "\n" not in err
        assert not (tmp_path / verb).exists()


def test_weight_files_name_what_load_detector_reads(tmp_path):
    from hrcdata.detectors.loading import DEFAULT_BLEMISH_WEIGHTS, DEFAULT_WEIGHTS, resolve_kind, weight_files

    assert resolve_kind(None) == "classical" and resolve_kind(None, "w.pt") == "centernet"
    assert resolve_kind("classical") == "classical"
    assert weight_files("classical") == [DEFAULT_BLEMISH_WEIGHTS]
    assert weight_files("classical", blemish=False) == []
    assert weight_files("centernet", tmp_path / "w.pt", tmp_path / "b.pt") == [tmp_path / "w.pt", tmp_path / "b.pt"]
    assert weight_files("centernet") == [DEFAULT_WEIGHTS, DEFAULT_BLEMISH_WEIGHTS]
