"""The typed sorting team (thesis ch. 8): rules, the exact Eq. 8.1 update, the expert, the
PettingZoo env, format 3 datasets."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from hrcdata.datasets.trajectories import FORMAT, FORMAT_TYPED, TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.sorting_typed_data import TypedEpisodes, expert_typed_dataset
from hrcdata.irl.sorting_typed_pettingzoo import SortingTypedParallelEnv
from hrcdata.irl.team_data import expert_team_dataset
from hrcdata.tasks import sorting as S

L = S.LocalState
HOME = L(S.Onion.Unknown, S.Eef.AtHome, S.Prediction.Unknown).index
ON_BELT_GOOD = L(S.Onion.OnConveyor, S.Eef.AtHome, S.Prediction.Good).index


def typed(base, type_=0, ind=1):
    return int(T.encode(base, type_, ind))


def test_the_tables_follow_the_tasks_rule_functions_on_random_steps():
    rng = np.random.default_rng(0)
    n = 3000
    joint = rng.integers(T.N_STATES, size=(n, 2))
    base, typ, _ = T.decode(joint[:, 0])
    joint[:, 0] = T.encode(base, typ, 1)  # the robot's flag is always 1
    actions, u = rng.integers(T.N_ACTIONS, size=(n, 2)), rng.random((n, 4))
    out = T.batch_step(joint, actions, u)
    for k in range(n):
        r, h, info = T.step_one(*joint[k], *actions[k], u[k])
        assert (r, h) == tuple(out["next"][k])
        assert info["reward"] == out["reward"][k] and info["placed"] == out["placed"][k]
        assert info["adverse"] == out["adverse"][k]


def test_hand_worked_rules_modes_fatigue_gestures():
    on_belt, tired_home = ON_BELT_GOOD, HOME
    # A collaborative robot's Pick completes only with the completion uniform below 0.5.
    for u1, moved in ((0.49, True), (0.51, False)):
        out = T.batch_step([[typed(on_belt), typed(HOME)]], [[S.Action.Pick, S.Action.Detect]], [[0.0, u1, 0.0, 0.9]])
        assert (T.decode(out["next"][0, 0])[0] % 48 != on_belt) == moved
    # A super robot halts beside a working human, and completes beside a resting one; its Detect picks.
    out = T.batch_step([[typed(HOME, 1), typed(HOME)]], [[S.Action.Detect, S.Action.Detect]], [[0.9, 0.9, 0.9, 0.9]])
    assert T.decode(out["next"][0, 0])[0] == HOME
    out = T.batch_step([[typed(HOME, 1), typed(tired_home, 1, 1)]], [[S.Action.Detect, S.Action.Noop]],
                       [[0.9, 0.9, 0.9, 0.9]])
    robot = S.decode_state(int(T.decode(out["next"][0, 0])[0]))
    assert (robot.onion, robot.eef, robot.prediction) == (S.Onion.AtHome, S.Eef.AtHome, S.Prediction.Good)
    # A fatigued human's task action takes no effect; it recovers with probability 0.2 (uniform 3).
    for u3, recovered in ((0.19, True), (0.21, False)):
        out = T.batch_step([[typed(HOME), typed(HOME, 1, 1)]], [[S.Action.Noop, S.Action.Detect]], [[0, 0, 0, u3]])
        b, t, i = (int(v) for v in T.decode(out["next"][0, 1]))
        assert b == HOME and (t, i) == ((0, 0) if recovered else (1, 1))
    # Work tires the unfatigued human with probability 0.1 and clears its flag; a gesture sets it.
    out = T.batch_step([[typed(HOME), typed(HOME)]], [[S.Action.Noop, S.Action.Detect]], [[0, 0, 0, 0.05]])
    assert tuple(int(v) for v in T.decode(out["next"][0, 1]))[1:] == (1, 0)
    out = T.batch_step([[typed(HOME), typed(HOME, 1, 0)]], [[S.Action.Noop, T.THUMBS_DOWN]], [[0, 0, 0, 0.9]])
    assert tuple(int(v) for v in T.decode(out["next"][0, 1]))[1:] == (1, 1)
    out = T.batch_step([[typed(HOME), typed(HOME, 0, 0)]], [[S.Action.Noop, T.THUMBS_DOWN]], [[0, 0, 0, 0.9]])
    assert tuple(int(v) for v in T.decode(out["next"][0, 1]))[1:] == (0, 0)  # a false gesture says nothing
    # SpeedUp / SlowDown switch the robot's mode; the human's signals do nothing for the robot.
    out = T.batch_step([[typed(HOME, 0), typed(HOME)], [typed(HOME, 1), typed(HOME)], [typed(HOME, 0), typed(HOME)]],
                       [[T.SPEED_UP, 0], [T.SLOW_DOWN, 0], [T.THUMBS_UP, 0]], np.full((3, 4), 0.9))
    assert list(T.decode(out["next"][:, 0])[1]) == [1, 0, 0]


def test_exact_belief_is_calibrated_against_the_simulated_expert_team():
    """Eq. 8.1's exact update, tested against the env itself: among the steps where the
    robot's exact belief is b, the human is fatigued in a share b of them (binomial bounds),
    also with unseen actions."""
    roll = T.expert_rollouts(1500, seed=3)
    tired = T.decode(roll["states"][:, :, 1])[1] == 1
    for hide in (0.0, 0.3):
        actions = roll["actions"][:, :, 1].copy()
        actions[np.random.default_rng(1).random(actions.shape) < hide] = -1
        b = T.exact_beliefs(actions, 0)[..., 1]
        if hide == 0:
            assert np.allclose(b, roll["beliefs"][:, :, 0])
            assert set(np.round(np.unique(b), 6)) == {0.0, 0.1, 0.8}
        edges = np.linspace(0, 1, 11)
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = (b >= lo) & (b < hi + 1e-12 * (hi == 1))
            if sel.sum() < 400:
                continue
            p, f = b[sel].mean(), tired[sel].mean()
            assert abs(f - p) < 5 * np.sqrt(p * (1 - p) / sel.sum()) + 0.01, (lo, p, f, sel.sum())


def test_filter_matches_brute_force_enumeration_of_hidden_paths():
    """The HMM forward step against summing over every hidden path (4 hypotheses, 5 steps)."""
    F = T.ROBOT_FILTER
    rng = np.random.default_rng(0)
    for _ in range(20):
        acts = rng.choice([-1, 0, 1, 4, T.THUMBS_UP, T.THUMBS_DOWN], size=5)
        total = np.zeros(4)
        for path in itertools.product(range(4), repeat=6):
            p = F.prior[path[0]]
            for t, a in enumerate(acts):
                p *= (1.0 if a < 0 else F.likelihood[path[t], a]) * F.transition[a if a >= 0 else -1][path[t], path[t + 1]]
            total[path[-1]] += p
        pred = F.reset(1)
        for a in acts:
            pred = F.update(pred, np.array([a]))
        if total.sum() > 0:
            assert np.allclose(pred[0], total / total.sum())


def test_expert_speeds_up_while_the_human_rests_and_never_collides():
    roll = T.expert_rollouts(300, seed=5)
    assert roll["reward"].min() >= 0 and (roll["wrong"] == 0).all()  # no wrong placement, no adverse step
    mode = T.decode(roll["states"][:, :, 0])[1]
    tired = T.decode(roll["states"][:, :, 1])[1]
    # Super-collaborative mostly while the human rests (two steps of lag each way: the gesture, then the switch).
    assert (mode[tired == 1] == 1).mean() > 0.5 and (mode[tired == 0] == 1).mean() < 0.25
    for gesture, from_mode, switch in ((T.THUMBS_DOWN, 0, T.SPEED_UP), (T.THUMBS_UP, 1, T.SLOW_DOWN)):
        seen = (roll["actions"][:, :-1, 1] == gesture) & (mode[:, 1:] == from_mode)
        assert seen.sum() > 50 and (roll["actions"][:, 1:, 0][seen] == switch).all()


def test_pettingzoo_env_passes_the_api_test_and_its_beliefs_are_the_filters():
    parallel_api_test(SortingTypedParallelEnv(), num_cycles=150)
    env = SortingTypedParallelEnv()
    obs, infos = env.reset(seed=4)
    pred = T.ROBOT_FILTER.reset(1)
    for _ in range(60):
        b = obs["robot"]["belief"][1]
        acts = T.expert_actions(np.array([[obs["robot"]["state"], obs["human"]["state"]]]), np.array([b]))[0]
        obs, *_ = env.step({"robot": int(acts[0]), "human": int(acts[1])})
        pred = T.ROBOT_FILTER.update(pred, np.array([acts[1]]))
        assert np.isclose(obs["robot"]["belief"][1], T.ROBOT_FILTER.type_belief(pred)[0, 1])


def test_typed_dataset_is_format_3_and_older_datasets_still_read(tmp_path):
    ds = expert_typed_dataset(4, seed=1, occlusion=0.2, max_steps=30)
    ds.write(tmp_path / "typed")
    doc = json.loads((tmp_path / "typed" / "dataset.json").read_text())
    assert doc["format"] == FORMAT_TYPED and doc["domain"] == "sorting-typed"
    back = TrajectoryDataset.read(tmp_path / "typed")
    assert back.has_types and back.steps["type"].isna().sum() == back.steps["occluded"].sum()
    seen = back.steps[~back.steps["occluded"]]
    assert set(seen.loc[seen["agent"] == "human", "type"]) <= {"Unfatigued", "Fatigued"}
    gestures = seen["gesture"].to_numpy(str)
    assert ((gestures != "none") == (seen["obs_action"].to_numpy() >= T.N_TASK_ACTIONS)).all()
    ep = TypedEpisodes.read(tmp_path / "typed")
    assert ep.states.shape == (4, 30, 2) and (ep.types >= 0).sum() == (~back.steps["occluded"]).sum()
    # A team dataset without the columns is still version 2 and reads as before; the typed learners refuse it.
    expert_team_dataset(2, max_steps=5).write(tmp_path / "team")
    assert json.loads((tmp_path / "team" / "dataset.json").read_text())["format"] == FORMAT
    assert not TrajectoryDataset.read(tmp_path / "team").has_types
    with pytest.raises(BadInputError, match="domain 'sorting-team'"):
        TypedEpisodes.read(tmp_path / "team")
    untyped = TrajectoryDataset(back.meta, back.steps.drop(columns=["type", "gesture"]))
    with pytest.raises(BadInputError, match="no type and gesture columns"):
        TypedEpisodes.from_dataset(untyped)
    renamed = back.steps.assign(type=back.steps["type"].replace({"Fatigued": "Tired"}))
    with pytest.raises(BadInputError, match="type names"):
        TypedEpisodes.from_dataset(TrajectoryDataset(back.meta, renamed))


def test_an_extracted_per_agent_dataset_is_joined_in_time_and_padded():
    """What `extract --typed` writes (each agent counting its own decisions, provenance
    step_alignment per-agent) reads as joint episodes: every stamp of either agent is a
    joint step with the other in its latest step, and a shorter episode is padded with
    unseen steps. Built from an expert dataset whose human decides every other step."""
    import dataclasses

    ds = expert_typed_dataset(2, seed=3, max_steps=40)
    steps = ds.steps.copy()
    steps["stamp_ns"] = steps["t"].to_numpy() * 1_000
    keep = (steps.agent == "robot") | (steps.t % 2 == 0)          # the human decides at even t only
    keep &= ~((steps.episode == 1) & (steps.t >= 20))             # episode 1 is 20 steps long
    steps = steps[keep].copy()
    human = steps.agent == "human"
    steps.loc[human, "t"] = steps.loc[human, "t"] // 2            # its own decision count
    meta = dataclasses.replace(ds.meta, provenance={**ds.meta.provenance, "step_alignment": "per-agent"})
    ep = TypedEpisodes.from_dataset(TrajectoryDataset(meta, steps.reset_index(drop=True)))
    full = TypedEpisodes.from_dataset(ds)
    assert ep.states.shape == (2, 40, 2) and ep.counts["joined_by_stamp"]
    np.testing.assert_array_equal(ep.states[0, :, 0], full.states[0, :, 0])
    np.testing.assert_array_equal(ep.states[0, :, 1], full.states[0, np.arange(40) // 2 * 2, 1])
    np.testing.assert_array_equal(ep.actions[0, :, 1], full.actions[0, np.arange(40) // 2 * 2, 1])
    np.testing.assert_array_equal(ep.states[1, :20, 0], full.states[1, :20, 0])
    assert (ep.states[1, 20:] == -1).all() and (ep.actions[1, 20:] == -1).all() and (ep.types[1, 20:] == -1).all()
    assert not ep.seen[1, 20:].any()
