"""Forward–backward and planning against independent references: brute-force
enumeration of every hidden completion, finite differences, analytic cases."""

import numpy as np
import pytest

from hrcdata.irl import planning
from hrcdata.irl.inference import (brute_force_block_marginal, brute_force_marginal, encode_observations,
                                   forward_backward)
from hrcdata.irl.mdp import TabularMDP


def random_mdp(rng, S=3, A=2, K=2, gamma=0.9, sparse=False):
    T = rng.dirichlet(np.ones(S), size=(S, A))
    if sparse:  # some impossible transitions, to exercise zero-probability paths
        T = T * (rng.random((S, A, S)) > 0.3)
        T[..., 0] += 1e-3
        T /= T.sum(axis=2, keepdims=True)
    return TabularMDP(T=T, features=rng.normal(size=(S, A, K)), gamma=gamma, start=rng.dirichlet(np.ones(S)))


def random_observations(rng, S, A, lengths, p_hidden=0.4):
    """Raw observations with every kind of step: both seen, state seen but not the action,
    action seen but not the state, and fully occluded (each present in every trajectory)."""
    states, actions = [], []
    for L in lengths:
        s = rng.integers(0, S, L)
        a = rng.integers(0, A, L)
        kind = rng.choice(4, size=L, p=[1 - p_hidden - 0.3, 0.15, 0.15, p_hidden])
        kind[:4] = rng.permutation(4)  # 0 both seen, 1 state only, 2 action only, 3 occluded
        a = np.where((kind == 1) | (kind == 3), -1, a)
        s = np.where((kind == 2) | (kind == 3), -1, s)
        states.append(s)
        actions.append(a)
    return states, actions


