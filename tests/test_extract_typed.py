"""`hrcdata record sorting --typed` -> `hrcdata extract --typed` end to end: an 8.5 s typed
episode (320x240, the two cameras extraction reads) in which the human tires at once,
signals ThumbsDown, rests, recovers and signals ThumbsUp while the Panda signals SpeedUp; the
gestures (from the glove in cam_robot) and the robot's mode (from /joint_states) against
the recording's truth, the sorting-typed format-3 dataset. Bad input: --typed on an
untyped recording is one line and a non-zero exit, nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcdata.cli import main

pytest.importorskip("pybullet")

# Batch seed 11: episode 0's human tires at its first step and shows both gestures by 7.7 s
# (found with run_task, the same episode without rendering).
TYPED = ["record", "sorting", "--typed", "--seconds", "8.5", "--seed", "11", "--width", "320", "--height", "240",
         "--cameras", "cam_robot,cam_human", "--passerby-stop", "0", "--passerby-crossings", "0",
         "--passerby-rate", "0", "--quiet"]


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    root = tmp_path_factory.mktemp("typed_extract")
    assert main([*TYPED, "--out", str(root / "rec")]) == 0
    path = root / "rec" / "sorting-typed_11_000.mcap"
    # The rules (faster here than SA-Net): the typed labels do not depend on the sorting labeler.
    assert main(["extract", str(path), "--typed", "--labeler", "rules", "--out", str(root / "ds"), "--quiet"]) == 0
    return path, root / "ds"


def test_gestures_and_modes_match_the_truth(extracted):
    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.extraction.episodes import _truth_by_stamp
    from hrcdata.irl import sorting_typed as D
    from hrcdata.recording import Recording

    path, out = extracted
    doc = json.loads((out / "dataset.json").read_text())
    assert doc["domain"] == "sorting-typed" and doc["format"] == "hrcdata.trajectories/3"
    ds = TrajectoryDataset.read(out)
    steps = ds.steps
    human, robot = steps[steps.agent == "human"], steps[steps.agent == "robot"]
    with Recording(path) as recording:
        truth = _truth_by_stamp(recording)
    stamps = np.array(sorted(truth))
    # Each true gesture is labelled: a human step with its gesture holds the middle of the true one's hold.
    shown = [s for s in stamps if truth[s]["human"]["gesture_shown"]]
    true_gestures = {truth[s]["human"]["gesture"] for s in shown}
    assert true_gestures == {"ThumbsUp", "ThumbsDown"}
    for gesture in true_gestures:
        held = [s for s in shown if truth[s]["human"]["gesture"] == gesture]
        middle = held[len(held) // 2]
        rows = human[(human.gesture == gesture)]
        assert len(rows) >= 1, f"no {gesture} step extracted"
        assert (np.abs(rows.stamp_ns.to_numpy() - middle) < 1.5e9).any()
    # No gesture is labelled where the truth has none (every labelled one is true there).
    labelled = human[human.gesture.isin(["ThumbsUp", "ThumbsDown"])]
    assert (labelled.gesture.to_numpy(str) == labelled.gt_action.map(lambda a: D.ACTIONS[a]).to_numpy(str)).all()
    # The human's type follows its gestures: Fatigued from ThumbsDown to before ThumbsUp.
    types = human.type.to_numpy(str)
    down = int(np.flatnonzero(human.gesture.to_numpy(str) == "ThumbsDown")[0])
    assert types[down] == "Fatigued" and types[0] in ("Unfatigued", "Fatigued")
    # The Panda's SpeedUp (its wrist's turn in /joint_states) is labelled where the truth has it.
    speed_up = robot[robot.gesture == "SpeedUp"]
    assert len(speed_up) == 1 and D.ACTIONS[int(speed_up.gt_action.iloc[0])] == "SpeedUp"
    # The robot's mode from its signals and joint speeds against the truth of its steps (a loose bound).
    seen = robot[robot.type.notna() & robot.gt_state.notna()]
    true_mode = np.array([D.TYPES["robot"][int(D.decode(int(s))[1])] for s in seen.gt_state])
    assert np.mean(seen.type.to_numpy(str) == true_mode) >= 0.6
    # Typed states: base + 96·(type + 2·indication), with the labelled type.
    base, typ, _ = D.decode(human.obs_state[human.obs_state >= 0].to_numpy())
    assert (base < D.N_BASE).all()
    names = np.array(D.TYPES["human"])[typ]
    assert (names == human.type[human.obs_state >= 0].to_numpy(str)).all()


def test_typed_labels_on_an_untyped_recording_are_one_line(tmp_path, capsys):
    assert main(["record", "sorting", "--seconds", "0.5", "--seed", "1", "--width", "96", "--height", "72",
                 "--passerby-stop", "0", "--out", str(tmp_path / "rec"), "--quiet"]) == 0
    path = tmp_path / "rec" / "sorting_1_000.mcap"
    capsys.readouterr()
    code = main(["extract", str(path), "--typed", "--out", str(tmp_path / "ds"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1
    assert "not a typed recording" in err[0] and "record sorting --typed" in err[0]
    assert not (tmp_path / "ds").exists()


def test_the_shipped_classifiers_on_an_unseen_recordings_frames(extracted):
    """The shipped typed labeler (trained on other seeds) against the truth frame by frame."""
    from hrcdata.labelers.sorting import typed_training as T
    from hrcdata.labelers.sorting.typed_nets import CLASSES, load_typed_nets

    path, _ = extracted
    nets = load_typed_nets()
    from pathlib import Path
    assert path.name not in {Path(p).name for p in nets.metrics["training_recordings"]}
    gestures, signals, fps = T.read_examples(path)
    g = T.class_metrics(np.asarray([CLASSES.index(v) for v in nets.gestures(gestures.inputs)]), gestures.classes)
    assert g["up"]["frames"] > 0 and g["down"]["frames"] > 0
    assert g["accuracy"] >= 0.95 and g["up"]["recall"] >= 0.9 and g["down"]["recall"] >= 0.9
    velocities = signals.inputs[:, :, signals.inputs.shape[2] // 2]  # each window's own frame
    s = T.class_metrics(np.asarray([CLASSES.index(v) for v in nets.signal_frames(velocities, fps)]), signals.classes)
    assert s["up"]["frames"] > 0 and s["up"]["recall"] >= 0.8 and s["up"]["precision"] >= 0.8


def test_the_rules_label_the_same_gestures(extracted, tmp_path):
    from hrcdata.datasets.trajectories import TrajectoryDataset

    path, out = extracted
    assert main(["extract", str(path), "--typed", "--typed-labeler", "rules", "--labeler", "rules",
                 "--out", str(tmp_path / "ds"), "--quiet"]) == 0
    doc = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert doc["provenance"]["typed_labeler"] == "rules"
    nets, rules = (TrajectoryDataset.read(p).steps for p in (out, tmp_path / "ds"))
    signals = ["ThumbsUp", "ThumbsDown", "SpeedUp"]
    assert sorted(nets[nets.gesture.isin(signals)].gesture) == sorted(rules[rules.gesture.isin(signals)].gesture)


def test_typed_labeler_bad_input_is_one_line(extracted, tmp_path, capsys):
    path, _ = extracted
    capsys.readouterr()
    # One recording whose Panda never slows down: no SlowDown frame to learn from.
    code = main(["labeler", "train-typed", str(path), "--out", str(tmp_path / "w.pt"), "--epochs", "1", "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1 and "no frame of SlowDown for the signal network" in err[0]
    assert not (tmp_path / "w.pt").exists()
    code = main(["extract", str(path), "--typed-weights", str(tmp_path / "w.pt"), "--out", str(tmp_path / "ds"),
                 "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1 and "give --typed too" in err[0]
    code = main(["extract", str(path), "--typed", "--typed-labeler", "rules", "--typed-weights", str(path),
                 "--out", str(tmp_path / "ds"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1 and "the rules read none" in err[0]
    code = main(["extract", str(path), "--typed", "--typed-weights", str(tmp_path / "none.pt"), "--out",
                 str(tmp_path / "ds"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1 and "no such typed labeler weights" in err[0]
    assert not (tmp_path / "ds").exists()
