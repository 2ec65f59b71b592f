"""`hrcdata evaluate closed-loop`: a team model's robot policy drives the sorting cell;
the sort is scored from the simulator's truth (`hrcdata.irl.closed_loop`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.irl import closed_loop as CL
from hrcdata.irl.team_metrics import expert_tables
from hrcdata.irl.team_model import TeamPolicy, write_policy_model
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.tasks import sorting as S
from hrcdata.tasks.sorting.regions import BELT_TOP, HUMAN_REGIONS, ROBOT_REGIONS

TINY = dict(width=16, height=12)


def _table_model(folder, robot_action: int | None):
    """A model folder whose robot always takes `robot_action` (None: the expert's table);
    the human's table is the expert's."""
    tables = expert_tables().copy()
    if robot_action is not None:
        tables[0] = 0.0
        tables[0, :, robot_action] = 1.0
    write_policy_model(folder, tables, "table")
    return folder


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("closed_loop")
    return {"expert": _table_model(root / "expert", None), "noop": _table_model(root / "noop", int(S.Action.Noop)),
            "bin": _table_model(root / "bin", int(S.Action.PlaceInBin))}


# ------------------------------------------------------------------ scoring rules, by hand
def _tick(objects, robot_over=False, human_over=False, decision=False, interaction="0", action="Noop"):
    robot_hand = (0.0, -0.10, BELT_TOP + 0.02) if robot_over else ROBOT_REGIONS.home
    human_hand = (0.0, 0.10, BELT_TOP + 0.05) if human_over else HUMAN_REGIONS.home
    return {"agents": {"robot": {"hand_position": list(robot_hand), "decision": decision, "action": action,
                                 "state": {"interaction": interaction}},
                       "human": {"hand_position": list(human_hand), "decision": False, "action": "Noop",
                                 "state": {"interaction": interaction}}},
            "objects": [{"id": i, "blemished": b, "status": st, "position": [x, 0.0, BELT_TOP]} for i, b, st, x in objects]}


def test_scoring_follows_table_6_3_on_a_hand_made_episode():
    up = CL.REACH_START_X - 0.1  # fed in upstream of the reach
    past = CL.REACH_END_X + 0.1
    start = [("a", True, "on_belt", up), ("b", False, "on_belt", up), ("c", True, "on_belt", up),
             ("d", False, "on_belt", up), ("e", True, "on_belt", past), ("f", True, "on_belt", up),
             ("g", False, "on_belt", up)]
    ticks = [
        _tick(start),
        _tick([("a", True, "held_by_robot", 0.0), ("b", False, "held_by_human", 0.0), ("c", True, "on_belt", 0.0),
               ("d", False, "on_belt", 0.0), ("e", True, "on_belt", past), ("f", True, "on_belt", up),
               ("g", False, "held_by_robot", 0.0)], robot_over=True, human_over=True, decision=True,
              interaction="1", action="Pick"),
        _tick([("a", True, "in_robot_bin", 0.5), ("b", False, "in_human_bin", -0.5), ("d", False, "on_belt", past),
               ("e", True, "on_belt", past), ("f", True, "on_belt", up), ("g", False, "returned_to_belt", 0.0)],
              robot_over=True, human_over=True, decision=True, interaction="1", action="Noop"),
        _tick([("a", True, "in_robot_bin", 0.5), ("b", False, "in_human_bin", -0.5), ("d", False, "on_belt", past),
               ("f", True, "on_belt", up), ("g", False, "returned_to_belt", 0.0)], robot_over=True),
        _tick([("a", True, "in_robot_bin", 0.5), ("b", False, "in_human_bin", -0.5), ("d", False, "on_belt", past),
               ("f", True, "on_belt", up), ("g", False, "returned_to_belt", 0.0)], robot_over=True, human_over=True),
    ]
    c = CL.score_ticks(ticks)
    # a: blemished, robot's bin (TP, robot TP, correct); b: good, human's bin (FP, wrong);
    # c: blemished, gone under the exit hood (FN); d: good, past the reach (TN); e: never
    # offered (laid down past the reach); f, g: still in reach (undecided); g correct.
    assert (c["tp"], c["fp"], c["tn"], c["fn"], c["robot_tp"], c["robot_fp"]) == (1, 1, 1, 1, 1, 0)
    assert (c["correct"], c["wrong"], c["robot_correct"], c["robot_wrong"], c["undecided"]) == (2, 1, 2, 0, 2)
    assert (c["adverse"], c["adverse_ticks"]) == (2, 3)  # two stretches of both hands on the belt
    assert (c["decisions"], c["interaction_acts"]) == (2, 1)
    assert CL.sort_scores(c) == {"precision": 0.5, "recall": 0.5, "robot_precision": 1.0, "robot_recall": 0.5}


# ------------------------------------------------------------------ in the cell
def test_the_expert_table_reproduces_the_scripted_run(models):
    cfg = SortingCellConfig(**TINY)
    with SortingCell(cfg, seed=1) as cell:
        scripted = list(cell.run_task(40.0))
    driver = CL.LearnedRobot(TeamPolicy.load(models["expert"]))
    with SortingCell(cfg, seed=1, robot_policy=driver) as cell:
        driven = list(cell.run_task(40.0))
        assert cell.robot.invalid_actions == 0
    assert json.dumps(driven) == json.dumps(scripted)  # the same decisions, tick for tick
    counts = CL.score_ticks(driven)
    assert counts["tp"] >= 1 and counts["robot_tp"] + counts["robot_correct"] >= 1, counts
    assert CL.sort_scores(counts)["precision"] == CL.sort_scores(counts)["recall"] == 1.0
    assert counts["adverse"] == counts["adverse_ticks"] == counts["interaction_acts"] == 0


def _one_blemished_onion_in_the_robots_lane(robot_policy=None):
    """One blemished onion upstream, where only the robot reaches, on a fast belt
    (it is past the reach in 14 s)."""
    cfg = SortingCellConfig(**TINY, n_onions=1, blemished_fraction=1.0, passerby_rate_per_min=0.0,
                            belt_speed_m_s=0.06)
    with SortingCell(cfg, seed=0, robot_policy=robot_policy) as cell:
        onion = cell.onions[0]
        onion.position[:] = (CL.REACH_START_X - 0.05, -0.10, BELT_TOP + onion.rest_height())
        cell._apply_onion(onion)
        counts = CL.score_ticks(cell.run_task(16.0))
        counts["invalid_actions"] = cell.robot.invalid_actions
    return counts


def test_the_expert_robot_bins_what_a_noop_robot_lets_pass(models):
    expert = _one_blemished_onion_in_the_robots_lane()
    assert (expert["tp"], expert["robot_tp"], expert["fn"]) == (1, 1, 0)
    assert CL.sort_scores(expert)["robot_recall"] == 1.0
    noop = _one_blemished_onion_in_the_robots_lane(CL.LearnedRobot(TeamPolicy.load(models["noop"])))
    assert (noop["tp"], noop["robot_tp"], noop["fn"], noop["invalid_actions"]) == (0, 0, 1, 0)
    assert CL.sort_scores(noop)["recall"] == CL.sort_scores(noop)["robot_recall"] == 0.0
    assert noop["correct"] == noop["wrong"] == 0


def test_invalid_actions_are_counted_and_run_as_noop(models):
    counts = _one_blemished_onion_in_the_robots_lane(CL.LearnedRobot(TeamPolicy.load(models["bin"])))
    # PlaceInBin needs an onion in hand; this robot never holds one, so every decision is invalid.
    assert counts["decisions"] > 10 and counts["invalid_actions"] == counts["decisions"]
    assert counts["robot_tp"] == 0 and counts["fn"] == 1


class _StubCell:
    """What the noisy channel reads of a cell: the human's state and action, and the flag."""

    class _Human:
        def __init__(self, state):
            self.state = state

        def local_state(self):
            return self.state

        def action_under_way(self):
            return int(S.Action.PlaceOnConveyor)

    def __init__(self, state):
        self.human = self._Human(state)

    def _interaction(self):
        return 0


@pytest.mark.parametrize("noise", [0.0, 0.3, 1.0])
def test_the_noisy_view_flips_the_humans_known_prediction_at_the_given_rate(models, noise):
    policy = TeamPolicy.load(models["expert"])
    driver = CL.LearnedRobot(policy, noise=noise, rng=np.random.default_rng(5))
    good = S.LocalState(int(S.Onion.InFront), int(S.Eef.InFront), int(S.Prediction.Good))
    seen = [driver.seen_human(_StubCell(good)) for _ in range(2000)]
    flipped = np.mean([s.prediction == S.Prediction.Bad for s in seen])
    assert all((s.onion, s.eef) == (good.onion, good.eef) for s in seen)
    assert abs(flipped - noise) < 0.04
    unknown = S.LocalState(int(S.Onion.Unknown), int(S.Eef.AtHome), int(S.Prediction.Unknown))
    assert all(driver.seen_human(_StubCell(unknown)) == unknown for _ in range(50))


# ------------------------------------------------------------------ the verb
def test_closed_loop_verb_reports_learned_and_expert(models, capsys):
    assert main(["evaluate", "closed-loop", str(models["noop"]), "--episodes", "1", "--seconds", "5", "--seed", "3",
                 "--jobs", "1", "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"learned", "expert", "settings"}
    assert [r["seed"] for r in result["learned"]["episodes"]] == [r["seed"] for r in result["expert"]["episodes"]] == [3]
    assert result["learned"]["total"]["robot_tp"] == 0 and result["expert"]["total"]["adverse"] == 0


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


def test_bad_model_folder_is_one_line(tmp_path, models, capsys):
    assert main(["evaluate", "closed-loop", str(tmp_path / "nothing"), "--episodes", "1"]) == 2
    assert "not a readable team model" in _error_line(capsys)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "model.json").write_text(json.dumps({"format": "hrcdata.team-model/1", "actor_input": "local",
                                                   "policy_files": {"robot": "policy_robot.csv",
                                                                    "human": "policy_human.csv"}}))
    (broken / "policy_robot.csv").write_text("state,Noop\n0,1\n")
    (broken / "policy_human.csv").write_text("state,Noop\n0,1\n")
    assert main(["evaluate", "closed-loop", str(broken), "--episodes", "1"]) == 2
    assert "lacks columns" in _error_line(capsys)
    assert main(["evaluate", "closed-loop", str(models["noop"]), "--episodes", "0"]) == 2
    assert "--episodes" in _error_line(capsys)
    assert main(["evaluate", "closed-loop", str(models["noop"]), "--episodes", "1", "--noise", "1.5"]) == 2
    assert "--noise" in _error_line(capsys)
