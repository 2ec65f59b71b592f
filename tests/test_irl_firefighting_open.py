"""The open firefighting team (thesis 7.3.1): rules against hand-computed cases, the
PettingZoo env (API test, agents that enter), the batch env step for step against it,
the scripted expert, expert datasets in format version 2 and the CLI."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from pettingzoo.test import parallel_api_test

from hrcdata.cli import main
from hrcdata.datasets.trajectories import FORMAT, TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import firefighting_open as F
from hrcdata.irl import firefighting_open_env as FE
from hrcdata.irl.firefighting_open_data import expert_open_team_dataset, expert_rollouts
from hrcdata.irl.firefighting_open_pettingzoo import FirefightingOpenParallelEnv

LARGE, MEDIUM, SMALL = F.FIRE_CELLS  # cells 2, 6, 8


def state(cells, levels=F.START_LEVELS):
    return F.TeamState(cells=tuple(cells), levels=tuple(levels))


def test_local_state_index_is_mixed_radix_first_factor_fastest():
    # location + 9·(large + 10·(medium + 7·(small + 4·teammates)))
    assert F.N_STATES == 9 * 10 * 7 * 4 * 3 == 7560
    assert F.local_state(4, (9, 6, 3), 1) == 4 + 9 * (9 + 10 * (6 + 7 * (3 + 4 * 1)))
    assert F.decode_local_state(F.local_state(7, (2, 0, 1), 2)) == (7, (2, 0, 1), 2)
    assert FE.local_states(np.array([[4, 4, -1]]), np.array([[9, 6, 3]])).tolist() == \
        [[F.local_state(4, (9, 6, 3), 1)] * 2 + [-1]]


def test_extinguish_lowers_the_fire_by_a_tenth_per_agent_floored_at_zero():
    out = F.team_step(state([LARGE, None, None]), [F.EXTINGUISH, 0, 0], 3)
    assert out.state.levels == (8, 6, 3) and out.removed == 1
    assert out.reward == 1.0 - 1.0 - 0.5 * 1  # +1 a tenth, -1 the step, -0.5 an agent
    two = F.team_step(state([LARGE, LARGE, None]), [F.EXTINGUISH, F.EXTINGUISH, 0], 3)
    assert two.state.levels == (7, 6, 3) and two.reward == 2.0 - 1.0 - 1.0
    floored = F.team_step(state([SMALL, SMALL, SMALL], (0, 0, 1)), [F.EXTINGUISH] * 3, 3)
    assert floored.state.levels == (0, 0, 0) and floored.removed == 1 and floored.state.done
    nowhere = F.team_step(state([4, None, None]), [F.EXTINGUISH, 0, 0], 3)
    assert nowhere.state.levels == F.START_LEVELS and nowhere.state.cells == (4, None, None)
    # moves: one cell, none off the grid
    assert [F.move(0, a) for a in (F.NORTH, F.SOUTH, F.WEST, F.EAST)] == [0, 3, 0, 1]
    assert [F.move(8, a) for a in (F.NORTH, F.SOUTH, F.WEST, F.EAST)] == [5, 8, 7, 8]


def test_call_adds_one_agent_at_the_callers_cell_and_the_team_id_follows():
    s = state([4, None, None])
    assert s.team == 1 and s.local(1) is None
    out = F.team_step(s, [F.CALL, 0, 0], 3)
    assert out.called == 1 and out.state.cells == (4, 4, None) and out.state.team == 0b011
    assert out.reward == -1.0 - 0.5  # the newcomer is paid for from the next step
    assert out.state.local(0) == out.state.local(1) == F.local_state(4, F.START_LEVELS, 1)
    # two callers: still one agent enters, the next absent one, at the lowest caller's cell
    both = F.team_step(state([4, 0, None]), [F.CALL, F.CALL, 0], 3)
    assert both.called == 2 and both.state.cells == (4, 0, 4) and both.state.team == 0b111
    # a full team's call changes nothing (max 2), the caller stays where it is
    full = F.team_step(state([4, 0]), [F.CALL, F.EAST], 2)
    assert full.called == -1 and full.state.cells == (4, 1) and full.state.team == 0b11
    # the batch form: the same three cases in one call
    cells = np.array([[4, -1, -1], [4, 0, -1], [4, 0, -1]])
    acts = np.array([[F.CALL, 0, 0], [F.CALL, F.CALL, 0], [F.CALL, F.EAST, 0]])
    new_cells, levels, reward, removed, called = FE.batch_step(cells, np.tile(F.START_LEVELS, (3, 1)), acts, 3)
    assert new_cells.tolist() == [[4, 4, -1], [4, 0, 4], [4, 1, 4]] and called.tolist() == [1, 2, 2]
    new_cells, *_ = FE.batch_step(cells[2:, :2], np.tile(F.START_LEVELS, (1, 1)), acts[2:, :2], 2)
    assert new_cells.tolist() == [[4, 1]]


def test_the_episode_ends_when_every_fire_is_out_in_both_forms():
    env = FirefightingOpenParallelEnv(max_agents=2, start_cell=SMALL)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["agent_0"] and infos["agent_0"]["team"] == 1
    env._state = state([SMALL, None], (0, 0, 1))
    obs, rewards, terms, truncs, infos = env.step({"agent_0": F.EXTINGUISH})
    assert terms == {"agent_0": True} and truncs == {"agent_0": False} and env.agents == []
    assert rewards["agent_0"] == 1.0 - 1.0 - 0.5
    batch = FE.FirefightingOpenBatchEnv(2, max_agents=2, start_cell=SMALL, max_steps=5)
    batch.reset()
    batch.levels[0] = (0, 0, 1)
    out = batch.step(np.array([[F.EXTINGUISH, 0], [F.WEST, 0]]))
    assert out["terminated"].tolist() == [True, False] and out["next_levels"][0].tolist() == [0, 0, 0]
    assert batch.levels[0].tolist() == list(F.START_LEVELS) and out["team"].tolist() == [1, 1]  # auto-reset
    for _ in range(4):
        out = batch.step(np.array([[F.WEST, 0], [F.WEST, 0]]))
    assert out["truncated"].tolist() == [False, True] and not out["terminated"].any()


@pytest.mark.parametrize("max_agents", [2, 3])
def test_parallel_api(max_agents):
    with warnings.catch_warnings():
        # An agent never called is never finished: pettingzoo warns, an open team is like that.
        warnings.filterwarnings("ignore", message="No agents present but not all possible_agents")
        parallel_api_test(FirefightingOpenParallelEnv(max_agents, max_steps=60), num_cycles=200)


def test_agents_enter_the_parallel_env_after_a_call():
    env = FirefightingOpenParallelEnv(max_agents=3, start_cell=4)
    env.reset(seed=1)
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"] and env.agents == ["agent_0"]
    obs, rewards, *_ , infos = env.step({"agent_0": F.CALL})
    assert env.agents == ["agent_0", "agent_1"] and set(obs) == set(rewards) == {"agent_0", "agent_1"}
    assert infos["agent_1"]["called"] == "agent_1" and infos["agent_1"]["team"] == 3
    assert env.state().tolist() == [3, 4, 4, -1, 9, 6, 3]
    with pytest.raises(ValueError, match="no action"):
        env.step({"agent_0": F.EAST})


@pytest.mark.parametrize("max_agents", [2, 3])
def test_batch_env_matches_the_pettingzoo_env_step_for_step(max_agents):
    n, steps = 8, 150
    envs = [FirefightingOpenParallelEnv(max_agents, max_steps=40) for _ in range(n)]
    first = [e.reset(seed=k)[0] for k, e in enumerate(envs)]
    batch = FE.FirefightingOpenBatchEnv(n, max_agents, seed=9, max_steps=40)
    local = batch.reset(seeds=range(n))
    assert local[:, 0].tolist() == [o["agent_0"] for o in first]
    team, rng, ends = batch.team, np.random.default_rng(5), 0
    for _ in range(steps):
        # even teams follow the expert (episodes that end), odd ones act at random
        acts = np.where(np.arange(n)[:, None] % 2 == 0, FE.expert_actions(local, team, max_agents),
                        rng.integers(F.N_ACTIONS, size=(n, max_agents)))
        out = batch.step(acts)
        for k, env in enumerate(envs):
            obs, rew, term, trunc, infos = env.step({a: acts[k, i] for i, a in enumerate(env.possible_agents)
                                                     if a in env.agents})
            assert [obs.get(a, -1) for a in env.possible_agents] == out["next_local"][k].tolist()
            assert set(rew.values()) == {out["reward"][k]}
            assert set(term.values()) == {out["terminated"][k]} and set(trunc.values()) == {out["truncated"][k]}
            assert infos["agent_0"]["team"] == out["next_team"][k]
            if not env.agents:
                ends += 1
                env.reset(options={"start_cell": int(batch.cells[k, 0])})
        local, team = out["local"], out["team"]
    assert ends >= n  # both kinds of episode end were crossed


@pytest.mark.parametrize("max_agents", [2, 3])
def test_the_expert_puts_every_fire_out_calling_only_up_to_the_maximum(max_agents):
    roll = expert_rollouts(45, max_agents, seed=4)
    assert roll["done"].all() and roll["length"].max() < 30
    teams = {int(c) for c in np.unique(roll["team"]) if c}
    assert teams <= {(1 << k) - 1 for k in range(1, max_agents + 1)}
    assert 1 in teams and (1 << max_agents) - 1 in teams  # it does call, never past the maximum
    # the team id changes only by one entering agent, never shrinks
    for k in range(45):
        c = roll["team"][k, :roll["length"][k]]
        assert set(np.unique(c[1:] ^ c[:-1])) <= {0, *(1 << i for i in range(1, max_agents))} and (np.diff(c) >= 0).all()
    # it calls when it pays: its return beats a team that never calls and one that calls at once
    returns = {rule: expert_rollouts(45, max_agents, seed=4, call_rule=rule)["reward"].sum(axis=1).mean()
               for rule in ("never", "always")}
    mine = roll["reward"].sum(axis=1).mean()
    assert mine > returns["never"] + 5 and mine >= returns["always"]


def test_a_call_does_not_pay_with_little_fire_left():
    assert F.call_pays(1, (9, 6, 3), 4)
    assert not F.call_pays(1, (0, 0, 1), 8)  # one tenth left at the agent's cell: put it out
    assert not F.call_pays(2, (1, 0, 0), 0)
    assert F.expert_action(0, 1, F.local_state(8, (0, 0, 1), 0), 3) == F.EXTINGUISH
    assert F.expert_action(0, 1, F.local_state(8, (9, 6, 3), 0), 3) == F.CALL
    assert F.expert_action(0, 3, F.local_state(8, (9, 6, 3), 1), 2) == F.NORTH  # full: to the large fire


def test_expert_dataset_round_trip_with_team_ids_and_absent_rows(tmp_path):
    ds = expert_open_team_dataset(6, max_agents=3, seed=2, occlusion=0.25)
    back = TrajectoryDataset.read(ds.write(tmp_path / "ds"))
    pd.testing.assert_frame_equal(back.steps, ds.steps)
    doc = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert doc["format"] == FORMAT == "hrcdata.trajectories/2" and doc["domain"] == "firefighting-open"
    raw = pd.read_parquet(tmp_path / "ds" / "steps.parquet")
    assert raw["team"].dtype == np.int64 and raw["absent"].dtype == bool
    absent = raw[raw["absent"]]
    assert len(absent) and (absent[["obs_state", "obs_action"]] == -1).all().all() and not absent["occluded"].any()
    assert absent["gt_state"].isna().all() and not raw.loc[raw["agent"] == "agent_0", "absent"].any()
    # every row of a joint step has the same team id; an agent is absent exactly when its bit is clear
    assert (raw.groupby(["episode", "t"])["team"].nunique() == 1).all()
    bit = raw["agent"].map({"agent_0": 0, "agent_1": 1, "agent_2": 2}).to_numpy()
    assert (((raw["team"].to_numpy() >> bit) & 1) == 0).tolist() == raw["absent"].tolist()
    present = raw[~raw["absent"]]
    assert 0.15 < present["occluded"].mean() < 0.35 and doc["counts"]["absent_steps"] == len(absent)
    traj = back.trajectories("agent_2")[0]
    assert (traj.absent == (traj.gt_state < 0)).all() and not (traj.occluded & traj.absent).any()


def test_the_domain_is_registered_for_datasets_and_refuses_tabular_learning():
    from hrcdata.irl.domains import get_domain

    domain = get_domain("firefighting-open")
    meta = domain.dataset_meta(agents=F.agents(2))
    assert meta.n_states == 7560 and meta.n_actions == 6 and meta.agents == ("agent_0", "agent_1")
    assert meta.state_name(F.local_state(2, (9, 6, 3), 1)) == \
        "(location=(2,0), large=0.9, medium=0.6, small=0.3, teammates=1)"
    with pytest.raises(BadInputError, match="no tabular transition model"):
        domain.mdp.T
    with pytest.raises(BadInputError, match="no observation model"):
        domain.observation_model(0.1)


def test_cli_writes_an_expert_dataset_and_refuses_a_bad_team_size(tmp_path, capsys):
    out = tmp_path / "ff"
    assert main(["expert", "firefighting-open", "--episodes", "3", "--max-agents", "2", "--seed", "5",
                 "--out", str(out)]) == 0
    ds = TrajectoryDataset.read(out)
    assert ds.meta.agents == ("agent_0", "agent_1") and ds.meta.provenance["max_agents"] == 2
    assert set(ds.steps["team"]) == {1, 3} and ds.steps["gt_state"].notna().sum() == (~ds.steps["absent"]).sum()
    again = tmp_path / "again"
    assert main(["expert", "firefighting-open", "--episodes", "3", "--max-agents", "2", "--seed", "5",
                 "--out", str(again)]) == 0
    assert (again / "steps.parquet").read_bytes() == (out / "steps.parquet").read_bytes()  # same seed, same bytes
    capsys.readouterr()
    assert main(["expert", "firefighting-open", "--episodes", "3", "--max-agents", "4",
                 "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error: --max-agents must be 2 or 3"), err
    assert not (tmp_path / "bad").exists()
    assert main(["expert", "firefighting-open", "--episodes", "3", "--out", str(out)]) == 2  # --out exists


def test_degrading_an_open_team_hides_present_steps_only(tmp_path):
    """`hrcdata degrade` on an open-team dataset: an absent agent's rows stay absent and
    are never counted occluded; a share of the present steps is hidden."""
    out = tmp_path / "ff"
    assert main(["expert", "firefighting-open", "--episodes", "4", "--max-agents", "3", "--seed", "2",
                 "--out", str(out)]) == 0
    assert main(["degrade", str(out), "--occlusion", "0.3", "--seed", "1", "--out", str(tmp_path / "d")]) == 0
    before, after = TrajectoryDataset.read(out).steps, TrajectoryDataset.read(tmp_path / "d").steps
    key = ["agent", "episode", "t"]
    before, after = before.sort_values(key).reset_index(drop=True), after.sort_values(key).reset_index(drop=True)
    assert before["absent"].any() and (after["absent"] == before["absent"]).all()
    assert not after.loc[after["absent"], "occluded"].any()
    present = ~after["absent"]
    share = after.loc[present, "occluded"].mean()
    assert 0.2 < share < 0.4


def test_info_counts_an_absent_agents_rows_apart(tmp_path):
    from hrcdata.datasets.info import describe_dataset

    out = tmp_path / "ff"
    assert main(["expert", "firefighting-open", "--episodes", "3", "--max-agents", "3", "--seed", "4",
                 "--out", str(out)]) == 0
    ds = TrajectoryDataset.read(out)
    doc = describe_dataset(ds)
    for agent in ds.meta.agents:
        rows = ds.steps[ds.steps["agent"] == agent]
        assert doc["agents"][agent]["steps"] == int((~rows["absent"]).sum())
        assert doc["agents"][agent].get("absent_steps", 0) == int(rows["absent"].sum())
        assert doc["agents"][agent]["occluded_share"] == 0.0
    assert any(doc["agents"][a].get("absent_steps", 0) > 0 for a in ds.meta.agents)
