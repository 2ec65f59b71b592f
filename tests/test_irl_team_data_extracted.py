"""Extracted datasets count each agent's own decisions; the team learners join them in
time (irl.team_data.joint_steps_by_stamp) into joint pairs whose per-agent successors
are that agent's next decision."""

import numpy as np

from hrcdata.extraction import EpisodeSteps, to_dataset
from hrcdata.irl.team_data import TeamDemonstrations


def _episode(robot, human):
    ep = EpisodeSteps("rec.mcap", "0" * 64, 100, has_groundtruth=False)
    for agent, steps in (("robot", robot), ("human", human)):
        s, a, stamp = (np.array(c, np.int64) for c in zip(*steps))
        ep.columns[agent] = {"obs_state": s, "obs_action": a, "gt_state": np.full(len(s), -1),
                             "gt_action": np.full(len(s), -1), "stamp_ns": stamp, "confidence": np.ones(len(s))}
    return ep


def test_per_agent_steps_join_by_stamp_with_own_successors():
    # robot decides at 10, 30, 50; human at 20, 40 (asynchronous, as in the cell).
    ds = to_dataset([_episode([(1, 0, 10), (2, 1, 30), (3, 2, 50)], [(7, 3, 20), (8, 4, 40)])], {})
    demos = TeamDemonstrations.from_dataset(ds)
    # Joint steps start once both have decided: stamps 20, 30, 40, 50.
    assert demos.states.tolist() == [[1, 7], [2, 7], [2, 8], [3, 8]]
    assert demos.actions.tolist() == [[0, 3], [1, 3], [1, 4], [2, 4]]
    # Successor of each agent: its next own decision state (-1 after its last).
    assert demos.next_states.tolist() == [[2, 8], [3, 8], [3, -1], [-1, -1]]
    assert demos.counts["joined_by_stamp"] and demos.counts["pairs"] == 4
    assert demos.starts.tolist() == [[1, 7]]


def test_an_occluded_step_is_left_out_of_every_joint_step_it_spans_and_counted():
    ds = to_dataset([_episode([(1, 0, 10), (-1, -1, 30), (3, 2, 50)], [(7, 3, 20), (8, 4, 40)])], {})
    demos = TeamDemonstrations.from_dataset(ds)
    assert demos.states.tolist() == [[1, 7], [3, 8]]
    assert demos.counts["occluded_pairs"] == 2
    # The robot's step before the occluded one has no seen successor.
    assert demos.next_states.tolist() == [[-1, 8], [-1, -1]]
