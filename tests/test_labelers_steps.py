"""Frame labels collapse into one step per decision, as an annotator would."""

from __future__ import annotations

from hrcdata.labelers.steps import FrameLabel, collapse

U = -1


def frames(actions, states=None):
    states = states if states is not None else [10 + a if a >= 0 else -1 for a in actions]
    return [FrameLabel(stamp_ns=1000 * i, state=s, action=a) for i, (a, s) in enumerate(zip(actions, states))]


def summary(steps):
    return [(s.action, s.first, s.last) for s in steps]


def test_runs_become_steps_and_flicker_is_absorbed():
    labels = frames([1] * 5 + [2, 1] + [1] * 3 + [2] * 6 + [3] * 4)
    assert summary(collapse(labels)) == [(1, 0, 9), (2, 10, 15), (3, 16, 19)]
    # A short first run joins the one after it.
    assert summary(collapse(frames([4, 4] + [2] * 5))) == [(2, 0, 6)]


def test_decision_state_comes_from_the_first_frames_and_stamp_from_the_middle():
    states = [7, 7, 8] + [9] * 7
    (step,) = collapse(frames([1] * 10, states))
    assert step.state == 7 and step.stamp_ns == 4000 and step.confidence == 1.0


def test_briefly_unseen_frames_inside_one_action_belong_to_it():
    assert summary(collapse(frames([2] * 6 + [U] * 3 + [2] * 6))) == [(2, 0, 14)]
    # Unseen for longer than a typical step: something else may have happened there.
    assert summary(collapse(frames([2] * 4 + [U] * 6 + [2] * 4))) == [(2, 0, 3), (U, 4, 6), (U, 7, 9), (2, 10, 13)]


def test_a_long_occlusion_between_actions_becomes_occluded_steps_of_typical_length():
    # Visible steps last 5 frames; 10 unseen frames between different actions: two steps.
    steps = collapse(frames([1] * 5 + [U] * 10 + [3] * 5 + [4] * 5))
    assert summary(steps) == [(1, 0, 4), (U, 5, 9), (U, 10, 14), (3, 15, 19), (4, 20, 24)]
    assert steps[1].occluded and steps[1].state == -1 and steps[1].confidence == 0.0


def test_a_short_gap_between_actions_is_split():
    assert summary(collapse(frames([1] * 5 + [U] * 2 + [3] * 5))) == [(1, 0, 5), (3, 6, 11)]


def test_all_flicker_is_one_step_and_empty_is_none():
    assert summary(collapse(frames([1, 2, 1, 2]))) == [(1, 0, 3)]
    assert collapse([]) == []
    assert summary(collapse(frames([U] * 4))) == [(U, 0, 3)]
