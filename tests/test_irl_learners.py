"""Learners, domains, demos and metrics against analytic or independent references."""

import numpy as np
import pytest

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import planning
from hrcdata.irl.common import observed_trajectories
from hrcdata.irl.demos import synthesize_dataset
from hrcdata.irl.domains import get_domain
from hrcdata.irl.hidden_data_em import HiddenDataEM, _by_length, finite_horizon_model, finite_horizon_policies
from hrcdata.irl.inference import forward_backward
from hrcdata.irl.map_birl import MAPBIRL
from hrcdata.irl.metrics import evaluate, inverse_learning_error, learned_behavior_accuracy, softmax_weight_difference
from hrcdata.irl.mmap_birl import MMAPBIRL


def test_domains_are_documented_shapes_and_stochastic():
    forest, sorting = get_domain("forest"), get_domain("sorting")
    assert (forest.mdp.n_states, forest.mdp.n_actions, forest.mdp.n_features) == (16, 4, 3)
    assert (sorting.mdp.n_states, sorting.mdp.n_actions, sorting.mdp.n_features) == (48, 5, 6)
    # Forest: intended move 0.9, each other move 1/30; from (1, 1) N reaches (1, 2) = 9.
    assert forest.mdp.T[5, 0, 9] == pytest.approx(0.9)
    assert forest.mdp.T[5, 0, 6] == pytest.approx(0.1 / 3)
    # Goal seen at (2, 3) with the noise probability, nothing else confused.
    O = forest.observation_model(0.3)
    assert O[15 * 4 + 1, 14 * 4 + 1] == pytest.approx(0.3) and O[3 * 4 + 2, 3 * 4 + 2] == 1.0
    # Sorting: the flat index is onion + 4·(eef + 4·pred), and pick from the start state.
    from hrcdata.irl.domains import sorting_single as srt
    assert sorting.mdp.state_names[srt.START] == "(onion=OnConveyor, eef=AtHome, pred=Unknown)"
    assert sorting.mdp.T[srt.START, srt.PICK, srt.index(srt.PICKED, srt.AT_HOME, srt.UNKNOWN)] == pytest.approx(0.95)
    Os = sorting.observation_model(0.3)
    good = srt.index(srt.IN_FRONT, srt.IN_FRONT, srt.GOOD)
    bad = srt.index(srt.IN_FRONT, srt.IN_FRONT, srt.BAD)
    assert Os[good * 5 + 1, bad * 5 + 1] == pytest.approx(0.3)
    # The expert sorts: bad onions in the bin, good ones back on the conveyor.
    Q = planning.optimal_q(sorting.mdp, sorting.mdp.true_weights)
    assert Q[bad].argmax() == srt.PLACE_BIN and Q[good].argmax() == srt.PLACE_CONVEYOR


def test_synthetic_dataset_round_trips_and_is_reproducible(tmp_path):
    ds = synthesize_dataset("sorting", 3, 20, occlusion=0.25, noise=0.3, seed=5)
    assert ds.steps["occluded"].sum() == 3 * 5
    path = ds.write(tmp_path / "d")
    back = TrajectoryDataset.read(path)
    for a, b in zip(ds.trajectories(), back.trajectories()):
        np.testing.assert_array_equal(a.obs_state, b.obs_state)
        np.testing.assert_array_equal(a.gt_action, b.gt_action)
    np.testing.assert_array_equal(back.observation_model, get_domain("sorting").observation_model(0.3))
    again = synthesize_dataset("sorting", 3, 20, occlusion=0.25, noise=0.3, seed=5).write(tmp_path / "e")
    assert (path / "steps.parquet").read_bytes() == (again / "steps.parquet").read_bytes()
    block = synthesize_dataset("forest", 2, 10, occlusion=0.3, noise=0, seed=1, occlusion_mode="block")
    for t in block.trajectories():
        hidden = np.flatnonzero(t.occluded)
        assert len(hidden) == 3 and np.all(np.diff(hidden) == 1)


