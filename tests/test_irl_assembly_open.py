"""The open assembly team's environments, expert datasets and oDec-AIRL on them: the
vectorised env against the task's scalar rules, the PettingZoo API, the dataset's team
and absent rows, and `hrcdata train odec-airl` on an assembly-open dataset."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pandas as pd
import pytest
import torch
from pettingzoo.test import parallel_api_test

from hrcdata.cli import main
from hrcdata.cli.train_team import side_checkpoint
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.irl import assembly_open_env as AE
from hrcdata.irl.assembly_open import expert_support, terminal_pairs
from hrcdata.irl.assembly_open_data import expert_assembly_dataset
from hrcdata.irl.assembly_open_pettingzoo import AssemblyOpenParallelEnv
from hrcdata.irl.odec_airl import ODecAIRL
from hrcdata.irl.open_teams import OpenTeamDemonstrations, dataset_triples
from hrcdata.irl.team_model import OpenTeamPolicy
from hrcdata.tasks import assembly as A


def _scalar(env, k, closed):
    human = None if env.local[k, 1] < 0 else A.decode_state(env.local[k, 1])
    return A.JointState(tuple(env.order[k]), tuple(bool(x) for x in env.done[k]), A.decode_state(env.local[k, 0]),
                        human, int(env.t[k]), closed)


@pytest.mark.parametrize("closed", [False, True])
def test_batch_env_matches_the_tasks_scalar_rules_step_for_step(closed):
    rng = np.random.default_rng(11)
    n = 48
    env = AE.AssemblyOpenBatchEnv(n, seed=2, closed=closed, max_steps=40)
    env.reset()
    events = {"entered": 0, "left": 0, "completed": 0, "interrupted": 0}
    for _ in range(120):
        scalar = [_scalar(env, k, closed) for k in range(n)]
        expert = AE.expert_actions(env.local, env.team)
        actions = np.where(rng.random((n, 2)) < 0.7, expert, rng.integers(A.N_ACTIONS, size=(n, 2)))
        out = env.step(actions)
        for k in range(n):
            ref = A.team_step(scalar[k], actions[k])
            assert tuple(out["next_local"][k]) == ref.state.locals()
            assert out["reward"][k] == pytest.approx(ref.reward)
            assert (out["entered"][k], out["left"][k], out["completed"][k]) == (ref.entered, ref.left, ref.completed)
            assert out["terminated"][k] == ref.state.finished
            events["interrupted"] += ref.state.human is not None and ref.state.human.status == A.Status.Interrupted
        for key in ("entered", "left", "completed"):
            events[key] += int(out[key].sum())
    # The comparison went through every kind of event (closed: nobody enters or leaves).
    assert events["completed"] > 100 and events["interrupted"] > 0
    assert (events["entered"] > 10 and events["left"] > 10) if not closed else events["entered"] == events["left"] == 0


def test_parallel_api_and_the_human_enters_after_the_call():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="No agents present but not all possible_agents")
        parallel_api_test(AssemblyOpenParallelEnv(max_steps=40), num_cycles=200)
    env = AssemblyOpenParallelEnv()
    obs, infos = env.reset(seed=4, options={"order": A.STUDY_ORDERS["task1"]})
    assert env.agents == ["robot"] and infos["robot"]["team"] == 1
    seen = []
    while env.agents:
        state = env.joint_state
        acts = dict(zip(A.AGENTS, A.expert_actions(state)))
        obs, rew, term, trunc, infos = env.step({a: acts[a] for a in env.agents})
        seen.append(tuple(env.agents) if env.agents else seen[-1])
    # Task 1 by hand (tests/test_tasks_assembly.py): in from t 5, out at t 20-22, back for the last screwing.
    assert [len(a) for a in seen[:6]] == [1, 1, 1, 1, 2, 2] and len(seen) == 25 and all(term.values())


def test_pettingzoo_and_batch_envs_draw_the_same_order_from_a_seed():
    for seed in (0, 5, 99):
        env = AssemblyOpenParallelEnv()
        env.reset(seed=seed)
        batch = AE.AssemblyOpenBatchEnv(1)
        batch.reset(seeds=[seed])
        assert tuple(batch.order[0]) == env.joint_state.order


def test_expert_dataset_has_team_ids_and_absent_rows_and_reads_as_demonstrations(tmp_path):
    ds = expert_assembly_dataset(12, seed=3)
    steps = ds.steps
    assert ds.meta.domain == "assembly-open" and ds.meta.agents == ("robot", "human") and ds.meta.n_states == 231
    robot, human = steps[steps.agent == "robot"], steps[steps.agent == "human"]
    assert not robot["absent"].any() and set(steps["team"]) == {1, 3}
    assert (human["absent"].to_numpy() == (human["team"] == 1).to_numpy()).all()
    assert human.loc[human.absent, "gt_state"].isna().all() and not steps["occluded"].any()
    demos = OpenTeamDemonstrations.from_dataset(ds)
    assert demos.domain == "assembly-open" and demos.counts["terminal_pairs"] == 12  # every episode ends assembled
    assert demos.counts["absent_agent_steps"] == int(human["absent"].sum())
    # The expert's support (70 orders) holds every state of these episodes.
    support = {tuple(r) for r in expert_support(2)[0]}
    assert {tuple(r) for r in dataset_triples(ds)} <= support
    # The terminal rule: only a leg's second screw ends an episode.
    last = np.array([[A.encode_state(A.Name.ScrewLeg2, A.Status.HalfScrewed, A.Collab.full)] * 2])
    assert terminal_pairs(last, np.array([[A.Action.HoldInPlace, A.Action.ScrewIn]])).all()
    assert not terminal_pairs(last, np.array([[A.Action.HoldInPlace, A.Action.NoOp]])).any()
    closed = expert_assembly_dataset(4, seed=3, closed=True)
    assert not closed.steps["absent"].any() and set(closed.steps["team"]) == {3}
    # Occlusion hides present steps only, and the same seed keeps the same episodes.
    hidden = expert_assembly_dataset(12, seed=3, occlusion=0.3).steps
    assert not (hidden["occluded"] & hidden["absent"]).any()
    assert 0.2 < hidden.loc[~hidden.absent, "occluded"].mean() < 0.4
    np.testing.assert_array_equal(hidden["gt_state"].fillna(-1), steps["gt_state"].fillna(-1))


def test_cli_writes_trains_resumes_and_refuses(tmp_path, capsys):
    data = tmp_path / "asm"
    assert main(["expert", "assembly-open", "--episodes", "10", "--seed", "1", "--out", str(data)]) == 0
    again = tmp_path / "again"
    assert main(["expert", "assembly-open", "--episodes", "10", "--seed", "1", "--out", str(again)]) == 0
    assert (again / "steps.parquet").read_bytes() == (data / "steps.parquet").read_bytes()
    preset = tmp_path / "task2"
    assert main(["expert", "assembly-open", "--episodes", "2", "--order", "task2", "--out", str(preset)]) == 0
    assert TrajectoryDataset.read(preset).meta.provenance["distinct_orders"] == 1
    capsys.readouterr()
    assert main(["expert", "assembly-open", "--episodes", "2", "--occlusion", "1.5", "--out",
                 str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--occlusion must be in [0, 1)" in err[0] and not (tmp_path / "bad").exists()

    torch.set_num_threads(1)
    straight, first, resumed = tmp_path / "straight", tmp_path / "first", tmp_path / "resumed"
    args = ["train", "odec-airl", str(data), "--seed", "1", "--checkpoint-every", "1", "--quiet"]
    assert main(args + ["--out", str(straight), "--iterations", "2"]) == 0
    assert main(args + ["--out", str(first), "--iterations", "1"]) == 0
    shutil.copy(first / "checkpoint.pt", side_checkpoint(resumed))
    assert main(args + ["--out", str(resumed), "--iterations", "2", "--resume"]) == 0
    for name in ("policy_robot.csv", "policy_human.csv"):
        assert (straight / name).read_bytes() == (resumed / name).read_bytes()
    doc = json.loads((straight / "model.json").read_text())
    assert doc["domain"] == "assembly-open" and doc["action_names"] == list(A.ACTIONS)
    table = pd.read_csv(straight / "policy_human.csv")
    assert list(table.columns) == ["team", "state", *A.ACTIONS] and set(table["team"]) == {3}
    policy = OpenTeamPolicy.load(straight)
    assert 0 <= policy.action("robot", 1, 0) < A.N_ACTIONS
    capsys.readouterr()
    # A firefighting checkpoint cannot resume an assembly run; another domain's data is refused.
    ff = tmp_path / "ff"
    assert main(["expert", "firefighting-open", "--episodes", "2", "--max-agents", "2", "--out", str(ff)]) == 0
    shutil.copy(first / "checkpoint.pt", side_checkpoint(tmp_path / "m_ff"))
    capsys.readouterr()
    assert main(["train", "odec-airl", str(ff), "--out", str(tmp_path / "m_ff"), "--resume", "--iterations", "2",
                 "--seed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trained on other demonstrations" in err[0] and not (tmp_path / "m_ff").exists()
    renamed = tmp_path / "renamed"
    ds = TrajectoryDataset.read(data)
    import dataclasses
    TrajectoryDataset(dataclasses.replace(ds.meta, agents=("robot", "operator")),
                      ds.steps.replace({"agent": {"human": "operator"}})).write(renamed)
    capsys.readouterr()
    assert main(["train", "odec-airl", str(renamed), "--out", str(tmp_path / "m2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agent 'operator' is not one of assembly-open's" in err[0]
    assert not (tmp_path / "m2").exists()


def test_a_short_fit_learns_the_expert_on_held_out_episodes():
    """Twenty iterations from 20 expert episodes already put the robot's actions at the
    expert's on most held-out states (the bench, tools/bench_assembly_open.py, runs it
    to LBA 1)."""
    torch.set_num_threads(1)
    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.open_teams import open_team_lba

    demos = OpenTeamDemonstrations.from_dataset(expert_assembly_dataset(20, seed=0))
    learner = ODecAIRL(AIRLConfig(iterations=20, seed=0)).fit(demos, log_every=20)
    held = dataset_triples(expert_assembly_dataset(20, seed=1000))
    lba = open_team_lba(learner.policies_, 2, held, domain="assembly-open")
    random_lba = open_team_lba(np.full_like(learner.policies_, 1 / 8), 2, held, domain="assembly-open")
    assert lba["robot"]["lba"] >= 0.8 > random_lba["robot"]["lba"]
    assert np.isnan(learner.policies_[1, 1]).all()  # the human is never in team 1


def test_table_7_2_command_writes_csv_and_png_with_the_experts_rows(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "odec-airl", "--domain", "assembly-open", "--out", str(out), "--seeds", "1",
                 "--iterations", "1", "--episodes", "3", "--jobs", "1", "--quiet"]) == 0
    rows = pd.read_csv(out / "odec_airl_assembly-open.csv")
    assert list(rows["learner"]) == ["odec-airl", "dec-airl", "expert-open", "expert-closed"]
    assert (out / "odec_airl_assembly-open.png").read_bytes()[:4] == b"\x89PNG"
    # The experts' rows against the task's scalar rollouts over the 70 orders, computed apart.
    for closed, name in ((False, "expert-open"), (True, "expert-closed")):
        eps = [A.rollout(A.start_state(order=o, closed=closed)) for o in A.valid_orders()]
        row = rows[rows.learner == name].iloc[0]
        assert row.robot_steps == pytest.approx(np.mean([len(e) for e in eps]), abs=1e-4)
        assert row.human_steps == pytest.approx(np.mean([sum(s.human is not None for s, _, _ in e) for e in eps]),
                                                abs=1e-4)
        assert row.reward == pytest.approx(np.mean([sum(o.reward for *_, o in e) for e in eps]), abs=1e-4)
    assert "thesis" in capsys.readouterr().out
