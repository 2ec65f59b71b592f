"""The typed labeler's learned classifiers (`labelers.sorting.typed_nets`) and their
training (`typed_training`): the crop and the windows against hand-made inputs, signal
events on hand-made frame classes, the training loop on synthetic classes it must learn
(a glove with a thumb bar up or down, a wrist turned out and back one way or the other),
the shipped weights' header, and bad weights as one line."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hrcdata.errors import BadInputError
from hrcdata.labelers.sorting import typed_nets as N
from hrcdata.labelers.sorting import typed_training as T
from hrcdata.labelers.sorting.typed import DOWN, NONE, UP


def test_glove_crop_centres_the_blob_and_pads_past_the_image():
    color = np.zeros((40, 60, 3), np.uint8)
    mask = np.zeros((40, 60), np.uint8)
    mask[10:20, 20:30] = 1
    color[mask > 0] = (0, 0, 255)
    crop = N.glove_crop(color, mask, (20, 10, 10, 10))
    assert crop.shape == (4, N.CROP_PX, N.CROP_PX) and crop.dtype == np.float32
    inside = crop[3] > 0.5
    rows, cols = np.flatnonzero(inside.any(1)), np.flatnonzero(inside.any(0))
    # 10 px of blob in a 15 px square: two thirds of the crop, centred.
    assert abs((rows[0] + rows[-1]) / 2 - (N.CROP_PX - 1) / 2) <= 1 and abs((cols[0] + cols[-1]) / 2 - (N.CROP_PX - 1) / 2) <= 1
    assert 14 <= len(rows) <= 18
    core = crop[3] > 0.99  # away from the edge, which the resize blends
    assert core.sum() > 100 and np.allclose(crop[2][core], 1.0, atol=0.02) and np.allclose(crop[0][core], 0.0)
    # A blob at the image's corner: the crop runs past it, zeros there.
    corner = np.zeros((40, 60), np.uint8)
    corner[:6, :6] = 1
    crop = N.glove_crop(color, corner, (0, 0, 6, 6))
    assert crop[3, 0, 0] == 0 and crop[3, N.CROP_PX // 2, N.CROP_PX // 2] > 0.5


def test_signal_windows_are_centred_and_zero_past_the_ends():
    v = np.arange(5 * 2, dtype=float).reshape(5, 2)
    w = N.signal_windows(v, 3)
    assert w.shape == (5, 2, 3)
    assert np.allclose(w[2], v[1:4].T)
    assert np.allclose(w[0, :, 0], 0) and np.allclose(w[0, :, 1:], v[:2].T)
    assert np.allclose(w[4, :, 2], 0)


def test_signal_events_join_a_flipped_turn_and_drop_blips():
    frames = np.array([0, UP, 0, 0, 0, UP, UP, DOWN, DOWN, UP, 0, 0, DOWN, 0, DOWN, DOWN, 0, 0, 0])
    out = N.signal_events(frames)
    # A lone frame is a blip; the turn out (UP) and back (DOWN) is one SpeedUp, in its majority;
    # two DOWN runs a frame apart are one SlowDown.
    assert out[1] == NONE
    assert (out[5:10] == UP).all()
    assert (out[12:16] == DOWN).all() and out[16] == NONE
    assert (N.signal_events(np.array([0, DOWN, DOWN, 0])) == NONE).all()  # shorter than MIN_SIGNAL_FRAMES


def _synthetic_gloves(n, rng):
    """Crops of a fist (a block) with a thumb bar above (UP), below (DOWN) or none, jittered."""
    crops, classes = [], []
    for k in range(n):
        label = N.CLASSES[k % 3]
        mask = np.zeros((30, 30), np.uint8)
        x, y = rng.integers(6, 10, size=2)
        mask[y + 6:y + 14, x:x + 14] = 1
        tx = x + int(rng.integers(3, 9))
        if label == UP:
            mask[y:y + 6, tx:tx + 3] = 1
        elif label == DOWN:
            mask[y + 14:y + 20, tx:tx + 3] = 1
        color = np.zeros((30, 30, 3), np.uint8)
        color[mask > 0] = (20, 40, int(rng.integers(180, 255)))
        ys, xs = np.nonzero(mask)
        box = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
        crops.append(N.glove_crop(color, mask, box))
        classes.append(N.CLASSES.index(label))
    return T.Examples(np.stack(crops), np.array(classes), np.zeros(n, np.int64), np.zeros(n, np.int64))


def _synthetic_signals(n, rng, joints=7):
    """Windows of arm velocities: noise, or the last joint turning out and back (+ first: UP)."""
    windows, classes = [], []
    t = np.arange(N.SIGNAL_WINDOW)
    for k in range(n):
        label = N.CLASSES[k % 3]
        v = 0.05 * rng.standard_normal((N.SIGNAL_WINDOW, joints))
        if label == NONE and k % 2:  # an arm motion, not a signal: every joint moving
            v += rng.uniform(0.5, 1.5, joints) * np.sin(np.pi * t / (N.SIGNAL_WINDOW - 1))[:, None]
        elif label != NONE:
            turn = np.sin(2 * np.pi * t / (N.SIGNAL_WINDOW - 1)) * rng.uniform(0.8, 1.5)
            v[:, -1] += turn if label == UP else -turn
        windows.append(v.T.astype(np.float32))
        classes.append(N.CLASSES.index(label))
    return T.Examples(np.stack(windows), np.array(classes), np.zeros(n, np.int64), np.zeros(n, np.int64))


@pytest.mark.parametrize("kind", ["gesture", "signal"])
def test_training_learns_synthetic_classes(kind):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    if kind == "gesture":
        train, test, model, augment = (_synthetic_gloves(300, rng), _synthetic_gloves(90, rng), N.GestureNet(),
                                       T._augment_crops)
    else:
        train, test, model, augment = (_synthetic_signals(300, rng), _synthetic_signals(90, rng), N.SignalNet(7),
                                       T._augment_windows)
    before = T.class_metrics(N.predict_indices(model, test.inputs), test.classes)["accuracy"]
    T._fit(model, train, augment, epochs=12, seed=0)
    after = T.class_metrics(N.predict_indices(model, test.inputs), test.classes)
    assert after["accuracy"] >= 0.95 > before
    assert min(after[c]["recall"] for c in ("up", "down", "none")) >= 0.9


def test_a_class_missing_from_the_training_frames_is_one_line():
    rng = np.random.default_rng(1)
    data = _synthetic_signals(30, rng)
    data.classes[data.classes == N.CLASSES.index(DOWN)] = T.IGNORED
    with pytest.raises(BadInputError, match="no frame of SlowDown for the signal network"):
        T._fit(N.SignalNet(7), data, T._augment_windows, epochs=1, seed=0, network="signal", names=T.SIGNAL_NAMES)


def test_the_shipped_weights_load_and_say_what_they_were_trained_on():
    nets = N.load_typed_nets()
    assert nets.joints == 7 and abs(nets.fps - 10.0) < 0.5
    held = nets.metrics["held_out"]
    assert held["gesture"]["accuracy"] >= 0.9 and nets.metrics["training_recordings"]
    with pytest.raises(BadInputError, match="trained on an arm of 7"):
        nets.check_joints(6, "x.mcap")
    with pytest.raises(BadInputError, match="30.0 Hz"):
        nets.signal_frames(np.zeros((20, 7)), 30.0, "x.mcap")


def test_weights_of_another_kind_are_one_line(tmp_path):
    from hrcdata.fileio import write_weights_document

    other = tmp_path / "other.pt"
    write_weights_document(other, {"format": "hrcdata.sanet/1"})
    with pytest.raises(BadInputError) as err:
        N.load_typed_nets(other)
    assert "\n" not in str(err.value) and "not typed labeler weights" in str(err.value)
    bad = tmp_path / "bad.pt"
    write_weights_document(bad, {"format": N.WEIGHTS_FORMAT, "joints": 7, "fps": 10.0, "crop_px": N.CROP_PX,
                                 "window": N.SIGNAL_WINDOW, "gesture": {}, "signal": {}})
    with pytest.raises(BadInputError, match="do not fit"):
        N.load_typed_nets(bad)
    with pytest.raises(BadInputError, match="no such"):
        N.load_typed_nets(tmp_path / "none.pt")


def test_weights_round_trip_and_the_resume_key_follows_them(tmp_path):
    from hrcdata.extraction import Pipeline, PipelineOptions

    torch.manual_seed(3)
    nets = N.TypedNets(N.GestureNet(), N.SignalNet(7), 7, 10.0, {"held_out": {}})
    path = tmp_path / "typed.pt"
    N.save_typed_nets(path, nets)
    back = N.load_typed_nets(path)
    crops = _synthetic_gloves(12, np.random.default_rng(2)).inputs
    windows = _synthetic_signals(12, np.random.default_rng(2)).inputs
    with torch.no_grad():
        assert torch.equal(nets.gesture(torch.from_numpy(crops)), back.gesture(torch.from_numpy(crops)))
        assert torch.equal(nets.signal(torch.from_numpy(windows)), back.signal(torch.from_numpy(windows)))
    assert (back.joints, back.fps) == (7, 10.0)
    # A done recording is redone when the typed labeler or its weights' content change.
    mine = Pipeline(typed=True, options=PipelineOptions(typed_weights=str(path)))
    keys = {Pipeline().key(), Pipeline(typed=True).key(), Pipeline(typed=True, typed_labeler="rules").key(), mine.key()}
    assert len(keys) == 4
    before = mine.key()
    torch.manual_seed(4)
    N.save_typed_nets(path, N.TypedNets(N.GestureNet(), N.SignalNet(7), 7, 10.0))
    assert mine.key() != before
