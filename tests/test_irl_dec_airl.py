"""Dec-PPO, the AIRL discriminator, the team learners' training harness and their model folders."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from hrcdata.irl import sorting_team_env as E
from hrcdata.irl import team_metrics
from hrcdata.irl.dec_airl import AIRLConfig, AIRLDiscriminator, CentralAIRL, DecAIRL
from hrcdata.irl.dec_ppo import DecPPO, DecPPOConfig, StateCodes
from hrcdata.irl.team_data import TeamDemonstrations, expert_team_dataset

SMALL_PPO = DecPPOConfig(n_envs=8, n_steps=32, update_epochs=2)


@pytest.fixture(scope="module")
def tiny_demos():
    return TeamDemonstrations.from_dataset(expert_team_dataset(4, seed=0, max_steps=25))


def test_ppo_improves_return_on_a_tiny_cooperative_task():
    """Both actors trained on the common evaluation reward of 20-step sorting episodes."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    cfg = DecPPOConfig(n_envs=16, n_steps=64, update_epochs=4, learning_rate=1e-3)
    ppo = DecPPO(cfg, "local", seed=0)
    env = E.SortingTeamBatchEnv(cfg.n_envs, 0, max_steps=20)
    env.reset()
    returns = []
    for _ in range(12):
        rollout = ppo.collect(env, rng)
        returns.append(rollout.episode_stats(20)["return"])
        ppo.update(rollout, rollout.env_reward, rng)
    assert returns[0] < 0 < np.mean(returns[-3:])
    assert np.mean(returns[-3:]) > np.mean(returns[:2]) + 1.5


def test_gae_matches_a_hand_computation_and_stops_at_truncation():
    ppo = DecPPO(SMALL_PPO, "local", seed=0)
    with torch.no_grad():  # a constant critic V = 1 makes the recursion checkable by hand
        last = ppo.critic[-1]
        last.weight.zero_()
        last.bias.fill_(1.0)
    T, n = 3, 1
    zeros = np.zeros((T, n, 2), dtype=np.int64)
    from hrcdata.irl.dec_ppo import Rollout
    truncated = np.array([[False], [True], [False]])
    rollout = Rollout(zeros, zeros, np.zeros((T, n, 2)), zeros, truncated, np.zeros((T, n)),
                      np.zeros((T, n), bool), np.zeros((T, n)), np.zeros((T, n)))
    rewards = np.array([[1.0], [2.0], [3.0]])
    adv, ret = ppo.advantages(rollout, rewards)
    g, lam = SMALL_PPO.gamma, SMALL_PPO.gae_lambda
    delta = rewards[:, 0] + g * 1.0 - 1.0
    expected = [delta[0] + g * lam * delta[1], delta[1], delta[2]]
    np.testing.assert_allclose(adv[:, 0], expected, rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], np.array(expected) + 1.0, rtol=1e-6)


def test_discriminator_separates_expert_from_random_pairs(tiny_demos):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    demos = TeamDemonstrations.from_dataset(expert_team_dataset(30, seed=1, max_steps=25))
    ok = demos.has_next
    s, a, s2 = demos.states[ok], demos.actions[ok], demos.next_states[ok]
    # Random pairs: the expert's states, uniformly random joint actions, the true successor.
    ra = rng.integers(E.N_ACTIONS, size=a.shape)
    rs2 = E.joint_step(s, ra, rng.random(s.shape))[0]
    codes = StateCodes(torch.device("cpu"))

    def code(states, actions, nxt):
        st = torch.as_tensor(states)
        act = torch.cat([F.one_hot(torch.as_tensor(actions[:, i]), E.N_ACTIONS) for i in range(2)], 1).float()
        return codes.joint(st), act, codes.joint(torch.as_tensor(nxt))

    disc = AIRLDiscriminator((128, 128), 0.95)
    opt = torch.optim.Adam(disc.parameters(), lr=3e-4)
    log_uniform = -2 * np.log(E.N_ACTIONS)  # both policies uniform: log Π π_i
    n_train = len(s) * 3 // 4
    for _ in range(400):
        i = rng.integers(n_train, size=128)
        logit_e = disc(*code(s[i], a[i], s2[i])) - log_uniform
        logit_r = disc(*code(s[i], ra[i], rs2[i])) - log_uniform
        loss = F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e)) + \
            F.binary_cross_entropy_with_logits(logit_r, torch.zeros_like(logit_r))
        opt.zero_grad()
        loss.backward()
        opt.step()
    held = slice(n_train, None)
    same = (ra[held] == a[held]).all(axis=1)  # a random pair that happens to be the expert's
    with torch.no_grad():
        expert_ok = (disc(*code(s[held], a[held], s2[held])) > log_uniform).numpy()
        random_ok = (disc(*code(s[held], ra[held], rs2[held])) < log_uniform).numpy()[~same]
    assert expert_ok.mean() > 0.9 and random_ok.mean() > 0.9


