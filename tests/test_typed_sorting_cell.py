"""The typed sorting cell (`record sorting --typed`): its ground truth follows the
sorting-typed domain's rules (type dynamics, the expert's gestures and signals, the
robot's belief and speeds), and the sorting task's truth stays valid."""

import pytest

from hrcdata.irl import sorting_typed as D
from hrcdata.tasks.sorting.mdp import decode_state, is_valid_action

pytest.importorskip("pybullet")


def _run(seed, seconds):
    from hrcdata.sim.cells.sorting.typed import TypedSortingCell, TypedSortingCellConfig

    with TypedSortingCell(TypedSortingCellConfig(width=96, height=72, passerby_stop_s=0), seed=seed) as cell:
        return list(cell.run_task(seconds))


def _decisions(ticks, agent):
    return [t["agents"][agent] | {"time_s": t["time_s"]} for t in ticks if t["agents"][agent]["decision"]]


@pytest.fixture(scope="module")
def ticks():
    return _run(1, 240.0)


def test_human_type_follows_the_domain_rule(ticks):
    steps = _decisions(ticks, "human")
    changes = 0
    for prev, cur in zip(steps, steps[1:]):
        was, now = prev["type_index"], cur["type_index"]
        # The type moves only at the end of a step, and tires the human only after a working step.
        if (was, now) == (0, 1):
            assert prev["typed_action_index"] in D.WORK_ACTIONS
        if was != now:
            changes += 1
            assert cur["indication"] == 0  # a change clears the flag ...
            # ... and the expert then signals it at once, with the gesture of its new type.
            assert cur["typed_action_index"] == (D.THUMBS_DOWN if now == 1 else D.THUMBS_UP)
            assert cur["gesture"] == D.ACTIONS[cur["typed_action_index"]]
        if now == 1 and cur["indication"] == 1:
            assert cur["typed_action_index"] == 0  # a fatigued human that has signalled rests
        # The sorting task's truth: a gesture or a rest is the task's Noop, a valid pair.
        assert is_valid_action(decode_state(cur["state_index"]), cur["action_index"])
        if cur["typed_action_index"] >= D.N_TASK_ACTIONS or now == 1:
            assert cur["action"] == "Noop"
        assert cur["typed_state_index"] == D.encode(cur["state_index"], now, cur["indication"])
    assert changes >= 2, "a 240 s episode should see the human tire and recover"
    # The gesture pose is held part of a gesture only, never outside one.
    shown = [t["agents"]["human"] for t in ticks if t["agents"]["human"]["gesture_shown"]]
    assert shown and all(h["gesture"] in ("ThumbsUp", "ThumbsDown") for h in shown)


def test_robot_modes_follow_its_belief(ticks):
    steps = _decisions(ticks, "robot")
    saw_speed_up = False
    for prev, cur in zip(steps, steps[1:]):
        b = prev["belief_fatigued"]
        if prev["typed_action_index"] == D.SPEED_UP:
            saw_speed_up = True
            assert prev["type_index"] == 0 and b > 0.5 and cur["type_index"] == 1
        if prev["typed_action_index"] == D.SLOW_DOWN:
            assert prev["type_index"] == 1 and b < 0.5 and cur["type_index"] == 0
        if cur["type_index"] != prev["type_index"]:
            assert prev["typed_action_index"] in (D.SPEED_UP, D.SLOW_DOWN)  # only its signal changes its mode
        # The expert's choice: in collaborative mode and believing the human tired, it speeds up.
        if cur["type_index"] == 0 and cur["belief_fatigued"] > 0.5:
            assert cur["typed_action_index"] == D.SPEED_UP
    assert saw_speed_up
    # Its belief is the exact filter's: 0.8 once a ThumbsDown has ended, 0 or 0.1 while working.
    beliefs = {round(t["agents"]["robot"]["belief_fatigued"], 6) for t in ticks}
    assert beliefs <= {0.0, 0.1, 0.8}


def test_same_seed_same_types_and_the_untyped_cell_unchanged():
    from hrcdata.sim.cells.sorting.cell import SortingCell
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    a, b = _run(4, 30.0), _run(4, 30.0)
    assert [t["agents"] for t in a] == [t["agents"] for t in b]
    with SortingCell(SortingCellConfig(width=96, height=72, passerby_stop_s=0), seed=4) as cell:
        plain = list(cell.run_task(5.0))
    assert all("type" not in t["agents"]["human"] for t in plain)