@pytest.mark.parametrize("q", ["soft", "optimal"])
@pytest.mark.parametrize("noisy", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_forward_backward_equals_brute_force(q, noisy, seed):
    rng = np.random.default_rng(seed)
    S, A = 3, 2
    mdp = random_mdp(rng, S, A, sparse=not noisy)
    theta = rng.normal(size=mdp.n_features)
    pm = planning.policy_model(mdp, theta, beta=0.7, q=q)
    O = rng.dirichlet(np.full(S * A, 0.5), size=S * A) if noisy else None
    states, actions = random_observations(rng, S, A, lengths=[4, 5, 5])
    assert all(((s >= 0) & (a < 0)).any() and ((s < 0) & (a >= 0)).any() for s, a in zip(states, actions))
    observed = encode_observations(states, actions, S, A, O)
    post = forward_backward(mdp, pm.policy, observed, keep_marginals=True)
    grad = np.einsum("sa,sak->k", post.counts, pm.grad_log_policy)
    ref_grad = np.zeros_like(grad)
    for n in range(3):
        ref, g = brute_force_marginal(mdp, pm.policy, pm.grad_log_policy, states[n], actions[n], O)
        assert post.log_likelihood[n] == pytest.approx(ref, abs=1e-9)
        ref_grad += g
        # Posterior marginals are distributions at every real step.
        np.testing.assert_allclose(post.marginals[n, : observed.lengths[n]].sum(axis=(1, 2)), 1.0, atol=1e-12)
    np.testing.assert_allclose(grad, ref_grad, atol=1e-9)


@pytest.mark.parametrize("q", ["soft", "optimal"])
def test_marginal_gradient_matches_finite_differences(q):
    rng = np.random.default_rng(7)
    S, A = 4, 3
    mdp = random_mdp(rng, S, A, K=3, gamma=0.95)
    O = rng.dirichlet(np.ones(S * A), size=S * A)
    states, actions = random_observations(rng, S, A, lengths=[12, 9])
    observed = encode_observations(states, actions, S, A, O)
    theta = rng.normal(size=3)

    def loglik(th, with_grad=False):
        pm = planning.policy_model(mdp, th, 0.5, q, with_gradient=with_grad)
        post = forward_backward(mdp, pm.policy, observed, with_posterior=with_grad)
        if with_grad:
            return post.log_likelihood.sum(), np.einsum("sa,sak->k", post.counts, pm.grad_log_policy)
        return post.log_likelihood.sum()

    _, grad = loglik(theta, True)
    eps = 1e-6
    fd = np.array([(loglik(theta + eps * e) - loglik(theta - eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)


def test_soft_q_is_the_soft_bellman_fixed_point_and_jacobian_matches_fd():
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, S=5, A=3, K=2, gamma=0.97)
    theta = rng.normal(size=2)
    beta = 0.8
    Q = planning.soft_q(mdp, theta, beta)
    V = np.log(np.exp(beta * Q).sum(axis=1)) / beta
    np.testing.assert_allclose(Q, mdp.reward(theta) + mdp.gamma * mdp.T @ V, atol=1e-10)
    dQ = planning.q_jacobian(mdp, planning.boltzmann(Q, beta))
    eps = 1e-6
    for k in range(2):
        e = np.eye(2)[k] * eps
        fd = (planning.soft_q(mdp, theta + e, beta) - planning.soft_q(mdp, theta - e, beta)) / (2 * eps)
        np.testing.assert_allclose(dQ[..., k], fd, rtol=1e-5, atol=1e-6)


def test_optimal_q_satisfies_bellman_optimality_and_is_linear_in_its_region():
    rng = np.random.default_rng(4)
    mdp = random_mdp(rng, S=6, A=3, K=3, gamma=0.9)
    theta = rng.normal(size=3)
    Q = planning.optimal_q(mdp, theta)
    np.testing.assert_allclose(Q, mdp.reward(theta) + mdp.gamma * mdp.T @ Q.max(axis=1), atol=1e-10)
    G = planning.q_jacobian(mdp, planning.greedy(Q))
    np.testing.assert_allclose(np.einsum("sak,k->sa", G, theta), Q, atol=1e-10)


def test_occupancy_and_value_agree_with_a_long_rollout_sum():
    rng = np.random.default_rng(5)
    mdp = random_mdp(rng, S=4, A=2, gamma=0.8)
    pi = rng.dirichlet(np.ones(2), size=4)
    R = rng.normal(size=(4, 2))
    d = planning.occupancy(mdp, pi)
    P = planning.state_transition(mdp, pi)
    mu, ref = mdp.start.copy(), np.zeros(4)
    for t in range(400):
        ref += mdp.gamma**t * mu
        mu = mu @ P
    np.testing.assert_allclose(d.sum(axis=1), ref, atol=1e-12)
    # Value of π from the start distribution = occupancy-weighted reward.
    assert mdp.start @ planning.policy_value(mdp, pi, R) == pytest.approx(float((d * R).sum()), abs=1e-10)


def test_block_enumeration_matches_forward_backward_on_a_noise_free_trajectory():
    from hrcdata.irl.domains import get_domain
    mdp = get_domain("sorting").mdp
    pm = planning.policy_model(mdp, mdp.true_weights, 0.3, "soft", with_gradient=False)
    rng = np.random.default_rng(0)
    from hrcdata.irl.demos import expert_policy, sample_trajectories
    s, a = sample_trajectories(mdp, expert_policy(mdp, mdp.true_weights), 1, 20, rng)
    s, a = s[0].copy(), a[0].copy()
    s[5:9], a[5:9] = -1, -1  # a block of 4 hidden steps
    ref = brute_force_block_marginal(mdp, pm.policy, s, a)
    post = forward_backward(mdp, pm.policy, encode_observations([s], [a], mdp.n_states, mdp.n_actions))
    assert post.log_likelihood[0] == pytest.approx(ref, abs=1e-9)


def test_planning_raises_with_the_residual_when_not_converged():
    rng = np.random.default_rng(6)
    mdp = random_mdp(rng, S=6, A=3, K=3, gamma=0.95)
    theta = 3.0 * rng.normal(size=3)
    # One sweep from Q = R is not the fixed point: before, the unconverged Q came back silently.
    with pytest.raises(planning.PlanningNotConverged, match="Bellman residual"):
        planning.soft_q(mdp, theta, 0.7, max_sweeps=1)
    R = mdp.reward(theta)
    worst = planning.greedy(-R)  # a start policy that one sweep of improvement cannot fix
    with pytest.raises(planning.PlanningNotConverged, match="did not converge in 1"):
        planning.optimal_q(mdp, theta, warm_policy=worst, max_sweeps=1)
    # Enough sweeps: the same calls converge.
    np.testing.assert_allclose(planning.optimal_q(mdp, theta, warm_policy=worst), planning.optimal_q(mdp, theta))


def test_soft_q_stops_at_round_off_for_large_weights():
    # With Q of scale ~1800 the exact solves are good to ~1e-13 relative, not the 1e-12
    # step the strict rule asks for: Q stops moving at round-off and is accepted there
    # (the strict rule alone would sweep 200 times and raise).
    from hrcdata.irl.domains import get_domain
    mdp = get_domain("forest").mdp
    theta = np.array([5.245, -26.783, 18.08])
    Q = planning.soft_q(mdp, theta, 0.3)
    V = planning.logsumexp_rows(0.3 * Q) / 0.3
    residual = np.abs(mdp.reward(theta) + mdp.gamma * mdp.T @ V - Q).max()
    assert residual < 1e-9 * np.abs(Q).max()
