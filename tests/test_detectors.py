"""The detectors: auto-labels against the rendered scene's geometry, the CenterNet
decoder against synthetic maps, training end to end, the classical detector on a
synthetic scene, evaluation against hand-counted cases, and bad weights or recordings."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest
import torch

from hrcdata.detectors import LABELS, load_detector
from hrcdata.detectors.centernet import STRIDE, CenterNet, CenterNetConfig, CenterNetDetector, decode
from hrcdata.detectors.classical import ClassicalDetector
from hrcdata.detectors.evaluation import DetectionTally
from hrcdata.detectors.labels import FrameLabels, labelled_frames
from hrcdata.detectors.training import FrameSet, TrainingConfig, make_targets, train_centernet
from hrcdata.detectors.base import Detection
from hrcdata.errors import BadInputError

GOOD, BLEMISHED, GLOVE = range(3)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("rec") / "r"
    assert main(["record", "sorting", "--seconds", "1", "--width", "160", "--height", "120", "--seed", "5",
                 "--jobs", "1", "--quiet", "--out", str(out)]) == 0
    return next(out.glob("*.mcap"))


# ----------------------------------------------------------------------------- auto-labels
def test_auto_labels_agree_with_the_scene_geometry(recording):
    """Each labelled onion box of a mostly visible onion holds the projection of the
    onion's true centre (from /groundtruth/objects, an independent record) and is not
    far larger than its projected size; blemished only for a blemished onion whose
    blemish shows."""
    from hrcdata.geometry import CameraIntrinsics, invert_transform, transform_points
    from hrcdata.recording import Recording

    with Recording(recording) as rec:
        objects = {m.stamp_ns: {o["id"]: o for o in m.data} for m in rec.groundtruth(["objects"])}
        cameras = {m.stamp_ns: m.data for m in rec.groundtruth(["cameras"])}
    checked = blemished = gloves = 0
    for lf in labelled_frames(recording, min_visible_px=0):
        truth = cameras[lf.stamp_ns][lf.camera]
        K = CameraIntrinsics.from_K(truth["K"], truth["width"], truth["height"])
        T_camera_world = invert_transform(np.asarray(truth["T_world_camera"]))
        for box, cls, object_id in zip(lf.labels.boxes, lf.labels.classes, lf.labels.object_ids):
            if cls == GLOVE:
                gloves += 1
                continue
            obj = objects[lf.stamp_ns][object_id]
            centre = transform_points(T_camera_world, np.asarray(obj["position"]))
            u, v = K.project(centre)
            # The longest onion's half-axis: 3.8 cm radius x 1.05 bumps x 1.25 elongation x 1.12 taper.
            diameter_px = 2 * 0.056 * K.fx / centre[2]
            assert max(box[2] - box[0], box[3] - box[1]) <= diameter_px + 2, (lf.camera, object_id)
            whole = next(o for o in truth["objects"] if o["id"] == object_id)
            if whole["pixels"] >= 0.6 * np.pi * (0.031 * K.fx / centre[2]) ** 2:  # mostly visible
                assert box[0] - 2 <= u <= box[2] + 2 and box[1] - 2 <= v <= box[3] + 2, (lf.camera, object_id)
                checked += 1
            if cls == BLEMISHED:
                assert obj["blemished"] and whole["blemish_visible"]
                blemished += 1
            else:
                assert not whole["blemish_visible"]
    assert checked > 20 and gloves > 0


def test_small_boxes_are_ignored_not_dropped():
    truth = {"objects": [{"id": "a", "visible": True, "pixels": 5, "box": [10, 10, 12, 12], "blemish_visible": False},
                         {"id": "b", "visible": True, "pixels": 300, "box": [30, 30, 49, 49], "blemish_visible": True},
                         {"id": "c", "visible": False, "pixels": 0, "box": None, "blemish_visible": False}],
             "bodies": {"glove": {"visible": True, "pixels": 900, "box": [60, 5, 89, 34]}}}
    from hrcdata.detectors.labels import frame_labels

    labels = frame_labels(truth)
    assert labels.object_ids == ("a", "b", "glove")
    np.testing.assert_array_equal(labels.classes, [GOOD, BLEMISHED, GLOVE])
    np.testing.assert_array_equal(labels.ignore, [True, False, False])
    # Inclusive pixel indices -> pixel edges in the pixel-centre convention.
    np.testing.assert_allclose(labels.boxes[1], [29.5, 29.5, 49.5, 49.5])


# ----------------------------------------------------------------------------- CenterNet decoding
def _perfect_maps(boxes, classes, height, width):
    """The network's ideal output for these boxes: the training targets as logits."""
    heat, _, centres, sizes, offsets = make_targets(boxes, classes, np.zeros(len(boxes), bool), height, width)
    logits = torch.logit(torch.from_numpy(heat).clamp(1e-6, 1 - 1e-6))
    size_map = torch.zeros(2, height // STRIDE, width // STRIDE)
    offset_map = torch.zeros_like(size_map)
    for cell, s, o in zip(centres, sizes, offsets):
        size_map[:, cell // (width // STRIDE), cell % (width // STRIDE)] = torch.from_numpy(s)
        offset_map[:, cell // (width // STRIDE), cell % (width // STRIDE)] = torch.from_numpy(o)
    return logits, size_map, offset_map


def test_decoder_recovers_the_boxes_of_its_training_targets_exactly():
    boxes = np.array([[10.0, 12.0, 34.0, 30.0], [60.25, 40.5, 81.75, 63.0], [100.0, 8.0, 150.0, 70.0],
                      [36.0, 10.0, 58.0, 31.0]], np.float32)
    classes = np.array([GOOD, BLEMISHED, GLOVE, BLEMISHED])
    logits, size_map, offset_map = _perfect_maps(boxes, classes, 96, 160)
    out = decode(logits, size_map, offset_map, score_threshold=0.5)
    assert len(out) == len(boxes)
    got = sorted(out, key=lambda d: d[0][0])
    want = sorted(zip(boxes.tolist(), classes.tolist()), key=lambda b: b[0][0])
    for (box, score, cls), (true_box, true_cls) in zip(got, want):
        np.testing.assert_allclose(box, true_box, atol=1e-4)
        assert cls == true_cls and score > 0.99


def test_onion_classes_share_one_peak():
    logits = torch.full((3, 8, 8), -10.0)
    logits[GOOD, 4, 4], logits[BLEMISHED, 4, 4] = 3.0, 2.0     # one onion, two opinions
    logits[GOOD, 4, 5] = 2.5                                    # its shoulder: not a peak
    size, offset = torch.ones(2, 8, 8) * 5, torch.zeros(2, 8, 8)
    out = decode(logits, size, offset, score_threshold=0.1)
    assert [(cls, round(score, 4)) for _, score, cls in out] == [(GOOD, round(float(torch.sigmoid(torch.tensor(3.0))), 4))]


class _FixedMaps(torch.nn.Module):
    def __init__(self, maps):
        super().__init__()
        self.maps = maps

    def forward(self, x):
        assert x.shape[-2:] == (48, 80)   # 160x96 at scale 0.5, already a multiple of 16
        return tuple(m[None] for m in self.maps)


def test_detector_maps_boxes_back_to_the_image_convention():
    # A box in the network's pixel-edge coordinates at scale 0.5 ...
    boxes = np.array([[20.0, 8.0, 32.0, 20.0]], np.float32)
    maps = _perfect_maps(boxes, np.array([GLOVE]), 48, 80)
    det = CenterNetDetector(_FixedMaps(maps), CenterNetConfig(input_scale=0.5), score_threshold=0.5)
    (d,) = det.detect(np.zeros((96, 160, 3), np.uint8))
    # ... is (2x, then 0.5 px to pixel centres) in the image.
    np.testing.assert_allclose(d.box, [39.5, 15.5, 63.5, 39.5], atol=1e-4)
    assert d.label == "glove"


# ----------------------------------------------------------------------------- training
def _synthetic_frames(n=8, seed=0) -> FrameSet:
    """Onion-coloured discs and blue squares on a green belt."""
    rng = np.random.default_rng(seed)
    frames = FrameSet([], [], [], [])
    for _ in range(n):
        img = np.zeros((64, 96, 3), np.uint8)
        img[:] = (40, 90, 50)
        boxes, classes = [], []
        for cls in (GOOD, GLOVE):
            cx, cy = rng.integers(12, 84), rng.integers(12, 52)
            if cls == GOOD:
                cv2.circle(img, (int(cx), int(cy)), 6, (200, 150, 60), -1)
            else:
                cv2.rectangle(img, (int(cx) - 7, int(cy) - 7), (int(cx) + 7, int(cy) + 7), (30, 60, 220), -1)
            r = 6.5 if cls == GOOD else 7.5
            boxes.append([cx - r + 0.5, cy - r + 0.5, cx + r + 0.5, cy + r + 0.5])
            classes.append(cls)
        frames.images.append(img)
        frames.boxes.append(np.asarray(boxes, np.float32))
        frames.classes.append(np.asarray(classes))
        frames.ignore.append(np.zeros(len(boxes), bool))
    return frames


def test_training_runs_end_to_end_and_the_loss_falls():
    frames = _synthetic_frames()
    model_config = CenterNetConfig(channels=8, head_channels=8, input_scale=1.0)
    config = TrainingConfig(epochs=15, batch=4, crop_height=32, crop_width=48, lr=1e-2, threads=1)
    model, metrics = train_centernet(frames, model_config, config, progress=False)
    losses = metrics["loss_per_epoch"]
    assert len(losses) == 15 and np.mean(losses[-3:]) < 0.75 * np.mean(losses[:3])
    # Same seed, same weights.
    again, _ = train_centernet(frames, model_config, dataclasses.replace(config, epochs=2), progress=False)
    twice, _ = train_centernet(frames, model_config, dataclasses.replace(config, epochs=2), progress=False)
    for a, b in zip(again.state_dict().values(), twice.state_dict().values()):
        torch.testing.assert_close(a, b)


def test_weights_round_trip_and_bad_weights_are_one_line(tmp_path):
    from hrcdata.detectors.centernet import save_weights

    config = CenterNetConfig(channels=4, head_channels=4)
    model = CenterNet(config).eval()
    save_weights(tmp_path / "w.pt", model, config, {"epochs": 1}, {}, "hrcdata detector train x.mcap --out w.pt")
    det = load_detector("centernet", tmp_path / "w.pt", blemish=False, score_threshold=0.0)
    img = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    assert [d.box for d in det.detect(img)] == [d.box for d in CenterNetDetector(model, config, 0.0).detect(img)]
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    for path, message in ((tmp_path / "missing.pt", "no such detector weights file"),
                          (tmp_path / "bad.pt", "not readable detector weights")):
        with pytest.raises(BadInputError, match=message) as err:
            load_detector("centernet", path)
        assert "\n" not in str(err.value)
    with pytest.raises(BadInputError, match="unknown detector kind"):
        load_detector("yolo")


# ----------------------------------------------------------------------------- classical
def _hsv_colour(h, s, v):
    return tuple(int(c) for c in cv2.cvtColor(np.uint8([[[h, s, v]]]), cv2.COLOR_HSV2RGB)[0, 0])


def test_classical_detector_finds_a_synthetic_onion_and_glove():
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = _hsv_colour(65, 110, 90)                              # the belt's green
    cv2.ellipse(img, (80, 100), (12, 11), 0, 0, 360, _hsv_colour(18, 160, 170), -1)     # 25 px onion
    cv2.ellipse(img, (200, 100), (12, 11), 0, 0, 360, _hsv_colour(18, 160, 170), -1)
    cv2.circle(img, (203, 97), 3, _hsv_colour(10, 160, 30), -1)     # its blemish
    cv2.rectangle(img, (120, 160), (169, 209), _hsv_colour(109, 220, 160), -1)           # 50 px = 16 cm glove
    cv2.circle(img, (270, 200), 30, _hsv_colour(18, 140, 190), -1)  # a head (19 cm): onion-coloured, too big
    depth = np.full((240, 320), 1.0, np.float32)                    # 25 px at 1 m = 8 cm (fx 312 px)
    dets = ClassicalDetector().detect(img, depth)
    by_label = {}
    for d in dets:
        by_label.setdefault(d.label, []).append(d.box)
    assert sorted(by_label) == ["glove", "onion_blemished", "onion_good"]
    np.testing.assert_allclose(by_label["onion_good"][0], [67.5, 88.5, 92.5, 111.5], atol=1.5)
    np.testing.assert_allclose(by_label["onion_blemished"][0], [187.5, 88.5, 212.5, 111.5], atol=1.5)
    np.testing.assert_allclose(by_label["glove"][0], [119.5, 159.5, 169.5, 209.5], atol=1.5)
    # Without depth the pixel-area test decides; the head is still out.
    assert len([d for d in ClassicalDetector().detect(img) if d.label.startswith("onion")]) == 2


def test_classical_detector_takes_a_dyed_sleeve_end_on_for_no_onion():
    """The human's sleeve seen from above, an arm hanging down: an onion's size and
    fill, red skin hue, but a dye's saturation (204, the cell's shirt) that no onion
    skin has (135-169). A red onion (hue 3, S 158) beside it is kept."""
    from hrcdata.detectors.classical import ClassicalConfig

    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = _hsv_colour(0, 0, 120)                                  # the grey floor
    cv2.circle(img, (80, 100), 13, _hsv_colour(1, 204, 121), -1)     # the sleeve end-on, 8 cm at 1 m
    cv2.circle(img, (200, 100), 12, _hsv_colour(3, 158, 130), -1)    # a red onion
    depth = np.full((240, 320), 1.0, np.float32)
    boxes = [d.box for d in ClassicalDetector().detect(img, depth) if d.label.startswith("onion")]
    assert len(boxes) == 1 and abs(0.5 * (boxes[0][0] + boxes[0][2]) - 200) < 2, boxes
    # The gate is what drops it: without it both are onions.
    ungated = ClassicalDetector(ClassicalConfig(onion_s_max_median=255)).detect(img, depth)
    assert len([d for d in ungated if d.label.startswith("onion")]) == 2


def test_classical_detector_splits_touching_onions_not_heads_or_arms():
    """Two and three onions touching on the belt are one skin component, too large for an
    onion: split at their necks, each is found in its place. A head (one disc too
    large) and an arm (a bar) have one core and stay out."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = _hsv_colour(65, 110, 90)
    skin = _hsv_colour(18, 160, 170)
    pair = [(60, 60), (82, 60)]                                      # 11 px = 3.5 cm radius at 1 m
    row = [(200, 40), (200, 62), (200, 84)]
    for centre in pair + row:
        cv2.circle(img, centre, 11, skin, -1)
    cv2.circle(img, (80, 180), 30, skin, -1)                         # a head, 19 cm
    cv2.rectangle(img, (180, 170), (274, 200), skin, -1)             # an arm, 30 x 10 cm
    depth = np.full((240, 320), 1.0, np.float32)
    boxes = sorted(d.box for d in ClassicalDetector().detect(img, depth) if d.label.startswith("onion"))
    expected = sorted((x - 11.5, y - 11.5, x + 11.5, y + 11.5) for x, y in pair + row)
    assert len(boxes) == len(expected)
    np.testing.assert_allclose(boxes, expected, atol=2.0)
    from hrcdata.detectors.classical import ClassicalConfig
    assert ClassicalDetector(ClassicalConfig(split_max=1)).detect(img, depth) == []  # never split: all too large


def test_classical_detector_keeps_onions_cut_off_by_the_border_or_an_occluder_not_free_strips():
    """A thin sliver is no onion shape on its own (aspect over 2.5), unless the onion
    goes on where it is cut: at the image border, or behind something nearer the camera
    (depth). The same strip on the open belt stays out."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = _hsv_colour(65, 110, 90)
    skin = _hsv_colour(18, 160, 170)
    depth = np.full((240, 320), 1.0, np.float32)
    cv2.circle(img, (-7, 60), 12, skin, -1)                          # 5 px of it inside the left border
    cv2.circle(img, (160, 60), 12, skin, -1)                         # an onion behind a box 30 cm nearer
    cv2.rectangle(img, (153, 30), (200, 90), _hsv_colour(0, 0, 128), -1)
    depth[30:91, 153:201] = 0.7
    cv2.rectangle(img, (100, 170), (105, 193), skin, -1)             # a 6 x 24 px strip in the open
    dets = [d for d in ClassicalDetector().detect(img, depth) if d.label.startswith("onion")]
    boxes = sorted(d.box for d in dets)
    assert len(boxes) == 2, boxes
    is_skin = (img == skin).all(axis=2)

    def drawn(c0, c1):                                               # the skin pixels' box in those columns
        ys, xs = np.nonzero(is_skin[:120, c0:c1])
        return [xs.min() + c0 - 0.5, ys.min() - 0.5, xs.max() + c0 + 0.5, ys.max() + 0.5]

    np.testing.assert_allclose(boxes[0], drawn(0, 20), atol=1.0)     # the border sliver
    np.testing.assert_allclose(boxes[1], drawn(140, 153), atol=1.0)  # left of the box
    assert boxes[1][2] - boxes[1][0] < (boxes[1][3] - boxes[1][1]) / 2.5
    from hrcdata.detectors.classical import ClassicalConfig
    never = ClassicalDetector(ClassicalConfig(truncated_share=1.0))
    assert [d for d in never.detect(img, depth) if d.label.startswith("onion")] == []


# ----------------------------------------------------------------------------- evaluation
def test_evaluation_counts_against_hand_made_cases():
    labels = FrameLabels(np.array([[0, 0, 20, 20], [40, 40, 60, 60], [100, 0, 140, 40], [200, 200, 203, 203]],
                                  np.float32), np.array([GOOD, BLEMISHED, GLOVE, GOOD]),
                         np.array([False, False, False, True]))
    tally = DetectionTally()
    tally.add(labels, [Detection((0, 0, 20, 20), 0.9, "onion_good"),           # hit
                       Detection((41, 41, 61, 61), 0.8, "onion_good"),         # right place, wrong class
                       Detection((100, 0, 140, 40), 0.7, "glove"),             # hit
                       Detection((200, 200, 203, 203), 0.6, "onion_good")],    # on an ignored box: no FP
              320, 240)
    r = tally.result()
    assert r["ap50"]["onion_good"] == pytest.approx(1.0) and r["ap50"]["glove"] == pytest.approx(1.0)
    assert r["ap50"]["onion_blemished"] == pytest.approx(0.0)
    assert r["confusion"]["counts"] == [[1, 0], [1, 0]] and r["blemish_accuracy"] == pytest.approx(0.5)


# ----------------------------------------------------------------------------- CLI
def test_cli_train_and_eval_on_a_recording(recording, tmp_path, capsys):
    from hrcdata.cli import main

    weights = tmp_path / "w.pt"
    assert main(["detector", "train", str(recording), "--out", str(weights), "--epochs", "1", "--every", "5",
                 "--channels", "4", "--head-channels", "4", "--crop-height", "32", "--crop-width", "48",
                 "--min-visible-px", "0", "--quiet"]) == 0
    assert main(["detector", "train", str(recording), "--out", str(weights), "--quiet"]) == 2   # --out rule
    capsys.readouterr()
    assert main(["detector", "eval", str(recording), "--weights", str(weights), "--every", "5", "--json",
                 "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["ap50"]) == set(LABELS) and result["frames"] > 0
    assert main(["detector", "eval", str(recording), "--classical", "--every", "5", "--quiet"]) == 0
    assert "classical+blemish: AP@0.5" in capsys.readouterr().out   # the blemish classifier by default


def test_cli_refuses_recordings_without_ground_truth_and_missing_weights(tmp_path, capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_recording_support import STATIC_TRANSFORMS, synthetic_ticks

    from hrcdata.cli import main
    from hrcdata.recording.writer import EpisodeWriter

    bag = tmp_path / "real.mcap"
    with EpisodeWriter(bag, static_transforms=STATIC_TRANSFORMS) as w:
        for tick in synthetic_ticks(3):
            w.write_tick(dataclasses.replace(tick, groundtruth={}))
    assert main(["detector", "eval", str(bag), "--classical"]) == 2
    err = capsys.readouterr().err
    assert "no /groundtruth/cameras" in err and len(err.strip().splitlines()) == 2   # the file, then the summary
    assert main(["detector", "eval", str(bag), "--weights", str(tmp_path / "none.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hrcdata: error:") and "no such detector weights file" in err and "\n" not in err
    assert main(["detector", "train", str(bag), "--out", str(tmp_path / "w.pt"), "--quiet"]) == 2
    assert "no /groundtruth/cameras" in capsys.readouterr().err
    assert not (tmp_path / "w.pt").exists()


def test_shipped_weights_load_and_travel_in_the_wheel():
    import tomllib
    from pathlib import Path

    from hrcdata.detectors.loading import DEFAULT_BLEMISH_WEIGHTS, DEFAULT_WEIGHTS

    root = Path(__file__).resolve().parents[1]
    package_data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for weights in (DEFAULT_WEIGHTS, DEFAULT_BLEMISH_WEIGHTS):
        assert any(weights.match(pattern) for pattern in package_data["hrcdata.detectors"])
        assert weights.stat().st_size < 5_000_000
    det = load_detector()   # with the shipped blemish classifier on its onions
    assert det.name == "centernet+blemish" and isinstance(det.detect(np.zeros((96, 128, 3), np.uint8)), list)
    assert load_detector(blemish=False).name == "centernet"


def test_box_fusion_keeps_what_either_finds_and_ranks_agreement_first():
    from hrcdata.detectors.base import Detection
    from hrcdata.detectors.fusion import FusedDetector, fuse

    a = [Detection((10, 10, 30, 30), 0.9, "onion_good"), Detection((100, 100, 120, 120), 0.8, "onion_good"),
         Detection((50, 50, 90, 90), 0.7, "glove")]
    b = [Detection((12, 10, 32, 30), 0.3, "onion_blemished"), Detection((52, 50, 92, 90), 0.6, "onion_good")]
    out = fuse([a, b])
    # The onion both saw: one box, the score-weighted mean, score (0.9 + 0.3) / 2, the best member's label.
    both = [d for d in out if abs(d.box[0] - 10.5) < 1e-6]
    assert len(both) == 1 and both[0].score == pytest.approx(0.6) and both[0].label == "onion_good"
    assert both[0].box == pytest.approx((10.5, 10, 30.5, 30))
    # An onion only one found keeps half its score; a glove and an onion never merge.
    assert any(d.box == (100, 100, 120, 120) and d.score == pytest.approx(0.4) for d in out)
    assert sum(d.label == "glove" for d in out) == 1 and len(out) == 4
    assert [d.score for d in out] == sorted((d.score for d in out), reverse=True)

    class Fixed:
        def __init__(self, dets, name):
            self.dets, self.name = dets, name

        def detect(self, color, depth_m=None):
            return self.dets

    assert FusedDetector([Fixed(a, "x"), Fixed(b, "y")]).detect(None) == out
    with pytest.raises(ValueError, match="two detectors"):
        FusedDetector([Fixed(a, "x")])
