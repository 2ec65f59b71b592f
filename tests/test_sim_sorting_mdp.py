"""hrcdata.tasks.sorting: the Dec-MDP's local state index, interaction rule and scripted expert."""

from __future__ import annotations

import itertools

import pytest

from hrcdata.tasks import sorting as S
from hrcdata.tasks.sorting import Action, Eef, LocalState, Onion, Prediction


def test_sizes_and_names():
    assert S.N_LOCAL_STATES == 96 and S.N_ACTIONS == 6
    assert S.ONION_LOCATIONS == ("Unknown", "OnConveyor", "InFront", "AtHome")
    assert S.EEF_LOCATIONS == ("InBin", "OnConveyor", "InFront", "AtHome")
    assert S.PREDICTIONS == ("Unknown", "Bad", "Good")
    assert S.ACTIONS == ("Noop", "Detect", "Pick", "Inspect", "PlaceOnConveyor", "PlaceInBin")
    assert [name for name, _ in S.STATE_FACTORS] == ["onion", "eef", "prediction", "interaction"]


def test_index_formula_mixed_radix_first_fastest():
    seen = set()
    for o, e, p, i in itertools.product(range(4), range(4), range(3), range(2)):
        index = S.encode_state(o, e, p, i)
        assert index == o + 4 * (e + 4 * (p + 3 * i))
        assert S.decode_state(index) == LocalState(o, e, p, i)
        assert LocalState(o, e, p, i).index == index
        seen.add(index)
    assert seen == set(range(96))
    # First factor fastest: neighbouring indices differ in the onion location.
    assert S.decode_state(1).onion == 1 and S.decode_state(4).eef == 1 and S.decode_state(48).interaction == 1


def test_names_round_trip():
    state = LocalState(Onion.InFront, Eef.InFront, Prediction.Good, 1)
    names = state.names()
    assert names == {"onion": "InFront", "eef": "InFront", "prediction": "Good", "interaction": "1"}
    assert LocalState.from_names(names) == state
    with pytest.raises(ValueError):
        LocalState.from_names({"onion": "Nowhere", "eef": "InBin", "prediction": "Good", "interaction": "0"})


@pytest.mark.parametrize("bad", [(4, 0, 0, 0), (0, -1, 0, 0), (0, 0, 3, 0), (0, 0, 0, 2), (0.5, 0, 0, 0), (True, 0, 0, 0)])
def test_local_state_validation(bad):
    with pytest.raises(ValueError):
        LocalState(*bad)


@pytest.mark.parametrize("bad", [-1, 96, 2.5])
def test_decode_validation(bad):
    with pytest.raises(ValueError):
        S.decode_state(bad)


def test_interaction_rule():
    infront_good = LocalState(Onion.InFront, Eef.InFront, Prediction.Good)
    infront_bad = LocalState(Onion.InFront, Eef.InFront, Prediction.Bad)
    nothing = LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown)
    on_belt = LocalState(Onion.OnConveyor, Eef.AtHome, Prediction.Bad)
    held = LocalState(Onion.AtHome, Eef.AtHome, Prediction.Good)
    assert S.is_interaction(infront_good, infront_good)      # both about to put back
    assert not S.is_interaction(infront_good, infront_bad)   # one goes to its bin
    assert S.is_interaction(on_belt, on_belt.with_interaction(0))  # both about to pick
    assert S.is_interaction(on_belt, infront_good) and S.is_interaction(infront_good, on_belt)  # pick vs put back
    assert not S.is_interaction(on_belt, held)
    # Deviation from the public code: detecting (nothing in focus) contends for nothing,
    # so an agent that finds no onion does not hold the other one up.
    assert not S.is_interaction(nothing, nothing)
    assert not S.is_interaction(nothing, on_belt) and not S.is_interaction(on_belt, nothing)
    r, h = S.with_interaction(on_belt, infront_good)
    assert r.interaction == h.interaction == 1
    r, h = S.with_interaction(nothing, nothing)
    assert r.interaction == h.interaction == 0


def test_contends_for_belt_is_about_to_pick_or_put_back():
    """Exactly the consistent states whose expert action takes the hand into the belt."""
    belt_actions = {Action.Pick, Action.PlaceOnConveyor}
    for index in range(48):
        state = S.decode_state(index)
        if state.is_consistent() and state.eef != Eef.OnConveyor:
            assert S.contends_for_belt(state) == (S.expert_policy(state, "human") in belt_actions), state.names()


