"""The sorting team Dec-MDP: rules, the PettingZoo env, the batch env, expert datasets."""

from __future__ import annotations

import itertools

import numpy as np
from pettingzoo.test import parallel_api_test, parallel_seed_test

from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.sorting_team_pettingzoo import SortingTeamParallelEnv
from hrcdata.tasks import sorting as S

L = S.LocalState
HOME = L(S.Onion.Unknown, S.Eef.AtHome, S.Prediction.Unknown)


def _step_many(joint, actions, n=40_000, seed=0):
    """Empirical next joint states of one (joint state, joint action) in the batch env."""
    env = E.SortingTeamBatchEnv(n, seed)
    env.reset()
    env.state[:] = joint
    out = env.step(np.tile(actions, (n, 1)))
    keys, counts = np.unique(out["next_state"], axis=0, return_counts=True)
    return {tuple(map(int, k)): c / n for k, c in zip(keys, counts)}, out


def _binomial_close(p_hat, p, n=40_000):
    assert abs(p_hat - p) < 5 * np.sqrt(p * (1 - p) / n) + 1e-12, (p_hat, p)


def test_detect_and_inspect_outcomes_follow_the_documented_probabilities():
    good_home = L(S.Onion.AtHome, S.Eef.AtHome, S.Prediction.Good)
    freq, out = _step_many((HOME.index, good_home.index), (S.Action.Detect, S.Action.Inspect))
    # Detect: (OnConveyor, AtHome) Bad 0.4 / Good 0.6. Inspect of a Good onion: Bad 0.3.
    # A Good onion in front and one on the belt both contend: interaction set on both.
    for p_r, w_r in ((S.Prediction.Bad, 0.4), (S.Prediction.Good, 0.6)):
        for p_h, w_h in ((S.Prediction.Bad, 0.3), (S.Prediction.Good, 0.7)):
            flag = int(p_h == S.Prediction.Good)
            r = L(S.Onion.OnConveyor, S.Eef.AtHome, p_r, flag).index
            h = L(S.Onion.InFront, S.Eef.InFront, p_h, flag).index
            _binomial_close(freq.get((r, h), 0.0), w_r * w_h)
    assert not out["adverse"].any() and (out["reward"] == 0).all()
    bad_home = L(S.Onion.AtHome, S.Eef.AtHome, S.Prediction.Bad)
    freq, _ = _step_many((bad_home.index, bad_home.index), (S.Action.Inspect, S.Action.Noop))
    stays_bad = L(S.Onion.InFront, S.Eef.InFront, S.Prediction.Bad).index
    _binomial_close(freq.get((stays_bad, bad_home.index), 0.0), 0.9)


def test_deterministic_moves_invalid_actions_rewards_and_adverse_interactions():
    on_belt = L(S.Onion.OnConveyor, S.Eef.AtHome, S.Prediction.Good, 1)
    front_good = L(S.Onion.InFront, S.Eef.InFront, S.Prediction.Good, 1)
    front_bad = L(S.Onion.InFront, S.Eef.InFront, S.Prediction.Bad)
    joint = np.array([[on_belt.index, front_good.index], [front_bad.index, HOME.index],
                      [front_good.index, on_belt.index], [HOME.index, front_bad.index]])
    actions = np.array([[S.Action.Pick, S.Action.PlaceOnConveyor],      # both reach into the belt
                        [S.Action.PlaceInBin, S.Action.PlaceInBin],     # correct / invalid (stays)
                        [S.Action.Noop, S.Action.Pick],                 # the expert robot's wait
                        [S.Action.Pick, S.Action.PlaceOnConveyor]])     # invalid / wrong placement
    nxt, reward, adverse, correct, wrong = E.joint_step(joint, actions, np.zeros((4, 2)))
    assert adverse.tolist() == [True, False, False, False]
    assert reward.tolist() == [1.0 - 3.0, 1.0, 0.0, -1.0]
    assert correct.tolist() == [1, 1, 0, 0] and wrong.tolist() == [0, 0, 0, 1]
    assert nxt[0].tolist() == [L(S.Onion.AtHome, S.Eef.AtHome, S.Prediction.Good).index,
                               L(S.Onion.Unknown, S.Eef.OnConveyor, S.Prediction.Unknown).index]
    assert nxt[1].tolist() == [L(S.Onion.Unknown, S.Eef.InBin, S.Prediction.Unknown).index, HOME.index]
    # The robot waited in place; the human picked: nothing contends any more, flag cleared.
    assert nxt[2].tolist() == [front_good.with_interaction(0).index,
                               L(S.Onion.AtHome, S.Eef.AtHome, S.Prediction.Good).index]
    assert nxt[3].tolist() == [HOME.index, L(S.Onion.Unknown, S.Eef.OnConveyor, S.Prediction.Unknown).index]


def test_interaction_flag_is_set_exactly_when_both_contend():
    for r, h in itertools.product(range(E.N_BASE), repeat=2):
        pair = E.set_interaction(np.array([[r, h]]))[0]
        robot, human = S.with_interaction(S.decode_state(r), S.decode_state(h))
        assert pair.tolist() == [robot.index, human.index]