def _small(cls, iterations, seed=0):
    return cls(AIRLConfig(iterations=iterations, seed=seed, disc_updates=2, ppo=SMALL_PPO))


@pytest.mark.parametrize("cls", [DecAIRL, CentralAIRL])
def test_resuming_from_a_checkpoint_continues_bit_identically(cls, tiny_demos, tmp_path):
    torch.set_num_threads(1)
    straight = _small(cls, 4).fit(tiny_demos, checkpoint=tmp_path / "a.pt", checkpoint_every=2)
    _small(cls, 2).fit(tiny_demos, checkpoint=tmp_path / "b.pt")
    resumed = _small(cls, 4).fit(tiny_demos, checkpoint=tmp_path / "b.pt", resume=True)
    assert resumed.n_iter_ == straight.n_iter_ == 4
    np.testing.assert_array_equal(resumed.policies_, straight.policies_)
    for name, module in (("actors", "actors"), ("critic", "critic")):
        for p, q in zip(getattr(straight.ppo_, module).parameters(), getattr(resumed.ppo_, module).parameters()):
            assert torch.equal(p, q), name
    for p, q in zip(straight.discriminator_.parameters(), resumed.discriminator_.parameters()):
        assert torch.equal(p, q)
    assert straight.env_.get_state()["rng"] == resumed.env_.get_state()["rng"]
    # A different seed is another run: refused, not silently mixed.
    from hrcdata.errors import BadInputError
    with pytest.raises(BadInputError, match="other hyperparameters"):
        _small(cls, 4, seed=1).fit(tiny_demos, checkpoint=tmp_path / "b.pt", resume=True)


def test_policy_tables_are_distributions_and_lba_uses_the_expert_states(tiny_demos):
    model = _small(DecAIRL, 1).fit(tiny_demos)
    assert model.policies_.shape == (2, 96, 6)
    np.testing.assert_allclose(model.policies_.sum(-1), 1.0, atol=1e-9)
    central = _small(CentralAIRL, 1).fit(tiny_demos)
    assert central.policies_.shape == (2, 96, 96, 6)
    # LBA of the experts themselves is 1; of a policy that always waits, the share of Noop states.
    assert team_metrics.learned_behavior_accuracy(team_metrics.expert_tables())["robot"]["lba"] == 1.0
    noop = np.zeros((2, 96, 6))
    noop[..., 0] = 1.0
    pairs, weights = team_metrics.evaluation_states()
    share = (E.EXPERT[0, pairs[:, 0]] == 0).mean()
    assert team_metrics.learned_behavior_accuracy(noop)["robot"]["lba"] == pytest.approx(share)


def test_execution_under_a_noisy_view_of_the_human():
    from hrcdata.irl.domains import sorting_team

    expert = team_metrics.expert_tables()
    exact = team_metrics.execute(expert, episodes=50, seed=0)
    assert exact["adverse_mean"] == 0.0 and exact["correct_mean"] > 40
    # The expert robot reads only its own local state, whose interaction factor it
    # senses: a noisy view of the human changes nothing. Inferring the factor from
    # that view lets the noise through.
    O = sorting_team.observation_model(0.4)
    sensed = team_metrics.execute(expert, episodes=50, seed=0, observation_model=O)
    inferred = team_metrics.execute(expert, episodes=50, seed=0, observation_model=O, interaction="inferred")
    assert sensed == exact
    assert inferred["adverse_mean"] > 0.0
