"""The visibility truth and the `occluded` flag scored against it
(`hrcdata.extraction.occlusion_truth`), and the cell's occluders that make it: a
passer-by who stops in front of a camera, a screen over part of a camera's view."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hrcdata.extraction.occlusion_truth import (AgentVisibility, deciding_cameras, flag_counts, score_dataset,
                                                score_steps, visibility_truth)
from hrcdata.rigs.spec import AgentRig, CameraRole, RigSpec

QUIET = dict(passerby_rate_per_min=0.0, lighting_switch_rate_per_min=0.0, lighting_switches_per_episode=0)


# ----------------------------------------------------------------------------- analytic
def _visibility():
    """Three decisions of 4 frames each over two cameras, min_pixels 10: decision 1 seen
    in one frame through its second camera's held onion, decision 2 never (its 9 pixels
    are below the bar), decision 3 in every frame by its hand."""
    hand = np.array([[0, 0], [0, 5], [0, 0], [0, 0],
                     [9, 9], [0, 0], [9, 0], [0, 9],
                     [12, 0], [0, 30], [10, 10], [11, 0]])
    held = np.zeros_like(hand)
    held[2, 1] = 10
    return AgentVisibility("human", ("cam_a", "cam_b"), np.arange(12, dtype=np.int64) * 100,
                           np.repeat([1, 2, 3], 4), hand, held, 10)


def test_a_decision_is_occluded_when_no_frame_of_it_is_seen():
    v = _visibility()
    assert v.seen.tolist() == [False, False, True, False] + [False] * 4 + [True] * 4
    assert v.decisions() == {1: False, 2: True, 3: False}
    # A step is judged by the decision of the frame at its stamp (or the last one before it).
    assert v.occluded_at([0, 450, 799, 800, 5000]).tolist() == [False, True, True, False, False]


def test_flag_counts_precision_and_recall():
    c = flag_counts([True, True, False, False, True, False], [True, False, True, False, True, False])
    assert (c["tp"], c["fp"], c["fn"], c["flagged"], c["truly_occluded"], c["steps"]) == (2, 1, 1, 3, 3, 6)
    assert c["precision"] == pytest.approx(2 / 3) and c["recall"] == pytest.approx(2 / 3)
    none = flag_counts([False, False], [False, False])
    assert none["precision"] is None and none["recall"] is None


def test_the_deciding_cameras_are_the_facing_and_the_verdict_camera():
    agents = {"robot": AgentRig(hand_frame="tcp"), "human": AgentRig(hand_label="glove")}
    rig = RigSpec(name="r", task="sorting", agents=agents,
                  cameras={"a": CameraRole("human", ("robot",)), "b": CameraRole("robot"), "c": CameraRole()})
    assert deciding_cameras(rig, "human") == ("a",)
    assert deciding_cameras(rig, "robot") == ("b", "a")
    assert deciding_cameras(rig, "robot", "facing") == ("b",)


def test_score_steps_on_hand_built_truth(monkeypatch):
    import hrcdata.extraction.occlusion_truth as ot

    monkeypatch.setattr(ot, "visibility_truth", lambda recording, rig, min_pixels, cameras: {"human": _visibility()})
    steps = pd.DataFrame({"episode": 0, "agent": "human", "stamp_ns": [100, 500, 900, 1100],
                          "occluded": [False, True, True, False], "absent": False})
    s = score_steps(steps, ["fake.mcap"], min_pixels=10)
    assert s["agents"]["human"] == {"steps": 4, "flagged": 2, "truly_occluded": 1, "tp": 1, "fp": 1, "fn": 0,
                                    "precision": 0.5, "recall": 1.0}
    assert s["decisions"]["human"] == {"decisions": 3, "truly_occluded": 1, "flagged": 1}
    assert s["decision_recall"] == 1.0 and s["all"]["steps"] == 4
    # The wrong flag (stamp 900: decision 3's frame 9, which only cam_b shows) is in a
    # decision cam_a, the facing camera, shows in its other frames.
    assert s["false_positives"]["human"] == {"other_camera": 0, "long_decision": 0, "partly_seen": 1, "seen": 0}


def test_wrong_flags_are_explained_by_what_each_camera_saw():
    """Decision 1 only cam_b shows; decision 2 cam_a shows at its end; decision 3 is long
    (13 frames, median 4) and cam_a shows its last frames; decision 4 cam_a shows."""
    from hrcdata.extraction.occlusion_truth import _wrong_flag_causes

    n = [4, 4, 13, 4, 4]
    decision = np.repeat([1, 2, 3, 4, 5], n)
    hand = np.zeros((sum(n), 2), np.int64)
    hand[1, 1] = 50                      # decision 1: cam_b only
    hand[7, 0] = 50                      # decision 2: cam_a, last frame
    hand[19:21, 0] = 50                  # decision 3: cam_a, last two frames
    hand[21:25, 0] = 50                  # decision 4: cam_a throughout
    v = AgentVisibility("human", ("cam_a", "cam_b"), np.arange(sum(n), dtype=np.int64), decision, hand,
                        np.zeros_like(hand), 10)
    stamps = np.array([0, 4, 10, 22, 26])   # a step in each decision (frame = stamp)
    flagged = np.ones(5, bool)
    truth = v.occluded_at(stamps)
    assert truth.tolist() == [False, False, False, False, True]
    assert _wrong_flag_causes(v, stamps, flagged, truth) == ["other_camera", "partly_seen", "long_decision", "seen"]


# ----------------------------------------------------------------------------- a tiny recording
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A 10 s episode at 64x48 whose passer-by stops 5 s in front of cam_robot."""
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("occl")
    assert main(["record", "sorting", "--episodes", "1", "--seconds", "10", "--width", "64", "--height", "48",
                 "--passerby-rate", "0", "--passerby-stop", "5", "--seed", "3", "--jobs", "1", "--quiet",
                 "--out", str(out / "r")]) == 0
    return sorted((out / "r").glob("*.mcap"))[0]


