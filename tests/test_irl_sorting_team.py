"""The sorting-team tabular domain: one agent's view of the team Dec-MDP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hrcdata.irl import planning
from hrcdata.irl.domains import get_domain
from hrcdata.irl.domains import sorting_team as st
from hrcdata.tasks import sorting as S


@pytest.mark.parametrize("agent", S.AGENTS)
def test_each_expert_is_optimal_for_its_true_weights(agent):
    mdp = get_domain("sorting-team").for_agent(agent).mdp
    assert (mdp.n_states, mdp.n_actions, mdp.n_features) == (96, 6, len(st.FEATURES))
    np.testing.assert_array_equal(mdp.true_weights, st.TRUE_WEIGHTS[agent])
    Q = planning.optimal_q(mdp, mdp.true_weights)
    policy = S.expert_policy_table(agent)
    for s in st.consistent_states():
        assert Q[s, policy[s]] >= Q[s].max() - 1e-9, (agent, S.decode_state(s).names())


def test_robot_waits_in_interaction_the_human_does_not():
    robot = get_domain("sorting-team").for_agent("robot").mdp
    human = get_domain("sorting-team").for_agent("human").mdp
    pick_state = S.LocalState(S.Onion.OnConveyor, S.Eef.AtHome, S.Prediction.Good, 1).index
    assert planning.optimal_q(robot, robot.true_weights)[pick_state].argmax() == S.Action.Noop
    assert planning.optimal_q(human, human.true_weights)[pick_state].argmax() == S.Action.Pick


def test_interaction_flag_is_folded_by_the_other_agents_contention():
    q = st.interaction_probabilities()
    assert set(q) == set(S.AGENTS) and all(0.0 < p < 1.0 for p in q.values())
    T = st.transitions(0.25)
    home = S.LocalState(S.Onion.Unknown, S.Eef.AtHome, S.Prediction.Unknown).index
    after_detect = {S.LocalState(S.Onion.OnConveyor, S.Eef.AtHome, p, i).index: w
                    for p, w in ((S.Prediction.Bad, 0.4), (S.Prediction.Good, 0.6)) for i in (0, 1)}
    for s_next, w in after_detect.items():
        flag = S.decode_state(s_next).interaction
        assert T[home, S.Action.Detect, s_next] == pytest.approx(w * (0.25 if flag else 0.75))
    # Nothing in focus contends for nothing: no interaction after a placement.
    front_good = S.LocalState(S.Onion.InFront, S.Eef.InFront, S.Prediction.Good).index
    placed = S.LocalState(S.Onion.Unknown, S.Eef.OnConveyor, S.Prediction.Unknown).index
    assert T[front_good, S.Action.PlaceOnConveyor, placed] == 1.0
    # Invalid actions keep the local state.
    assert T[home, S.Action.PlaceInBin, home] == 1.0


def test_features_only_on_valid_actions_and_alias_resolves():
    phi = st.features()
    for s, a in itertools.product(range(96), range(6)):
        if not S.is_valid_action(S.decode_state(s), a):
            assert not phi[s, a].any()
    assert get_domain("sorting").name == "sorting-single"
    assert get_domain("sorting").mdp.n_states == 48


def test_train_on_a_team_dataset_needs_the_agent(tmp_path, capsys):
    import pandas as pd

    from hrcdata.cli import main
    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.irl.demos import synthesize_dataset

    parts = [synthesize_dataset("sorting-team", 3, 40, occlusion=0.1, noise=0.2, seed=k, agent=agent)
             for k, agent in enumerate(S.AGENTS)]
    meta = get_domain("sorting-team").dataset_meta({"generator": "test"})
    team = TrajectoryDataset(meta, pd.concat([p.steps for p in parts], ignore_index=True),
                             {agent: p.observation_model for agent, p in zip(S.AGENTS, parts)})
    path = team.write(tmp_path / "team")
    assert main(["train", "map-birl", str(path), "--out", str(tmp_path / "m"), "--quiet"]) == 2
    assert "say which one to learn from (--agent)" in capsys.readouterr().err
    assert main(["train", "mmap-birl", str(path), "--agent", "robot", "--out", str(tmp_path / "m"), "--quiet"]) == 0
    import json
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["agent"] == "robot" and doc["feature_names"] == list(st.FEATURES)
    assert doc["true_weights"] == list(st.TRUE_WEIGHTS["robot"])


def test_the_robot_cuts_its_belt_actions_short_when_the_human_contends():
    """The cell's yielding rule (protocol.robot_yields) in the robot's MDP: a Pick or a
    PlaceOnConveyor chosen outside an interaction stays where it was, in interaction,
    with the human's contention probability; the human never yields."""
    q = st.interaction_probabilities()["robot"]
    robot = get_domain("sorting-team").for_agent("robot").mdp.T
    human = get_domain("sorting-team").for_agent("human").mdp.T
    for state, action in ((S.LocalState(S.Onion.OnConveyor, S.Eef.AtHome, S.Prediction.Good), S.Action.Pick),
                          (S.LocalState(S.Onion.InFront, S.Eef.InFront, S.Prediction.Good), S.Action.PlaceOnConveyor)):
        s, cut = state.index, state.with_interaction(1).index
        assert robot[s, action, cut] == pytest.approx(q) and human[s, action, cut] == 0.0
        assert robot[s, action].sum() == pytest.approx(1.0)
        # Chosen in an interaction it is not cut short; Detect, Inspect and PlaceInBin never are.
        assert robot[cut, action, cut] == 0.0
    front_bad = S.LocalState(S.Onion.InFront, S.Eef.InFront, S.Prediction.Bad)
    assert robot[front_bad.index, S.Action.PlaceInBin, front_bad.with_interaction(1).index] == 0.0
