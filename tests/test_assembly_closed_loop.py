"""`hrcdata evaluate closed-loop` on assembly-open models: a briefly trained oDec-AIRL and
Dec-AIRL (the human always present) robot drive the assembly cell beside the scripted
human, against the scripted expert, on one order at a tiny image size."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.tasks import assembly as A

FIELDS = ("policy", "seed", "closed", "finished", "steps", "seconds", "human_steps", "human_seconds",
          "refused_actions", "same_part", "adverse", "calls", "order")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    import torch

    from hrcdata.irl.assembly_open_data import expert_assembly_dataset
    from hrcdata.irl.assembly_open_experiments import ClosedAssemblyDecAIRL
    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.dec_ppo import DecPPOConfig
    from hrcdata.irl.odec_airl import ODecAIRL
    from hrcdata.irl.open_teams import OpenTeamDemonstrations
    from hrcdata.irl.team_model import write_open_team_model

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("assembly_models")
    out = {}
    for name, cls, closed in (("odec", ODecAIRL, False), ("dec", ClosedAssemblyDecAIRL, True)):
        ds = expert_assembly_dataset(4, seed=1, closed=closed)
        config = AIRLConfig(iterations=1, seed=1, disc_updates=2, ppo=DecPPOConfig(n_envs=4, n_steps=16))
        learner = cls(config).fit(OpenTeamDemonstrations.from_dataset(ds), log_every=1)
        write_open_team_model(root / name, learner)
        out[name] = root / name
    return out


def test_full_policy_comes_from_the_actors(models):
    from hrcdata.irl.assembly_closed_loop import AssemblyModel

    m = AssemblyModel.load(models["odec"])
    assert not m.closed and m.table.shape == (4, A.N_LOCAL_STATES)
    # every (team, local state) of the robot has an action, those the CSV leaves out too
    assert ((m.table[list(A.TEAMS)] >= 0) & (m.table[list(A.TEAMS)] < A.N_ACTIONS)).all()
    written = json.loads((models["odec"] / "model.json").read_text())["policy_row_counts"]["robot"]
    assert written < len(A.TEAMS) * A.N_LOCAL_STATES
    assert AssemblyModel.load(models["dec"]).closed


def test_closed_loop_reports_the_three_policies(models):
    from hrcdata.irl.assembly_closed_loop import AssemblyClosedLoopSettings, evaluate
    from hrcdata.sim.cells.assembly.closed_loop import run_episode

    settings = AssemblyClosedLoopSettings(episodes=1, seed=5, order="task1", robot_step_s=0.4, human_step_s=0.4,
                                          max_steps=30)
    result = evaluate(models["odec"], settings, run_episode, baseline_dir=models["dec"])
    policies = result["policies"]
    assert set(policies) == {"odec-airl", "dec-airl (closed)", "expert"}
    for policy in policies.values():
        (row,) = policy["episodes"]
        assert set(FIELDS) <= set(row) and row["seed"] == 5
        assert row["order"] == [A.SUBTASKS[k] for k in A.STUDY_ORDERS["task1"]]
        assert 0 <= row["human_steps"] <= row["steps_run"] <= settings.max_steps
        assert row["adverse"] == row["refused_actions"] + row["same_part"]
        assert policy["total"]["episodes"] == 1
    expert = policies["expert"]["episodes"][0]
    rollout = A.rollout(A.start_state(order=A.STUDY_ORDERS["task1"]))
    assert expert["finished"] and expert["steps"] == len(rollout)
    assert expert["human_steps"] == sum(state.human is not None for state, _, _ in rollout)
    assert expert["adverse"] == 0 and 0 < expert["human_seconds"] < expert["seconds"]
    dec = policies["dec-airl (closed)"]["episodes"][0]
    assert dec["closed"] and dec["human_steps"] == dec["steps_run"]  # the human in the team every step
    # each policy's cell episode is the task's own rollout of that policy, step for step
    from hrcdata.irl.assembly_closed_loop import AssemblyModel
    from hrcdata.sim.cells.assembly.closed_loop import table_policy

    for name, key in (("odec-airl", "odec"), ("dec-airl (closed)", "dec")):
        model = AssemblyModel.load(models[key])
        roll = A.rollout(A.start_state(order=A.STUDY_ORDERS["task1"], closed=model.closed),
                         policy=table_policy(model.table), max_steps=settings.max_steps)
        row = policies[name]["episodes"][0]
        assert row["steps_run"] == len(roll) and row["finished"] == roll[-1][2].state.finished
        assert row["human_steps"] == sum(state.human is not None for state, _, _ in roll)
        assert row["refused_actions"] == sum(
            int(a[i] != A.Action.NoOp and not A.is_valid_action(state.local(i), a[i], i))
            for state, a, _ in roll for i in range(2) if state.local(i) is not None)
    saved = result["human_time_saved"]
    assert saved["open"] == "odec-airl" and saved["closed"] == "dec-airl (closed)"
    if saved["seeds"]:
        odec = policies["odec-airl"]["episodes"][0]
        assert np.isclose(saved["share"], 1 - odec["human_seconds"] / dec["human_seconds"])


def _error_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    return err[0]


def test_cli_runs_the_model_and_the_expert(models, capsys):
    assert main(["evaluate", "closed-loop", str(models["odec"]), "--episodes", "1", "--seed", "2", "--order", "task2",
                 "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["domain"] == "assembly-open" and set(result["policies"]) == {"odec-airl", "expert"}
    assert result["human_time_saved"] is None
    expert = result["policies"]["expert"]["episodes"][0]
    assert expert["steps"] == len(A.rollout(A.start_state(order=A.STUDY_ORDERS["task2"])))


def test_bad_input_is_one_line(models, tmp_path, capsys):
    args = ["evaluate", "closed-loop", str(models["odec"]), "--episodes", "1"]
    # both open-team models: no Dec-AIRL baseline
    assert main(args + ["--baseline", str(models["odec"])]) == 2
    assert "both open-team models" in _error_line(capsys)
    # a sorting-cell option on an assembly model
    assert main(args + ["--noise", "0.1"]) == 2
    assert "--noise" in _error_line(capsys)
    # a model of another domain as the baseline, and as the model
    other = tmp_path / "other"
    shutil.copytree(models["dec"], other)
    doc = json.loads((other / "model.json").read_text())
    (other / "model.json").write_text(json.dumps({**doc, "domain": "firefighting-open"}))
    assert main(args + ["--baseline", str(other)]) == 2
    assert "domain 'firefighting-open'" in _error_line(capsys)
    assert main(["evaluate", "closed-loop", str(other), "--episodes", "1"]) == 2
    assert "domain 'firefighting-open'" in _error_line(capsys)
    # a missing policy
    broken = tmp_path / "broken"
    shutil.copytree(models["odec"], broken)
    (broken / "policy_robot.csv").unlink()
    assert main(["evaluate", "closed-loop", str(broken), "--episodes", "1"]) == 2
    assert "policy_robot.csv" in _error_line(capsys)
    (broken / "policy_robot.csv").write_text("team,state," + ",".join(A.ACTIONS) + "\n")
    assert main(["evaluate", "closed-loop", str(broken), "--episodes", "1"]) == 2
    assert "policy_robot.csv" in _error_line(capsys)
    (models["odec"] / "checkpoint.pt").rename(tmp_path / "kept.pt")
    try:
        assert main(args) == 2
        assert "checkpoint.pt" in _error_line(capsys)
    finally:
        (tmp_path / "kept.pt").rename(models["odec"] / "checkpoint.pt")