def test_occlusion_modes_round_half_up_and_are_paired():
    # floor(x·L + 0.5): 0.3 × 15 = 4.5 hides 5 steps (Python's round gives 4).
    levels = {occ: synthesize_dataset("forest", 6, 15, occlusion=occ, noise=0.3, seed=4) for occ in (0.1, 0.3, 0.4)}
    assert all(len(np.flatnonzero(t.occluded)) == 5 for t in levels[0.3].trajectories())
    # Paired: the same expert trajectories and noisy observations at every level; nested masks.
    base = levels[0.1].trajectories()
    for occ in (0.3, 0.4):
        for t0, t in zip(base, levels[occ].trajectories()):
            np.testing.assert_array_equal(t0.gt_state, t.gt_state)
            seen = ~t.occluded
            np.testing.assert_array_equal(t0.obs_state[seen], t.obs_state[seen])
            assert np.all(t.occluded[t0.occluded])
    # Cover: only steps whose true state is under cover are hidden, as many as asked if possible.
    from hrcdata.irl.domains import forest
    from hrcdata.irl.domains import sorting_single as sorting
    for name, cover, n, length in (("forest", forest.COVER, 6, 15), ("sorting", sorting.COVER, 2, 135)):
        ds = synthesize_dataset(name, n, length, occlusion=0.3, noise=0.0, seed=2, occlusion_mode="cover")
        for t in ds.trajectories():
            assert np.isin(t.gt_state[t.occluded], cover).all()
            assert t.occluded.sum() == min(int(np.floor(0.3 * length + 0.5)), np.isin(t.gt_state, cover).sum())
    seeded = synthesize_dataset("forest", 6, 15, occlusion=0.3, seed=2, occlusion_mode="cover", cover_states=(3, 4, 11))
    assert all(np.isin(t.gt_state[t.occluded], (3, 4, 11)).all() for t in seeded.trajectories())
    from hrcdata.irl.experiments import OcclusionExperiment
    tasks = OcclusionExperiment("forest", batches=2, occlusion_mode="block").tasks()
    # Every condition of a batch uses the batch's seed (before: seed + 100·condition).
    assert {(t["batch"], t["seed"]) for t in tasks} == {(0, 0), (1, 10_000)}
    assert {t["occlusion_mode"] for t in tasks} == {"block"}


def test_mmap_and_map_agree_on_full_noise_free_data():
    ds = synthesize_dataset("forest", 10, 15, occlusion=0.0, noise=0.0, seed=0)
    mmap, map_ = MMAPBIRL().fit(ds), MAPBIRL().fit(ds)
    # The marginal likelihood differs from MAP-BIRL's only by θ-free start/transition terms.
    np.testing.assert_allclose(mmap.weights_, map_.weights_, atol=1e-8)
    assert mmap.converged_ and map_.converged_


def test_forest_learned_reward_makes_the_expert_policy_optimal():
    """Full, noise-free data with a near-deterministic demonstrator model (β = 3) gives
    LBA = 1 and ILE = 0. β = 3, not the thesis's 0.3, because two states are nearly tied
    under the true reward: at (0, 2) and (1, 2) the best two actions' Q* differ by only
    0.014 and 0.002. At β = 3 the likelihood of the expert's choices there is sharp enough
    to outweigh the prior; at β = 0.3 it is not and the MAP reward prefers the other
    action in those two states (next test)."""
    ds = synthesize_dataset("forest", 30, 15, occlusion=0.0, noise=0.0, seed=0)
    model = MMAPBIRL(beta=3.0).fit(ds)
    metrics = evaluate(model.mdp_, model.weights_, policy=model.policy_)
    assert metrics["lba"] == 1.0
    assert metrics["ile"] == pytest.approx(0.0, abs=1e-9)


