"""oDec-AIRL (open teams, thesis 7.2): the conditioning mechanism, masking of absent
agents, the reduction to Dec-AIRL, a short fit and `hrcdata train odec-airl`."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import torch

from hrcdata.cli import main
from hrcdata.cli.train_team import side_checkpoint
from hrcdata.irl import firefighting_open as F
from hrcdata.irl.dec_airl import AIRLConfig, AIRLDiscriminator, DecAIRL
from hrcdata.irl.dec_ppo import DecPPO, DecPPOConfig
from hrcdata.irl.firefighting_open_data import expert_open_team_dataset
from hrcdata.irl.odec_airl import ODecAIRL
from hrcdata.irl.open_teams import OpenTeamDemonstrations, expert_support, open_team_lba
from hrcdata.irl.team_data import TeamDemonstrations, expert_team_dataset
from hrcdata.irl.team_model import OpenTeamPolicy

SMALL_PPO = DecPPOConfig(n_envs=8, n_steps=32, update_epochs=2)


@pytest.fixture(scope="module")
def open_demos():
    return OpenTeamDemonstrations.from_dataset(expert_open_team_dataset(12, max_agents=3, seed=0))


def _setup(demos, **cfg):
    torch.set_num_threads(1)
    learner = ODecAIRL(AIRLConfig(**{"iterations": 1, "disc_updates": 2, "ppo": SMALL_PPO, **cfg}))
    learner.demos_ = demos
    learner._setup(demos)
    return learner


# ------------------------------------------------------------------ data
def test_demonstrations_hold_team_ids_absent_agents_and_terminal_successors(open_demos):
    d = open_demos
    assert d.agents == ("agent_0", "agent_1", "agent_2")
    # Present agents are 0..k-1 and the team id says which.
    for team in np.unique(d.team):
        members = F.team_members(int(team))
        assert (d.present[d.team == team] == np.isin(np.arange(3), members)).all()
    assert (d.actions[~d.present] == -1).all() and (d.team[d.terminal] > 0).all()
    assert d.terminal.sum() == 12 and d.has_next.all()  # each episode ends with its last fire put out
    # The successor of a non-terminal pair is the next row of the episode.
    i = np.flatnonzero(~d.terminal)[0]
    np.testing.assert_array_equal(d.next_states[i], d.states[i + 1])


# ------------------------------------------------------------------ masking
def test_an_absent_agents_terms_do_not_enter_the_discriminator(open_demos):
    learner = _setup(open_demos)
    batch = dict(learner._expert)
    absent = ~batch["present"]
    assert absent.any()
    with torch.no_grad():
        f, logp = learner._f(batch), learner._joint_log_prob(batch)
        other = dict(batch)  # whatever action or state an absent agent is given, D does not change
        other["action"] = torch.where(absent, torch.full_like(batch["action"], 4), batch["action"])
        f2, logp2 = learner._f(other), learner._joint_log_prob(other)
    assert torch.equal(f, f2) and torch.equal(logp, logp2)
    # The policy product has one factor per present agent.
    with torch.no_grad():
        per_agent = [learner.ppo_.log_probs(batch["state"], i, batch["cond"]).gather(
            1, batch["action"][:, i:i + 1]).squeeze(1) for i in range(3)]
    expected = sum(torch.where(batch["present"][:, i], per_agent[i], torch.zeros_like(per_agent[i])) for i in range(3))
    torch.testing.assert_close(logp, expected)
    # The conditioning reaches g and h: another team id changes f.
    with torch.no_grad():
        shifted = dict(batch, cond=batch["cond"].roll(1, dims=1))
        assert not torch.allclose(learner._f(shifted), f)


def test_an_absent_agents_actor_gets_no_gradient(open_demos):
    learner = _setup(open_demos, ppo=DecPPOConfig(n_envs=8, n_steps=1, update_epochs=2, batch_size=4))
    rollout = learner._collect()  # one step from the start: only agent_0 is in every team
    assert rollout.present[..., 0].all() and not rollout.present[..., 1:].any()
    before = [[p.detach().clone() for p in actor.parameters()] for actor in learner.ppo_.actors]
    learner.ppo_.update(rollout, np.ones(rollout.env_reward.shape), learner.rng_)
    for i, actor in enumerate(learner.ppo_.actors):
        moved = any(not torch.equal(p, q) for p, q in zip(actor.parameters(), before[i]))
        assert moved == (i == 0), i
        if i > 0:
            assert all(p.grad is None or not p.grad.any() for p in actor.parameters())


# ------------------------------------------------------------------ reduction to Dec-AIRL
def test_dec_airl_is_the_case_without_conditioning_and_everyone_present():
    """Dec-AIRL's numbers on a fixed seed, recorded before the conditioning mechanism
    (commit e7a3185), and the generic path with an empty conditioning and an all-present
    mask giving the same values as the plain one."""
    torch.set_num_threads(1)
    demos = TeamDemonstrations.from_dataset(expert_team_dataset(4, seed=0, max_steps=25))
    m = DecAIRL(AIRLConfig(iterations=3, seed=5, disc_updates=3, ppo=SMALL_PPO)).fit(demos)
    p = m.policies_
    assert float(p[0, 7, 2]) == pytest.approx(0.1671675067388112, rel=1e-12)
    assert float(p[1, 40, 4]) == pytest.approx(0.1645374449417636, rel=1e-12)
    assert float((p * np.arange(6)).sum()) == pytest.approx(481.0520215807389, rel=1e-12)
    assert m.history_[0]["disc_loss"] == pytest.approx(3.779181083043416, rel=1e-12)
    assert m.history_[0]["value_loss"] == pytest.approx(405.1468734741211, rel=1e-12)

    batch = {k: v[:64] for k, v in m._expert.items()}
    n = len(batch["state"])
    full = dict(batch, present=torch.ones((n, 2), dtype=torch.bool))
    with torch.no_grad():
        assert torch.equal(m._joint_log_prob(batch), m._joint_log_prob(full))
        codes = m._codes(batch)
        empty = torch.zeros((n, 0))
        plain = m.discriminator_(**codes)
        assert torch.equal(plain, m.discriminator_(**codes, cond=empty, next_cond=empty, not_done=torch.ones(n)))
        for i in range(2):
            assert torch.equal(m.ppo_.log_probs(batch["state"], i), m.ppo_.log_probs(batch["state"], i, empty))
    # The PPO update with an all-present mask moves the networks exactly as without one.
    rng = np.random.default_rng(0)
    a, b = (DecPPO(SMALL_PPO, "local", seed=3) for _ in range(2))
    import hrcdata.irl.sorting_team_env as E
    env = E.SortingTeamBatchEnv(SMALL_PPO.n_envs, 0)
    env.reset()
    rollout = a.collect(env, rng)
    masked = dataclasses.replace(rollout, present=np.ones(rollout.states.shape, dtype=bool))
    a.update(rollout, rollout.env_reward, np.random.default_rng(1))
    b.update(masked, rollout.env_reward, np.random.default_rng(1))
    for p, q in zip([*a.actors.parameters(), *a.critic.parameters()], [*b.actors.parameters(), *b.critic.parameters()]):
        assert torch.equal(p, q)
    # A discriminator with no conditioning has the same parameters as before (same shapes, same draws).
    torch.manual_seed(0)
    d1 = AIRLDiscriminator((8,), 0.9)
    torch.manual_seed(0)
    d2 = AIRLDiscriminator((8,), 0.9, n_cond=0)
    assert all(torch.equal(x, y) for x, y in zip(d1.parameters(), d2.parameters()))


# ------------------------------------------------------------------ learning
def test_a_short_fit_beats_a_random_policy(open_demos):
    torch.set_num_threads(1)
    untrained = _setup(open_demos)
    random_lba = open_team_lba(untrained.policy_tables(), 3)
    cfg = AIRLConfig(iterations=14, seed=0, ppo=DecPPOConfig(n_envs=16, n_steps=64))
    learner = ODecAIRL(cfg).fit(open_demos)
    lba = learner.metrics_
    assert set(lba) == {"agent_0", "agent_1", "agent_2"}
    assert lba["agent_0"]["states"] + lba["agent_1"]["states"] + lba["agent_2"]["states"] == len(expert_support(3)[0])
    mean = np.mean([m["lba"] for m in lba.values()])
    assert mean > 0.5 and mean > np.mean([m["lba"] for m in random_lba.values()]) + 0.25, (lba, random_lba)
    # The tables are NaN exactly where the agent is not in the team.
    assert np.isnan(learner.policies_[2, 3]).all() and np.isfinite(learner.policies_[1, 3]).all()


# ------------------------------------------------------------------ CLI
@pytest.fixture(scope="module")
def open_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("open") / "demos"
    assert main(["expert", "firefighting-open", "--episodes", "4", "--max-agents", "3", "--seed", "3",
                 "--out", str(path)]) == 0
    return path


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


def test_cli_trains_resumes_and_writes_team_policy_tables(open_dataset, tmp_path, capsys):
    straight, first, resumed = tmp_path / "straight", tmp_path / "first", tmp_path / "resumed"
    args = ["train", "odec-airl", str(open_dataset), "--seed", "1", "--checkpoint-every", "1"]
    assert main(args + ["--out", str(straight), "--iterations", "3"]) == 0
    err = capsys.readouterr().err
    assert "odec-airl 3/3" in err and "LBA agent_0" in err
    assert main(args + ["--out", str(first), "--iterations", "2", "--quiet"]) == 0
    shutil.copy(first / "checkpoint.pt", side_checkpoint(resumed))  # an interrupted run's checkpoint
    assert main(args + ["--out", str(resumed), "--iterations", "3", "--resume", "--quiet"]) == 0
    for name in ("policy_agent_0.csv", "policy_agent_1.csv", "policy_agent_2.csv"):
        assert (straight / name).read_bytes() == (resumed / name).read_bytes()
    assert not side_checkpoint(resumed).exists()
    doc = json.loads((straight / "model.json").read_text())
    assert doc["learner"] == "odec-airl" and doc["domain"] == "firefighting-open" and doc["iterations"] == 3
    assert "expert data visits" in doc["policy_rows"]
    table = pd.read_csv(straight / "policy_agent_1.csv")
    assert list(table.columns) == ["team", "state", *F.ACTIONS]
    assert set(table["team"]) <= {3, 7} and len(table) == doc["policy_row_counts"]["agent_1"]
    np.testing.assert_allclose(table[list(F.ACTIONS)].sum(axis=1), 1.0, atol=1e-8)
    policy = OpenTeamPolicy.load(straight)  # read back without torch, by (team, state)
    row = table.iloc[len(table) // 2]
    np.testing.assert_allclose(policy.probabilities("agent_1", row.team, row.state),
                               row[list(F.ACTIONS)].to_numpy(float))
    with pytest.raises(KeyError, match="not among the written rows"):
        policy.probabilities("agent_1", 1, 0)  # agent_1 is never in team 1
    ckpt = torch.load(straight / "checkpoint.pt", weights_only=True)
    assert ckpt["learner"] == "odec-airl" and ckpt["iteration"] == 3

    # A checkpoint of another configuration (seed) is refused, nothing written.
    other = tmp_path / "other"
    shutil.copy(first / "checkpoint.pt", side_checkpoint(other))
    capsys.readouterr()
    assert main(["train", "odec-airl", str(open_dataset), "--seed", "2", "--out", str(other), "--resume"]) == 2
    assert "other hyperparameters" in _error_line(capsys) and not other.exists()


def test_cli_refuses_datasets_it_cannot_train_on(open_dataset, tmp_path, capsys):
    from hrcdata.datasets.trajectories import TrajectoryDataset

    sorting = tmp_path / "sorting"
    expert_team_dataset(2, seed=0, max_steps=10).write(sorting)
    out = tmp_path / "m"
    assert main(["train", "odec-airl", str(sorting), "--out", str(out)]) == 2
    assert "domain 'sorting-team'" in _error_line(capsys) and not out.exists()

    v1 = tmp_path / "v1"
    shutil.copytree(open_dataset, v1)
    doc = json.loads((v1 / "dataset.json").read_text())
    (v1 / "dataset.json").write_text(json.dumps({**doc, "format": "hrcdata.trajectories/1"}))
    assert main(["train", "odec-airl", str(v1), "--out", str(out)]) == 2
    assert "no team column" in _error_line(capsys) and not out.exists()

    ds = TrajectoryDataset.read(open_dataset)
    meta = dataclasses.replace(ds.meta, agents=("agent_0", "agent_1", "robot"))
    steps = ds.steps.replace({"agent": {"agent_2": "robot"}})
    TrajectoryDataset(meta, steps).write(tmp_path / "robot")
    assert main(["train", "odec-airl", str(tmp_path / "robot"), "--out", str(out)]) == 2
    assert "agent 'robot' is not one of firefighting-open's" in _error_line(capsys) and not out.exists()
