"""`hrcdata record assembly` end to end: a whole (fast-played, tiny-image) episode of the
expert team recorded, read back with `hrcdata.recording.Recording`, and its ground truth
held against the task's own rules: the decisions are the task's expert rollout step for
step, the team changes when the called human arrives and when it leaves, the parts'
states follow the subtasks done and their preconditions, and the tag layout travels in
the file."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.tasks import assembly as A

FAST = ["--width", "48", "--height", "36", "--robot-step-s", "0.4", "--human-step-s", "0.4",
        "--human-walk-speed-m-s", "2.5", "--order", "task1", "--quiet"]
SECONDS = 15.0   # the task1 table takes 25 joint steps, ~10 s at these step times, and the walks


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("assembly") / "rec"
    assert main(["record", "assembly", "--seconds", str(SECONDS), "--seed", "3", "--out", str(out), *FAST]) == 0
    path = out / "assembly_3_000.mcap"
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        metadata = rec.metadata
        frames = {}
        for gt in rec.groundtruth(["agents", "team", "parts", "screws", "task"]):
            frames.setdefault(gt.stamp_ns, {})[gt.key] = gt.data
        n_images = sum(1 for _ in rec.frames())
    return path, metadata, [frames[k] for k in sorted(frames)], n_images


def test_the_file_carries_the_rig_and_the_tag_layout(recorded):
    from hrcdata.perception.tag_layout import tag_layout_from_metadata
    from hrcdata.rigs.spec import RIG_RECORD, rig_from_json
    from hrcdata.sim.cells.assembly.config import tag_layout

    path, metadata, frames, n_images = recorded
    rig = rig_from_json(metadata[RIG_RECORD]["spec"], str(path))
    assert rig.task == "assembly" and set(rig.cameras) == {"cam_front", "cam_side", "cam_overhead"}
    assert rig.task_parameters["robot_step_s"] == 0.4
    layout = tag_layout_from_metadata(metadata, str(path))
    expected = tag_layout()
    assert {p: sorted(t) for p, t in layout.parts.items()} == {p: sorted(map(int, t))
                                                               for p, t in expected["parts"].items()}
    assert layout.completion_tag == expected["completion_tag"]
    assert n_images == len(frames) == round(SECONDS * 10)


def test_decisions_are_the_tasks_expert_rollout(recorded):
    _, _, frames, _ = recorded
    decided = [f for f in frames if f["agents"]["robot"]["decision"]]
    rollout = A.rollout(A.start_state(order=A.STUDY_ORDERS["task1"]))
    assert len(decided) > len(rollout) == 25
    for k, (state, actions, _) in enumerate(rollout):
        robot, human = decided[k]["agents"]["robot"], decided[k]["agents"]["human"]
        assert robot["state_index"] == state.robot.index and robot["action_index"] == actions[0], k
        assert decided[k]["team"]["team_id"] == state.team
        if state.human is None:
            assert not human["in_team"] and human["state"] is None and human["action"] is None
        else:
            assert human["decision"] and human["state_index"] == state.human.index
            assert human["action_index"] == actions[1]
    # The decision ids count each agent's decisions, one per joint step it is in.
    assert [f["agents"]["robot"]["decision_id"] for f in decided] == list(range(1, len(decided) + 1))
    assert decided[len(rollout)]["task"]["finished"]


def test_team_changes_when_the_called_human_arrives_and_leaves(recorded):
    _, _, frames, _ = recorded
    ids = [f["team"]["team_id"] for f in frames]
    for f in frames:
        team, human = f["team"], f["agents"]["human"]
        assert (team["team_id"] == 3) == ("human" in team["members"]) == human["in_team"]
        if team["team_id"] == 3:
            assert team["human_presence"] == "present"
    joins = [k for k in range(1, len(ids)) if ids[k - 1] == 1 and ids[k] == 3]
    leaves = [k for k in range(1, len(ids)) if ids[k - 1] == 3 and ids[k] == 1]
    assert joins and leaves and ids[0] == 1
    for k in joins:  # called: the lamp lit, the human walked in, then joined at the robot's next decision
        before = frames[k - 1]
        assert before["agents"]["robot"]["action"] == "CallAgent" and before["team"]["lamp_on"]
        assert any(frames[j]["team"]["human_presence"] == "walking_in" for j in range(max(0, k - 20), k))
        assert frames[k]["agents"]["human"]["state"] == {"task_name": frames[k]["agents"]["robot"]["state"]["task_name"],
                                                         "task_status": "Called", "collab": "full"}
    for k in leaves:  # it left on a NoOp with Collab unavailable, and walks out
        assert frames[k - 1]["agents"]["human"]["action"] == "NoOp"
        assert frames[k - 1]["agents"]["human"]["state"]["collab"] == "unavailable"
        assert frames[k]["team"]["human_presence"] == "walking_out"


def test_parts_states_follow_the_subtasks_done(recorded):
    _, _, frames, _ = recorded
    support_of = {"leg_1": "support_1", "leg_2": "support_2"}
    for f in frames:
        parts = {p["id"]: p for p in f["parts"]}
        for leg, support in support_of.items():  # a leg stands on its support only once that is screwed
            if parts[leg]["state"] in ("placed", "screwed"):
                assert parts[support]["state"] == "screwed"
        if not f["agents"]["robot"]["decision"]:
            continue
        # At a decision the bodies agree with the task exactly: placed iff its placing is
        # done, screwed iff its screwing is, a screw in for each screwing step.
        done = set(f["task"]["done"])
        half = int(f["agents"]["robot"]["state"]["task_status"] == "HalfScrewed")  # the robot is on every screwing
        in_hand = {a["state"]["task_name"]: agent for agent, a in f["agents"].items()
                   if a["state"] is not None and a["state"]["task_status"] in ("Picked", "Interrupted")}
        for name, p in parts.items():
            if name == "base":
                continue
            key = name.replace("_", "").replace("support", "Support").replace("leg", "Leg")
            placed, screwed = f"Place{key}" in done, f"Screw{key}" in done
            held = in_hand.get(f"Place{key}")
            expected = ("screwed" if screwed else "placed" if placed else f"held_by_{held}" if held else "in_stock")
            assert p["state"] == expected, (name, p["state"], done)
        in_ = sum(s["state"] == "screwed" for s in f["screws"])
        screwings = sum(name.startswith("Screw") for name in done)
        assert in_ == 2 * screwings + half
    last = {p["id"]: p for p in frames[-1]["parts"]}
    assert all(p["state"] == "screwed" for n, p in last.items() if n != "base")
    assert all(np.allclose(p["T_world_part"], _goal(n)) for n, p in last.items() if n != "base")


def _goal(name):
    from hrcdata.sim.cells.assembly.config import GOAL_POSES
    return GOAL_POSES[name]


@pytest.mark.parametrize("args, message", [
    (["--order", "task3"], "Invalid value for '--order': 'task3' is not one of 'random', 'task1', 'task2'"),
    (["--robot-step-s", "0"], "--robot-step-s must be in [0.2, 60] s, got 0.0"),
    (["--cameras", "cam_nowhere"], "cameras must be all or a comma list"),
    (["--seconds", "0"], "seconds must be a positive number"),
])
def test_bad_options_are_one_line(tmp_path, capsys, args, message):
    out = tmp_path / "bad"
    assert main(["record", "assembly", "--out", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1], err   # the last line says it all (click adds its usage lines to a bad choice)
    assert len(err) == 1 or err[0].startswith("Usage:"), err
    assert not out.exists()