def test_transitions_follow_the_public_code():
    start = LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown)
    assert set(S.next_states(start, Action.Detect)) == {LocalState(1, 3, 1), LocalState(1, 3, 2)}
    picked = S.next_states(LocalState(1, 3, 2), Action.Pick)
    assert picked == (LocalState(3, 3, 2),)
    assert set(S.next_states(LocalState(3, 3, 2), Action.Inspect)) == {LocalState(2, 2, 1), LocalState(2, 2, 2)}
    assert S.next_states(LocalState(2, 2, 2), Action.PlaceOnConveyor) == (LocalState(0, 1, 0),)
    assert S.next_states(LocalState(3, 3, 1), Action.PlaceInBin) == (LocalState(0, 0, 0),)
    assert not S.is_valid_action(LocalState(1, 1, 2), Action.Pick)       # gripper on the belt already
    assert not S.is_valid_action(start, Action.Inspect)                   # nothing in hand
    with pytest.raises(ValueError):
        S.next_states(start, Action.PlaceInBin)


def test_every_consistent_state_has_a_valid_expert_action():
    for agent in S.AGENTS:
        for index in range(96):
            state = S.decode_state(index)
            if state.is_consistent():
                assert S.is_valid_action(state, S.expert_policy(state, agent)), (agent, state.names())


def test_expert_policy_prescriptions():
    p = S.expert_policy
    assert p(LocalState(0, 0, 0), "human") == Action.Detect
    assert p(LocalState(1, 3, 1), "human") == Action.Pick
    assert p(LocalState(3, 3, 1), "human") == Action.PlaceInBin          # visibly blemished: discard at once
    assert p(LocalState(3, 3, 2), "human") == Action.Inspect
    assert p(LocalState(2, 2, 2), "human") == Action.PlaceOnConveyor
    assert p(LocalState(2, 2, 1), "human") == Action.PlaceInBin
    for index in range(48, 96):                                            # every interaction state
        assert p(S.decode_state(index), "robot") == Action.Noop
        assert p(S.decode_state(index), "human") == p(S.decode_state(index - 48), "human")
    table = S.expert_policy_table("robot")
    assert len(table) == 96 and table[S.encode_state(3, 3, 2, 0)] == Action.Inspect
    with pytest.raises(ValueError):
        p(LocalState(0, 0, 0), "dog")


def test_expert_rollout_sorts_one_onion_each_way():
    """Following the expert through next_states ends in the bin for Bad, on the belt for Good."""
    for verdict, final in ((Prediction.Bad, LocalState(0, 0, 0)), (Prediction.Good, LocalState(0, 1, 0))):
        state = LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown)
        actions = []
        for _ in range(6):
            a = S.expert_policy(state, "robot")
            actions.append(S.ACTIONS[a])
            options = S.next_states(state, a)
            state = next(s for s in options if s.prediction in (verdict, Prediction.Unknown)) if len(options) > 1 else options[0]
            if state.onion == Onion.Unknown:
                break
        assert state == final, actions


def test_transition_probabilities_follow_the_public_code_and_next_states():
    for s in range(S.N_LOCAL_STATES):
        state = S.decode_state(s)
        for a in range(S.N_ACTIONS):
            if not S.is_valid_action(state, a):
                with pytest.raises(ValueError):
                    S.transition(state, a)
                continue
            outcomes = S.transition(state, a)
            assert tuple(nxt for nxt, _ in outcomes) == S.next_states(state, a)
            assert sum(p for _, p in outcomes) == pytest.approx(1.0)
    detect = dict(S.transition(LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown), Action.Detect))
    assert detect[LocalState(Onion.OnConveyor, Eef.AtHome, Prediction.Bad)] == pytest.approx(0.4)
    good_home = LocalState(Onion.AtHome, Eef.AtHome, Prediction.Good)
    bad_home = LocalState(Onion.AtHome, Eef.AtHome, Prediction.Bad)
    front_bad = LocalState(Onion.InFront, Eef.InFront, Prediction.Bad)
    assert dict(S.transition(good_home, Action.Inspect))[front_bad] == pytest.approx(0.3)
    assert dict(S.transition(bad_home, Action.Inspect))[front_bad] == pytest.approx(0.9)
