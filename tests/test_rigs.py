"""The rig as data: the YAML and the metadata record, checked into RigSpec; which rig a
recording is read with; and the reach window following the rig's belt, not the code's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hrcdata.errors import BadInputError
from hrcdata.rigs import RIG_RECORD, RigChoice, default_rig, load_rig, resolve_rig, rig_from_dict
from hrcdata.rigs.spec import RigSpec

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "rig-realsense-two-camera.yaml"


def test_the_sorting_cells_rig_is_the_shipped_default():
    """The simulator builds its rig from its config; with the defaults it is the YAML a
    recording without a rig is read with (one layout, two spellings, held equal here)."""
    from hrcdata.sim.cells import CellFactory

    sim, shipped = CellFactory("sorting").rig(), default_rig("sorting")
    assert (sim.name, sim.task, sim.cameras, sim.agents, sim.base_frame, sim.world_frame) == \
        (shipped.name, shipped.task, shipped.cameras, shipped.agents, shipped.base_frame, shipped.world_frame)
    assert sim.workspace.frame == shipped.workspace.frame
    assert np.allclose(sim.workspace.box, shipped.workspace.box)
    assert sim.task_parameters["belt_speed_m_s"] == shipped.task_parameters["belt_speed_m_s"]
    for agent in ("robot", "human"):
        assert sim.task_parameters["reach_s"][agent] == pytest.approx(shipped.task_parameters["reach_s"][agent])
    assert sim.facing() == {"human": "cam_robot", "robot": "cam_human"}
    assert sim.verdict() == {"human": "cam_human", "robot": "cam_robot"}


def test_the_documented_example_reads_and_round_trips():
    rig = load_rig(EXAMPLE)
    assert rig.facing() == {"human": "front", "robot": "back"}
    assert rig.verdict() == {"robot": "front", "human": "back"}
    assert rig.gripper_joints("robot") == ("finger_joint_left", "finger_joint_right")
    assert rig.task_parameters["belt_speed_m_s"] == 0.05
    again = rig_from_dict(json.loads(rig.to_json()), "round trip")
    assert again == rig


def _doc(**changes) -> dict:
    import yaml
    doc = yaml.safe_load(EXAMPLE.read_text())
    for path, value in changes.items():
        node = doc
        *parents, last = path.split("__")
        for p in parents:
            node = node[p]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return doc


@pytest.mark.parametrize("changes, expected", [
    ({"cameras__front__lens": "wide"}, r"rig.yaml: cameras.front.lens: unknown field; fields: faces, verdict_for"),
    ({"colour": "blue"}, r"rig.yaml: colour: unknown field; fields: rig, task, base_frame"),
    ({"task": "cooking"}, r"rig.yaml: task: unknown task 'cooking'; registered: sorting"),
    ({"agents__dog": {"hand_label": "paw"}}, r"agents.dog: the sorting task has no agent 'dog'; agents: robot, human"),
    ({"cameras__front__faces": "nobody"}, r"cameras.front: names agent 'nobody'; agents: (robot, human|human, robot)"),
    ({"workspace__box": [1, 0, 0, 1, 0, 1]}, r"workspace.box: a workspace needs lo < hi"),
    ({"workspace__box": [0, 1]}, r"workspace.box: must be \[x0, x1, y0, y1, z0, z1\]"),
    ({"task_parameters__speed": 3}, r"task_parameters: speed: unknown parameter of the sorting task; parameters: "
                                    r"belt_speed_m_s, reach_s"),
    ({"task_parameters__belt_speed_m_s": -1}, r"task_parameters: belt_speed_m_s must be a number in \[0, 1\]"),
    ({"task_parameters__reach_s": {"robot": 2.0}}, r"task_parameters: reach_s has no entry for human"),
    ({"agents__robot__hand_label": "arm"}, r"agents.robot: give the hand as exactly one of hand_frame"),
    ({"rig": None}, r"rig.yaml: rig: missing"),
])
def test_a_bad_rig_file_is_one_line_naming_the_file_the_field_and_the_choices(tmp_path, changes, expected):
    import yaml
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(_doc(**changes)))
    with pytest.raises(BadInputError, match=expected) as err:
        load_rig(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_a_file_that_is_not_a_rig_is_refused_in_one_line(tmp_path):
    (tmp_path / "a.yaml").write_text("rig: [unclosed\n")
    with pytest.raises(BadInputError, match="not a YAML rig file"):
        load_rig(tmp_path / "a.yaml")
    with pytest.raises(BadInputError, match="cannot read the rig file"):
        load_rig(tmp_path / "none.yaml")
    (tmp_path / "b.yaml").write_text("- a list\n")
    with pytest.raises(BadInputError, match="must be a mapping"):
        load_rig(tmp_path / "b.yaml")


def test_per_field_overrides_replace_one_field():
    rig = default_rig()
    moved = rig.with_cameras({"robot": "cam_overhead"})
    assert moved.facing() == {"human": "cam_robot", "robot": "cam_overhead"}
    assert moved.verdict() == {"human": "cam_robot", "robot": "cam_overhead"}  # another layout: facing judges
    assert rig.with_cameras(verdict={"human": "cam_overhead"}).verdict() == {"human": "cam_overhead",
                                                                             "robot": "cam_robot"}
    assert rig.with_gripper("robot", ()).gripper_joints("robot") == ()
    with pytest.raises(BadInputError, match="no agent 'dog'"):
        rig.with_cameras({"dog": "cam_robot"})


@pytest.fixture(scope="module")
def fast_belt(tmp_path_factory):
    """A tiny recording of the cell with the belt at 0.05 m/s, another rig seed and
    fewer blemished onions."""
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("rec") / "r"
    assert main(["record", "sorting", "--episodes", "1", "--seconds", "1", "--width", "16", "--height", "12",
                 "--belt-speed", "0.05", "--rig-seed", "4", "--blemished-fraction", "0.2", "--seed", "11",
                 "--jobs", "1", "--quiet", "--out", str(out)]) == 0
    return next(out.glob("*.mcap"))


def test_a_recording_carries_its_rig_and_is_read_with_it(fast_belt):
    from hrcdata.labelers.sorting.reach import cell_reach
    from hrcdata.recording import Recording

    with Recording(fast_belt) as rec:
        assert set(rec.metadata[RIG_RECORD]) == {"task", "spec"}
        resolved = resolve_rig(rec)
    assert resolved.source == "recording" and resolved.note is None
    assert resolved.spec.task_parameters["belt_speed_m_s"] == 0.05
    # The reach window is the recording's belt, not the cell's default 0.03 m/s.
    assert cell_reach("robot", resolved.spec).belt_speed_m_s == 0.05
    assert cell_reach("robot").belt_speed_m_s == 0.03


def test_a_rig_file_wins_and_its_mistakes_name_the_file(fast_belt, tmp_path):
    import yaml
    from hrcdata.recording import Recording

    doc = default_rig().to_dict()
    doc["task_parameters"]["belt_speed_m_s"] = 0.07
    good = tmp_path / "rig.yaml"
    good.write_text(yaml.safe_dump(doc))
    doc["cameras"]["cam_side"] = {"faces": "human"}
    del doc["cameras"]["cam_robot"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with Recording(fast_belt) as rec:
        resolved = resolve_rig(rec, RigChoice(rig_file=str(good)))
        assert resolved.source == f"file:{good}" and resolved.spec.task_parameters["belt_speed_m_s"] == 0.07
        with pytest.raises(BadInputError, match=r"bad.yaml: cameras.cam_side: no camera 'cam_side'.*cameras: cam_"):
            resolve_rig(rec, RigChoice(rig_file=str(bad)))


def test_a_bag_without_a_rig_uses_the_tasks_default_and_says_so(tmp_path):
    """A recording without the hrcdata.rig record (as every bag from elsewhere, and
    hrcdata's own before the record): the task's default rig, with a note."""
    pytest.importorskip("pybullet")
    from hrcdata.recording import Recording
    from hrcdata.recording.batch import record_episode
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    bag = tmp_path / "bare.mcap"
    record_episode(CellFactory("sorting", SortingCellConfig(width=16, height=12)), 1, 0.3, bag)
    with Recording(bag) as rec:
        assert RIG_RECORD not in rec.metadata
        resolved = resolve_rig(rec)
    assert resolved.source == "default:sorting-cell"
    assert "no hrcdata.rig record and no --rig" in resolved.note and "sorting-cell" in resolved.note


def test_a_rig_base_frame_the_tf_never_gives_is_one_line(fast_belt, tmp_path, capsys):
    import yaml
    from hrcdata.cli import main

    doc = default_rig().to_dict()
    doc["base_frame"] = "robot_base_link"
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["perceive", str(fast_belt), "--rig", str(path), "--jobs", "1", "--quiet",
                 "--out", str(tmp_path / "p")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert any("the rig's base_frame 'robot_base_link': no /tf or /tf_static transform names this frame" in e
               for e in err) and not (tmp_path / "p").exists()
    assert main(["perceive", str(fast_belt), "--rig", str(tmp_path / "missing.yaml"), "--quiet",
                 "--out", str(tmp_path / "q")]) == 2
    assert "cannot read the rig file" in capsys.readouterr().err


def test_the_reach_evidence_follows_the_rigs_belt(monkeypatch):
    """The SA-Net labeler builds each agent's reach window from the rig it is given (the
    bug: it used the cell's default 0.03 m/s for every recording)."""
    from hrcdata.labelers.sorting import sanet_labeler

    seen = {}

    def spy(frames, agent, window=None, excluded=None):
        seen[agent] = window
        return np.zeros(len(frames), np.int64)

    monkeypatch.setattr(sanet_labeler, "reach_frames", spy)
    rig = default_rig()
    fast = RigSpec(**{**rig.__dict__, "task_parameters": {"belt_speed_m_s": 0.05, "reach_s": {"robot": 2.0,
                                                                                                  "human": 1.0}}})
    labeler = sanet_labeler.SANetLabeler()
    scene = _still_scene(12)
    probs = {agent: _uniform_probs(labeler, len(scene)) for agent in labeler.models}
    labeler.label_posteriors(scene, probs, fast)
    assert seen["robot"].belt_speed_m_s == 0.05 and seen["robot"].reach_s == 2.0
    labeler.label_posteriors(scene, probs)
    assert seen["robot"].belt_speed_m_s == 0.03


def _still_scene(n):
    from hrcdata.labelers.scene import SceneFrame
    hand = {"robot": np.array([0.0, -0.36, 1.10]), "human": np.array([-0.22, 0.28, 1.05])}
    return [SceneFrame(k * 100_000_000, dict(hand), {"robot": (), "human": ()}, onion_points=np.empty((0, 3)))
            for k in range(n)]


def _uniform_probs(labeler, n):
    heads = {"action": 6, "onion": 4, "eef": 4}
    return {h: np.full((n, k), 1.0 / k) for h, k in heads.items()}


def test_a_hand_frame_the_tf_never_gives_is_one_line_naming_the_rig(fast_belt, tmp_path, capsys):
    import yaml
    from hrcdata.cli import main

    doc = default_rig().to_dict()
    doc["agents"]["robot"]["hand_frame"] = "tool0"
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    capsys.readouterr()
    assert main(["extract", str(fast_belt), "--rig", str(path), "--labeler", "rules", "--jobs", "1", "--quiet",
                 "--out", str(tmp_path / "d")]) != 0
    err = [e for e in capsys.readouterr().err.strip().splitlines() if "error" in e]
    assert any(f"the rig {path}: agents.robot.hand_frame 'tool0': no /tf or /tf_static transform names this frame"
               in e and "panda_grasptarget" in e for e in err), err
    assert not (tmp_path / "d").exists()


def test_a_named_task_refuses_a_rig_of_another_and_an_unnamed_one_takes_the_recordings(fast_belt):
    from hrcdata.recording import Recording

    with Recording(fast_belt) as rec:
        assert resolve_rig(rec, RigChoice(task="sorting", task_given=True)).spec.task == "sorting"
        assert resolve_rig(rec, RigChoice(task="assembly")).spec.task == "sorting"   # a fallback only
        with pytest.raises(BadInputError, match="the rig is for the 'sorting' task, not 'assembly'"):
            resolve_rig(rec, RigChoice(task="assembly", task_given=True))
