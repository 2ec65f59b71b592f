"""The assembly labeler's pieces without a recording: its steps through the step rule (a
labeler's own decisions kept, absent frames as absent rows, the team id carried into the
format-2 dataset), and the order its replay uses."""

from __future__ import annotations

import numpy as np

from hrcdata.labelers.steps import ABSENT, UNKNOWN, FrameLabel, collapse


def _frames(spec):
    """FrameLabels of (state, action, decision, team, n frames) runs, 10 Hz."""
    out, t = [], 0
    for state, action, decision, team, n in spec:
        for _ in range(n):
            out.append(FrameLabel(t, state, action, 0.0 if action == UNKNOWN else 1.0, decision, team))
            t += 100_000_000
    return out


def test_a_labelers_own_decisions_stay_steps_and_absent_frames_are_absent_steps():
    labels = _frames([(7, 3, 0, 3, 5), (8, 3, 1, 3, 5), (ABSENT, ABSENT, 2, 1, 5), (UNKNOWN, UNKNOWN, 3, 3, 5),
                      (9, 0, 4, 3, 1)])
    steps = collapse(labels, min_frames=2, state_frames=3)
    # Two HoldInPlace decisions in a row stay two steps (the action-run rule would merge them);
    # a one-frame decision is kept.
    assert [(s.state, s.action) for s in steps] == [(7, 3), (8, 3), (ABSENT, ABSENT), (UNKNOWN, UNKNOWN), (9, 0)]
    assert [(s.first, s.last) for s in steps] == [(0, 4), (5, 9), (10, 14), (15, 19), (20, 20)]
    # Without decisions the rule is the old one: equal actions merge.
    plain = [FrameLabel(l.stamp_ns, l.state, l.action, l.confidence) for l in labels[:10]]
    assert len(collapse(plain, 2, 3)) == 1


def test_team_and_absent_rows_reach_the_format_2_dataset():
    from hrcdata.extraction.episodes import steps_of_labels, to_dataset

    robot = _frames([(0, 0, 0, 1, 4), (11, 1, 1, 1, 4), (22, 3, 2, 3, 4)])
    human = _frames([(ABSENT, ABSENT, 0, 1, 4), (ABSENT, ABSENT, 1, 1, 4), (UNKNOWN, UNKNOWN, 2, 3, 4)])
    stamps = [l.stamp_ns for l in robot]
    truth = {s: {"robot": {"state_index": 0, "action_index": 0, "in_team": True},
                 "human": {"state_index": -1, "action_index": -1, "in_team": k >= 8}} for k, s in enumerate(stamps)}
    ep = steps_of_labels("x.mcap", "0" * 64, stamps, {"robot": robot, "human": human}, truth, task="assembly")
    cols = ep.columns["human"]
    assert cols["absent"].tolist() == [True, True, False] and cols["team"].tolist() == [1, 1, 3]
    assert cols["gt_absent"].tolist() == [1, 1, 0] and cols["obs_state"].tolist() == [-1, -1, -1]
    steps = to_dataset([ep], {}).steps
    human_rows = steps[steps.agent == "human"]
    # Absent is not occluded; the unseen step in the team is.
    assert human_rows["occluded"].tolist() == [False, False, True]
    assert steps[steps.agent == "robot"]["team"].tolist() == [1, 1, 3]


def test_the_replays_order_is_the_one_the_steps_showed_completed_into_a_valid_one():
    from hrcdata.labelers.assembly.rules import AssemblyRuleLabeler
    from hrcdata.labelers.assembly.task import mdp

    A = mdp.Action
    acts = [(A.ChooseTask, -1, None, None), (A.Pick, -1, "support_2", None), (A.Place, -1, "support_2", None),
            (A.CallAgent, -1, "support_2", None), (A.Pick, A.Pick, "leg_2", "support_1")]
    order = AssemblyRuleLabeler.order_shown(acts)
    assert mdp.check_order(order) == order
    names = [mdp.SUBTASKS[k] for k in order]
    # The robot's pick before the human's in one step.
    assert names[:4] == ["PlaceSupport2", "ScrewSupport2", "PlaceLeg2", "PlaceSupport1"]
    assert np.all(np.sort(order) == np.arange(mdp.N_SUBTASKS))