def test_pettingzoo_env_passes_the_api_and_seed_tests():
    parallel_api_test(SortingTeamParallelEnv(), num_cycles=300)
    parallel_seed_test(SortingTeamParallelEnv)


def _uniform_policies():
    return np.full((2, E.N_STATES, E.N_ACTIONS), 1.0 / E.N_ACTIONS)


def test_batch_and_pettingzoo_envs_match_the_exact_chain_in_distribution():
    """Joint state after 3 steps under uniformly random actions: both samplers against
    the exact distribution of the chain (chi-square over the likely states)."""
    steps, n_batch, n_pz = 3, 40_000, 3_000
    P = E.joint_transition_matrix(_uniform_policies())
    exact = E.start_distribution() @ np.linalg.matrix_power(P, steps)
    rng = np.random.default_rng(1)
    env = E.SortingTeamBatchEnv(n_batch, 2)
    joint = env.reset()
    for _ in range(steps):
        joint = env.step(rng.integers(E.N_ACTIONS, size=(n_batch, 2)))["state"]
    batch = np.bincount((joint[:, 0] % E.N_BASE) * E.N_BASE + joint[:, 1] % E.N_BASE, minlength=E.N_BASE ** 2)
    pz = np.zeros(E.N_BASE ** 2)
    penv = SortingTeamParallelEnv()
    for k in range(n_pz):
        obs, _ = penv.reset(seed=k)
        for _ in range(steps):
            obs, *_ = penv.step({a: int(rng.integers(E.N_ACTIONS)) for a in penv.agents})
        pz[(obs["robot"] % E.N_BASE) * E.N_BASE + obs["human"] % E.N_BASE] += 1
    for counts, n in ((batch, n_batch), (pz, n_pz)):
        likely = exact * n >= 5
        assert counts[~likely].sum() <= 3 * max(1.0, exact[~likely].sum() * n)
        chi2 = (((counts[likely] - n * exact[likely]) ** 2) / (n * exact[likely])).sum()
        dof = likely.sum() - 1
        assert chi2 < dof + 5 * np.sqrt(2 * dof), (chi2, dof)


def test_the_expert_team_never_causes_an_adverse_interaction():
    # Exhaustively over every joint state the expert team can reach ...
    occ = E.expert_team_occupancy()
    reach = np.argwhere(occ > 0)
    acts = E.expert_actions(reach)
    assert len(reach) > 100
    assert not (E.BELT[reach[:, 0], acts[:, 0]] & E.BELT[reach[:, 1], acts[:, 1]]).any()
    # ... and in simulation, where it also sorts every onion it touches correctly.
    env = E.SortingTeamBatchEnv(200, 0)
    joint = env.reset()
    adverse = wrong = correct = 0
    for _ in range(E.MAX_STEPS):
        out = env.step(E.expert_actions(joint))
        adverse += out["adverse"].sum()
        wrong += out["wrong"].sum()
        correct += out["correct"].sum()
        joint = out["state"]
    assert adverse == 0 and wrong == 0 and correct > 200 * 40


def test_expert_dataset_format_noise_and_occlusion():
    from hrcdata.irl.team_data import TeamDemonstrations, expert_team_dataset

    clean = expert_team_dataset(6, seed=3, max_steps=20)
    noisy = expert_team_dataset(6, seed=3, noise=0.5, occlusion=0.25, max_steps=20)
    assert clean.meta.domain == "sorting-team" and clean.meta.agents == ("robot", "human")
    assert len(clean.steps) == 6 * 20 * 2 and clean.steps["gt_state"].notna().all()
    # Same expert episodes; noise flips only the prediction of a known one; a quarter hidden per agent.
    np.testing.assert_array_equal(clean.steps["gt_state"], noisy.steps["gt_state"])
    seen = ~noisy.steps["occluded"]
    assert noisy.steps.groupby("agent")["occluded"].mean().tolist() == [0.25, 0.25]
    true_s = noisy.steps.loc[seen, "gt_state"].to_numpy(int)
    obs_s = noisy.steps.loc[seen, "obs_state"].to_numpy(int)
    changed = true_s != obs_s
    assert changed.any()
    for t, o in zip(true_s[changed], obs_s[changed]):
        a, b = S.decode_state(t), S.decode_state(o)
        assert (a.onion, a.eef, a.interaction) == (b.onion, b.eef, b.interaction)
        assert {a.prediction, b.prediction} == {S.Prediction.Bad, S.Prediction.Good}
    demos = TeamDemonstrations.from_dataset(clean)
    assert len(demos) == 120 and demos.counts["pairs_with_successor"] == 6 * 19 and len(demos.starts) == 6
    np.testing.assert_array_equal(demos.actions, E.expert_actions(demos.states))
    held = TeamDemonstrations.from_dataset(noisy)
    assert held.counts["occluded_pairs"] > 0 and len(held) + held.counts["occluded_pairs"] == 120
