"""The assembly task's oDec-MDP (hrcdata.tasks.assembly): orders against brute force, the
precondition, team-transition and reward rules against hand-worked cases, and the
scripted expert against a trace worked out by hand from the module's rules."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hrcdata.tasks import assembly as A
from hrcdata.tasks import task_spec

Act, N, St, Co, K = A.Action, A.Name, A.Status, A.Collab, A.Subtask


def _precedes_ok(order) -> bool:
    pos = {k: i for i, k in enumerate(order)}
    return all(A.PRECONDITION[k] is None or pos[A.PRECONDITION[k]] < pos[k] for k in range(A.N_SUBTASKS))


def test_valid_orders_are_the_permutations_the_preconditions_allow():
    brute = {p for p in itertools.permutations(range(A.N_SUBTASKS)) if _precedes_ok(p)}
    assert set(A.valid_orders()) == brute and len(brute) == 70
    for name, order in A.STUDY_ORDERS.items():
        assert order in brute, name
    # Task 1: support 2, its screws, leg 2, its screws, then side 1 (7.3.2).
    assert [A.SUBTASKS[k] for k in A.STUDY_ORDERS["task1"][:4]] == ["PlaceSupport2", "ScrewSupport2", "PlaceLeg2",
                                                                     "ScrewLeg2"]
    with pytest.raises(ValueError, match="not a valid assembly order"):
        A.start_state(order=(K.PlaceLeg1, *range(1, 8)))


def test_local_state_index_round_trips_and_first_factor_is_fastest():
    assert A.N_LOCAL_STATES == 11 * 7 * 3
    for i in range(A.N_LOCAL_STATES):
        s = A.decode_state(i)
        assert s.index == i
    assert A.encode_state(1, 0, 0) == 1 and A.encode_state(0, 1, 0) == 11 and A.encode_state(0, 0, 1) == 77


def test_seeded_start_draws_every_order_uniformly_enough_and_repeats_with_the_seed():
    a = [A.start_state(rng=np.random.default_rng(s)).order for s in range(5)]
    b = [A.start_state(rng=np.random.default_rng(s)).order for s in range(5)]
    assert a == b
    rng = np.random.default_rng(0)
    seen = {A.start_state(rng=rng).order for _ in range(2000)}
    assert len(seen) == 70
    s = A.start_state(rng=rng)
    assert s.team == 1 and s.human is None and s.robot == A.LocalState(N.None_, St.NotStarted, Co.unavailable)


def test_random_joint_actions_keep_the_rules_invariants():
    rng = np.random.default_rng(3)
    for episode in range(60):
        state = A.start_state(rng=rng, closed=episode % 4 == 0)
        for _ in range(80):
            acts = tuple(int(a) for a in rng.integers(A.N_ACTIONS, size=2))
            out = A.team_step(state, acts)
            nxt = out.state
            # A subtask is done only after its precondition (a support before its leg).
            for k in range(A.N_SUBTASKS):
                pre = A.PRECONDITION[k]
                if nxt.done[k] and pre is not None:
                    assert nxt.done[pre]
            # Done subtasks stay done, and the count of newly done ones is the reward's feature.
            assert all(nxt.done[k] for k in range(8) if state.done[k])
            assert out.completed == sum(nxt.done) - sum(state.done)
            # No subtask is held by both agents; the team id says who is present.
            if nxt.human is not None and nxt.robot.holds >= 0 and nxt.robot.holds == nxt.human.holds:
                assert A.is_screwing(nxt.robot.holds)  # only a screwing is shared
            assert nxt.team == (3 if nxt.human is not None else 1)
            assert (nxt.robot.collab == Co.unavailable) == (nxt.human is None)
            if state.closed:
                assert nxt.team == 3
            expected = 1.0 * out.completed - 0.1 - 0.3 * (state.human is not None)
            assert out.reward == pytest.approx(expected)
            state = nxt
            if state.finished:
                assert state.robot.name == N.Finished
                break


def _at(order, robot, human, done=()):
    d = tuple(k in done for k in range(8))
    return A.JointState(tuple(order), d, robot, human)


def test_a_call_brings_the_absent_human_in_for_the_screwing():
    order = A.STUDY_ORDERS["task1"]
    s = _at(order, A.LocalState(N.ScrewSupport2, St.NotStarted, Co.unavailable), None, done={K.PlaceSupport2})
    out = A.team_step(s, (Act.CallAgent, Act.NoOp))
    assert out.entered and out.state.team == 3 and A.team_transition(s, (Act.CallAgent, Act.NoOp)) == {3: 1.0}
    # Γ moves the team to c' = 3: the inter-team transition gives the entrant's state, c' = 1 has none.
    assert A.state_transition(s, (Act.CallAgent, Act.NoOp), 3) == {out.state: 1.0}
    assert A.state_transition(s, (Act.CallAgent, Act.NoOp), 1) == {}
    assert A.team_transition(s, (Act.Pick, Act.NoOp)) == {1: 1.0}  # an invalid action: c stays
    assert out.state.human == A.LocalState(N.ScrewSupport2, St.Called, Co.full)
    assert out.state.robot == A.LocalState(N.ScrewSupport2, St.Called, Co.full)
    # Holding alone does nothing; hold + screw twice drives both screws.
    st = out.state
    assert A.team_step(st, (Act.HoldInPlace, Act.NoOp)).state.robot.status == St.Called
    st = A.team_step(st, (Act.HoldInPlace, Act.ScrewIn)).state
    assert st.robot.status == st.human.status == St.HalfScrewed
    out = A.team_step(st, (Act.HoldInPlace, Act.ScrewIn))
    assert out.completed == 1 and out.state.done[K.ScrewSupport2]
    assert out.state.human == A.LocalState(N.ScrewSupport2, St.Screwed, Co.unavailable)
    assert out.state.robot.collab == Co.partial


def test_the_human_leaves_on_noop_when_unavailable_unless_called_or_closed():
    order = A.STUDY_ORDERS["task1"]
    done = {K.PlaceSupport2, K.ScrewSupport2}
    human = A.LocalState(N.Wait, St.NotStarted, Co.unavailable)
    s = _at(order, A.LocalState(N.PlaceLeg2, St.NotStarted, Co.partial), human, done)
    out = A.team_step(s, (Act.Pick, Act.NoOp))
    assert out.left and out.state.team == 1 and out.state.human is None
    assert out.state.robot == A.LocalState(N.PlaceLeg2, St.Picked, Co.unavailable)
    # Waiting (partial) is not leaving.
    waiting = _at(order, s.robot, A.LocalState(N.Wait, St.NotStarted, Co.partial), done)
    assert A.team_step(waiting, (Act.Pick, Act.NoOp)).state.team == 3
    # The closed team never loses its human.
    closed = A.JointState(s.order, s.done, s.robot, human, 0, closed=True)
    assert A.team_step(closed, (Act.Pick, Act.NoOp)).state.team == 3
    # A call in the same step keeps the human in, called for the screwing.
    calling = _at(order, A.LocalState(N.ScrewLeg2, St.NotStarted, Co.partial), human,
                  done | {K.PlaceLeg2})
    out = A.team_step(calling, (Act.CallAgent, Act.NoOp))
    assert not out.left and out.state.human == A.LocalState(N.ScrewLeg2, St.Called, Co.full)


def test_a_call_interrupts_a_parallel_placing_which_the_human_must_reset_first():
    order = A.STUDY_ORDERS["task2"]
    done = {K.PlaceSupport2, K.PlaceSupport1, K.ScrewSupport2}
    s = _at(order, A.LocalState(N.ScrewSupport1, St.NotStarted, Co.partial),
            A.LocalState(N.PlaceLeg2, St.Picked, Co.partial), done)
    st = A.team_step(s, (Act.CallAgent, Act.Place)).state  # the human's Place lands before the call: not interrupted
    assert st.done[K.PlaceLeg2] and st.human == A.LocalState(N.ScrewSupport1, St.Called, Co.full)
    st = A.team_step(s, (Act.CallAgent, Act.NoOp)).state
    assert st.human == A.LocalState(N.PlaceLeg2, St.Interrupted, Co.full)
    assert A.team_step(st, (Act.HoldInPlace, Act.ScrewIn)).state.robot.status == St.Called  # no progress
    st = A.team_step(st, (Act.HoldInPlace, Act.ResetTask)).state
    assert st.human == A.LocalState(N.ScrewSupport1, St.Called, Co.full)
    assert not st.done[K.PlaceLeg2] and A.available(st, A.HUMAN, set()) == K.PlaceLeg2  # the leg is pending again


def test_choosetask_follows_the_order_robot_first_and_the_human_takes_placings_only():
    order = A.STUDY_ORDERS["task2"]
    idle = A.LocalState(N.None_, St.NotStarted, Co.partial)
    s = A.JointState(order, (False,) * 8, idle, idle, closed=True)
    st = A.team_step(s, (Act.ChooseTask, Act.ChooseTask)).state
    assert st.robot.name == N.PlaceSupport2 and st.human.name == N.PlaceSupport1
    # Both supports placed: the next in the order is a screwing; the human finds no placing
    # (the legs wait for their supports' screws) and waits.
    done = (True, True) + (False,) * 6
    s = A.JointState(order, done, A.LocalState(N.PlaceSupport2, St.Placed, Co.partial),
                     A.LocalState(N.PlaceSupport1, St.Placed, Co.partial), closed=True)
    st = A.team_step(s, (Act.ChooseTask, Act.ChooseTask)).state
    assert st.robot.name == N.ScrewSupport2 and st.human == A.LocalState(N.Wait, St.NotStarted, Co.partial)


def test_expert_trace_of_task1_as_worked_by_hand():
    """Task 1, open team: the robot places support 2 (t 0-2), chooses its screwing and calls
    (t 3-4); the human enters at t 5, they screw (t 5-6); the human takes support 1 in
    parallel while the robot places leg 2 (t 7-9); the human finds nothing and waits
    (partial) while the robot calls for leg 2's screws (t 10-11), screwed at t 12-13;
    support 1's screws (call t 15, the human's leave overridden by it; t 16-17); then the
    human finds nothing (t 18) and leaves at t 19 (out from t 20), the robot places leg 1
    and calls again (t 22), the human is back at t 23, done at t 24."""
    steps = A.rollout(A.start_state(order=A.STUDY_ORDERS["task1"]))
    teams = [s.team for s, _, _ in steps]
    assert len(steps) == 25 and steps[-1][2].state.finished
    assert teams == [1] * 5 + [3] * 15 + [1] * 3 + [3] * 2
    assert [t for t, (_, _, o) in enumerate(steps) if o.entered] == [4, 22]
    assert [t for t, (_, _, o) in enumerate(steps) if o.left] == [19]
    robot_actions = [A.ACTIONS[a[0]] for _, a, _ in steps]
    assert robot_actions[:8] == ["ChooseTask", "Pick", "Place", "ChooseTask", "CallAgent", "HoldInPlace",
                                 "HoldInPlace", "ChooseTask"]
    assert steps[8][0].human.name == N.PlaceSupport1
    assert sum(o.reward for *_, o in steps) == pytest.approx(8 - 0.1 * 25 - 0.3 * 17)


def test_expert_finishes_every_order_and_calls_the_human_only_for_screwings():
    for order in A.valid_orders():
        for closed in (False, True):
            steps = A.rollout(A.start_state(order=order, closed=closed))
            assert steps and steps[-1][2].state.finished, order
            for state, acts, out in steps:
                if out.entered:
                    assert A.is_screwing(state.robot.subtask) and acts[0] == Act.CallAgent
                # The expert is a function of (team, agent, local state) only.
                assert acts[0] == A.expert_table()[state.team, 0, state.robot.index]
            present = sum(s.human is not None for s, _, _ in steps)
            assert present == len(steps) if closed else present < len(steps)


def test_taskspec_is_registered_with_the_parts_and_glove():
    spec = task_spec("assembly")
    assert spec.domain == "assembly-open" and spec.agents == ("robot", "human")
    assert spec.n_states == 231 and len(spec.actions) == 8
    assert spec.object_labels == (*A.PARTS, "glove")
    assert spec.default_rig.name == "assembly-cell.yaml"
    assert spec.check_parameters({"human_walk_s": 6})["human_walk_s"] == 6.0
    with pytest.raises(ValueError, match="robot_step_s"):
        spec.check_parameters({"robot_step_s": -1})
    with pytest.raises(ValueError, match="unknown parameter"):
        spec.check_parameters({"belt_speed_m_s": 0.1})