def test_forest_at_the_seeds_beta_misses_only_near_tied_states():
    # At β = 0.3 (full, noise-free data) MMAP-BIRL's LBA is 14/16: the learned reward's
    # optimal action is the expert's in every state whose best two true Q* values differ
    # by more than 0.02, and the value lost in the two near-tied states is small.
    ds = synthesize_dataset("forest", 10, 15, occlusion=0.0, noise=0.0, seed=0)
    model = MMAPBIRL(beta=0.3).fit(ds)
    mdp = model.mdp_
    Q = planning.optimal_q(mdp, mdp.true_weights)
    top2 = np.sort(Q, axis=1)[:, -2:]
    clear = top2[:, 1] - top2[:, 0] > 0.02
    assert clear.sum() == 13  # all but (0, 2), (1, 2) and the goal, where every action ties
    chosen = planning.optimal_q(mdp, model.weights_).argmax(axis=1)
    agrees = Q[np.arange(mdp.n_states), chosen] >= Q.max(axis=1) - 1e-9
    assert agrees[clear].all()
    metrics = evaluate(mdp, model.weights_)
    assert metrics["lba"] >= 14 / 16 and metrics["ile"] < 0.1


def test_mmap_log_posterior_is_prior_plus_exact_marginal():
    ds = synthesize_dataset("sorting", 2, 30, occlusion=0.3, noise=0.3, seed=2)
    learner = MMAPBIRL()
    mdp = get_domain("sorting").mdp
    observed = observed_trajectories(ds, mdp)
    theta = np.array([1.0, -1.0, -0.5, 1.0, 1.0, 0.5])
    value, grad = learner.log_posterior(theta, mdp, observed)
    pm = planning.policy_model(mdp, theta, 0.3, "soft")
    ref = forward_backward(mdp, pm.policy, observed).log_likelihood.sum()
    ref += np.sum(-0.5 * ((theta + 1.0) / np.sqrt(0.5)) ** 2 - np.log(np.sqrt(2 * np.pi * 0.5)))
    assert value == pytest.approx(ref, abs=1e-9)
    eps = 1e-4  # Q is exact to ~1e-11 on values of ~100: a smaller step only adds noise
    fd = [(learner.log_posterior(theta + eps * e, mdp, observed, False)[0]
           - learner.log_posterior(theta - eps * e, mdp, observed, False)[0]) / (2 * eps) for e in np.eye(6)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_mmap_is_not_fooled_by_noise_where_map_is():
    # At 30% noise MAP-BIRL takes flipped predictions as true and learns a positive weight
    # for putting good onions in the bin; the marginal over the noise keeps it negative.
    ds = synthesize_dataset("sorting", 12, 135, occlusion=0.1, noise=0.3, seed=0)
    mmap, map_ = MMAPBIRL().fit(ds), MAPBIRL().fit(ds)
    good_in_bin = 2
    assert mmap.weights_[good_in_bin] < 0 < map_.weights_[good_in_bin]


def test_restarts_escape_the_swapped_mode_at_high_noise():
    # At 45% noise good and bad are nearly unidentifiable and the posterior has a
    # swapped mode; more ascents from the prior keep the higher one.
    ds = synthesize_dataset("sorting", 12, 135, occlusion=0.0, noise=0.45, seed=1)
    one, four = MMAPBIRL(seed=1).fit(ds), MMAPBIRL(seed=1, n_starts=4).fit(ds)
    assert four.log_posterior_ >= one.log_posterior_
    assert evaluate(four.mdp_, four.weights_)["ile"] == pytest.approx(0.0, abs=1e-6)


def test_region_cache_changes_nothing_but_the_work():
    ds = synthesize_dataset("forest", 10, 15, occlusion=0.2, noise=0.3, seed=3)
    plain = MMAPBIRL(q="optimal").fit(ds)
    cached = MMAPBIRL(q="optimal", cache_regions=True).fit(ds)
    np.testing.assert_allclose(plain.weights_, cached.weights_, atol=1e-9)
    assert cached.cache_.hits > 0


def test_hidden_data_em_finite_horizon_policy_and_m_step_gradient():
    mdp = get_domain("forest").mdp
    pis, V = finite_horizon_policies(mdp, mdp.true_weights, 0.3, 3)
    # One step to go: V = (1/β)·logsumexp(β·R).
    R = mdp.reward(mdp.true_weights)
    np.testing.assert_allclose(V[1], np.log(np.exp(0.3 * R).sum(axis=1)) / 0.3)
    np.testing.assert_allclose(pis[1:].sum(axis=2), 1.0)
    ds = synthesize_dataset("forest", 5, 8, occlusion=0.25, noise=0.3, seed=1)
    em = HiddenDataEM()
    groups = _by_length(observed_trajectories(ds, mdp))
    _, counts = em.e_step(mdp, mdp.true_weights, groups)
    # Posterior counts: one unit of mass per real step, indexed by steps to go.
    assert counts.sum() == pytest.approx(5 * 8) and counts[0].sum() == 0
    theta = np.array([-0.3, -0.7, 0.4])
    value, grad = em.m_step_objective(mdp, theta, counts)
    log_pis, _, _ = finite_horizon_model(mdp, theta, 0.3, 8, with_gradient=False)
    assert value == pytest.approx(float((counts * log_pis).sum()) + em.config.prior.log_density(theta), abs=1e-10)
    eps = 1e-6
    fd = [(em.m_step_objective(mdp, theta + eps * e, counts, False)[0]
           - em.m_step_objective(mdp, theta - eps * e, counts, False)[0]) / (2 * eps) for e in np.eye(3)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("domain, n, length, occlusion_mode", [("forest", 10, 15, "random"),
                                                                ("sorting", 4, 60, "block")])
def test_hidden_data_em_is_an_em_on_the_log_posterior(domain, n, length, occlusion_mode):
    # Before, the M-step maximised a discounted MaxEnt dual that is not the E-step's
    # expected complete-data log-likelihood, and the log-likelihood fell between iterations.
    ds = synthesize_dataset(domain, n, length, occlusion=0.3, noise=0.3, seed=100, occlusion_mode=occlusion_mode)
    model = HiddenDataEM(seed=100).fit(ds)
    history = np.array(model.history_)
    assert len(history) >= 3
    assert np.all(np.diff(history) >= -1e-9 * np.abs(history[1:]))
    assert history[-1] > history[0]
    # log_posterior_ is the log marginal likelihood of the finite-horizon model plus the log prior.
    mdp = model.mdp_
    pis, _ = finite_horizon_policies(mdp, model.weights_, 0.3, length)
    observed = observed_trajectories(ds, mdp)
    loglik = forward_backward(mdp, pis[length - np.arange(length)], observed, with_posterior=False).log_likelihood.sum()
    prior = model.config.prior.log_density(model.weights_)
    assert model.log_likelihood_ == pytest.approx(loglik, abs=1e-9)
    assert model.log_posterior_ == pytest.approx(loglik + prior, abs=1e-9)
    assert np.abs(model.weights_).max() < 50  # the prior keeps the weights finite


def test_metrics_analytic_cases():
    mdp = get_domain("forest").mdp
    w = mdp.true_weights
    assert evaluate(mdp, 2.5 * w)["ile"] == pytest.approx(0.0, abs=1e-9)  # scale does not matter
    assert learned_behavior_accuracy(mdp, planning.greedy(planning.optimal_q(mdp, w)), w) == 1.0
    bad = evaluate(mdp, -w)
    assert bad["ile"] > 1.0 and bad["lba"] < 0.5
    # ILE of a uniform policy = Σ_s (V* − V^uniform).
    uniform = np.full((16, 4), 0.25)
    v_star = planning.optimal_q(mdp, w).max(axis=1)
    v_unif = planning.policy_value(mdp, uniform, mdp.reward(w))
    assert inverse_learning_error(mdp, uniform, w) == pytest.approx(float((v_star - v_unif).sum()))
    np.testing.assert_allclose(softmax_weight_difference(np.zeros(3), np.zeros(3)), 0.0)
    d = softmax_weight_difference(np.array([0.0, 0.0]), np.array([np.log(3.0), 0.0]))
    np.testing.assert_allclose(d, [0.25, -0.25])


def test_bad_inputs_raise_one_line_errors(tmp_path):
    from hrcdata.irl.mdp import TabularMDP
    T = np.full((2, 1, 2), 0.5)
    with pytest.raises(BadInputError, match="rows of T do not sum to 1"):
        TabularMDP(T=T * 1.2, features=np.zeros((2, 1, 1)), gamma=0.9, start=np.array([1.0, 0.0]))
    with pytest.raises(BadInputError, match="features have shape"):
        TabularMDP(T=T, features=np.zeros((2, 2, 1)), gamma=0.9, start=np.array([1.0, 0.0]))
    with pytest.raises(BadInputError, match="NaN"):
        TabularMDP(T=T, features=np.full((2, 1, 1), np.nan), gamma=0.9, start=np.array([1.0, 0.0]))
    ds = synthesize_dataset("forest", 2, 5, seed=0, noise=0)
    with pytest.raises(BadInputError, match="states: dataset 16, MDP 48; actions: dataset 4, MDP 5"):
        MMAPBIRL().fit(ds, get_domain("sorting").mdp)
    steps = ds.steps.copy()
    steps.loc[steps["episode"] == 1, ["obs_state", "obs_action"]] = -1
    steps["occluded"] = steps["obs_state"] < 0
    hidden = TrajectoryDataset(ds.meta, steps)
    for learner in (MMAPBIRL(), MAPBIRL(), HiddenDataEM()):
        with pytest.raises(BadInputError, match="occluded at every step"):
            learner.fit(hidden)


def test_sorting_noise_flips_map_birl_signs_but_not_its_policy():
    # 30 % of the decisions MAP-BIRL sees are flipped and it takes them as true, so it
    # rewards the two wrong placements (bad onion on the conveyor, good one in the bin);
    # MMAP-BIRL models the noise and keeps every sign. The right placements still
    # outweigh the wrong ones in MAP-BIRL's reward, so both rewards' optimal policies are
    # the expert's (BENCHMARKS.md, "Why the thesis's ILE ordering does not reproduce").
    ds = synthesize_dataset("sorting", 12, 135, occlusion=0.2, noise=0.3, seed=0)
    mmap, map_ = MMAPBIRL().fit(ds), MAPBIRL().fit(ds)
    truth = np.sign(mmap.mdp_.true_weights)
    assert (np.sign(mmap.weights_) == truth).all()
    wrong_placements = [1, 2]  # bad_on_conveyor, good_in_bin: true weight −1
    assert (map_.weights_[wrong_placements] > 0).all()
    assert (np.sign(np.delete(map_.weights_, wrong_placements)) == np.delete(truth, wrong_placements)).all()
    for model in (mmap, map_):
        assert evaluate(model.mdp_, model.weights_)["ile"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("domain, n, length", [("forest", 10, 15), ("sorting", 4, 60)])
def test_seed_ascent_reaches_the_posterior_mode_lbfgs_finds(domain, n, length):
    # The comparison with HiddenDataEM (L-BFGS M-steps) is fair only if the thesis's
    # step-decay ascent really stops at the mode: an independent optimiser from another
    # start must find the same weights.
    from scipy.optimize import minimize
    ds = synthesize_dataset(domain, n, length, occlusion=0.3, noise=0.3, seed=3)
    model = MMAPBIRL().fit(ds)
    assert model.converged_
    observed = observed_trajectories(ds, model.mdp_)
    res = minimize(lambda th: tuple(-x for x in model.log_posterior(th, model.mdp_, observed)),
                   np.zeros(model.mdp_.n_features), jac=True, method="L-BFGS-B",
                   options={"gtol": 1e-9, "ftol": 1e-15, "maxiter": 1000})
    assert model.log_posterior_ == pytest.approx(-res.fun, abs=1e-6)
    np.testing.assert_allclose(model.weights_, res.x, atol=2e-3)


@pytest.mark.parametrize("weights, says", [(1.0, "1 true weight given"), (["a", "b", "c"], "must be numbers"),
                                           ([1.0, np.inf, 0.0], "must be finite")])
def test_domain_with_true_weights_rejects_bad_weights(weights, says):
    from hrcdata.irl.experiments import OcclusionExperiment
    with pytest.raises(BadInputError, match=says):
        get_domain("forest").with_true_weights(weights)
    with pytest.raises(BadInputError, match=says):
        OcclusionExperiment("forest", true_weights=weights)