@pytest.mark.slow
def test_the_flag_is_scored_against_the_visibility_truth_of_a_recording(tiny, tmp_path):
    from hrcdata.extraction import Pipeline, extract_batch, to_dataset

    vis = visibility_truth(tiny, min_pixels=2)
    assert vis["human"].cameras == ("cam_robot", "cam_human") and vis["robot"].cameras == ("cam_human", "cam_robot")
    # The stop hides the human's hand from cam_robot for seconds.
    hidden = vis["human"].hand_pixels[:, 0] < 2
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, hidden.astype(int), 0])))[::2]
    assert runs.max() >= 20, runs
    batch = extract_batch([tiny], Pipeline(perception="oracle"), jobs=1)
    ds = to_dataset(batch.episodes, {"generator": "test"})
    ds.write(tmp_path / "ds")
    scores = score_dataset(tmp_path / "ds", min_pixels=2)
    assert scores == score_dataset(ds, [tiny], min_pixels=2)
    for agent, counts in scores["agents"].items():
        rows = ds.steps[ds.steps["agent"] == agent].sort_values("stamp_ns")
        truth = vis[agent].occluded_at(rows["stamp_ns"].to_numpy())
        assert counts == flag_counts(rows["occluded"].to_numpy(bool), truth)
    assert scores["all"]["steps"] == len(ds.steps)


# ----------------------------------------------------------------------------- the occluders
@pytest.mark.slow
def test_a_stopping_passerby_hides_the_agent_the_camera_faces():
    pytest.importorskip("pybullet")
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig

    def glove(stop_s):
        cfg = SortingCellConfig(width=64, height=48, passerby_stop_s=stop_s, **QUIET)
        with SortingCell(cfg, seed=3) as cell:
            ticks = list(cell.run(12.0))
            stops = [w for w in cell.passerby.walks if w["stop_x"] is not None]
        cams = [t.groundtruth["cameras"]["cam_robot"] for t in ticks]
        return (np.array([c["bodies"]["glove"]["pixels"] for c in cams]),
                np.array([c["passerby_pixel_fraction"] for c in cams]), stops)

    pixels, person, stops = glove(5.0)
    assert len(stops) == 1 and stops[0]["camera"] == "cam_robot" and stops[0]["stop_s"] == 5.0
    standing = person > 0.15
    assert standing.sum() >= 40  # 5 s at 10 frames a second, and the walk in and out
    # Standing between cam_robot and the human, it hides the human's glove most of the time.
    assert np.mean(pixels[standing] == 0) > 0.5
    free, _, none = glove(0.0)
    assert not none and np.mean(free[standing] == 0) < 0.2


@pytest.mark.slow
def test_a_screen_hides_its_share_of_the_camera_view():
    pytest.importorskip("pybullet")
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig

    def boxes(**screen):
        cfg = SortingCellConfig(width=64, height=48, passerby_crossings_per_episode=0, **QUIET, **screen)
        with SortingCell(cfg, seed=1) as cell:
            truth = [t.groundtruth["cameras"]["cam_robot"] for t in cell.run(2.0)]
        return [b["box"] for c in truth for b in c["bodies"].values() if b["box"]] + \
               [o["box"] for c in truth for o in c["objects"] if o["box"]]

    screened = boxes(screen_camera="cam_robot", screen_side="left", screen_share=0.5)
    open_view = boxes()
    # Nothing the truth is about shows in the screened (left) half; without it, things do.
    assert screened and min(b[0] for b in screened) >= 30
    assert min(b[0] for b in open_view) < 20
