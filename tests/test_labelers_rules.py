"""The rule-based labeler against the simulator's ground truth, with an oracle
perception (true hand and onion positions, blemishes as each agent's viewpoint shows
them): what the rules get right when perception is perfect."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.labelers.sorting.rules import label_frames
from hrcdata.labelers.scene import SceneFrame
from hrcdata.labelers.sorting.truth import from_groundtruth
from hrcdata.labelers.steps import collapse
from hrcdata.tasks.sorting.regions import REGIONS


def _oracle_episode(seed: int):
    pytest.importorskip("pybullet")
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig

    with SortingCell(SortingCellConfig(width=16, height=12), seed=seed) as cell:
        truths = list(cell.run_task(90.0))
    stamps = [int(round(k * 1e8)) for k in range(len(truths))]
    eyes = {agent: np.asarray(REGIONS[agent].eye) for agent in REGIONS}
    frames = from_groundtruth([t["agents"] for t in truths], [t["objects"] for t in truths], stamps, eyes)
    return truths, frames


def _bin_placements_after_inspection(truths, agent: str) -> list[int]:
    """The frames of `agent` placing into the bin right after an inspection (of a bad onion)."""
    from hrcdata.tasks.sorting.mdp import Action

    actions = [t["agents"][agent]["action_index"] for t in truths]
    out, previous = [], None
    for t, a in enumerate(actions):
        if a != (actions[t - 1] if t else None):
            previous = actions[t - 1] if t else None
        if a == Action.PlaceInBin and previous == Action.Inspect:
            out.append(t)
    return out


@pytest.fixture(scope="module")
def episode():
    return _oracle_episode(1)


@pytest.mark.parametrize("agent, action_floor, state_floor", [("human", 0.95, 0.85), ("robot", 0.9, 0.85)])
def test_rule_steps_match_the_ground_truth_with_perfect_perception(episode, agent, action_floor, state_floor):
    truths, frames = episode
    steps = collapse(label_frames(frames)[agent], min_frames=2)
    assert len(steps) > 15
    middle = [truths[(s.first + s.last) // 2]["agents"][agent] for s in steps]
    action_accuracy = np.mean([s.action == m["action_index"] for s, m in zip(steps, middle)])
    state_accuracy = np.mean([s.state == m["state_index"] for s, m in zip(steps, middle)])
    assert action_accuracy >= action_floor and state_accuracy >= state_floor, (action_accuracy, state_accuracy)


def test_an_unseen_hand_makes_occluded_steps_not_guesses(episode):
    truths, frames = episode
    hidden = range(200, 260)  # the human out of view for 6 s
    blind = [SceneFrame(f.stamp_ns, {**f.hands, "human": None} if t in hidden else f.hands, f.onions)
             for t, f in enumerate(frames)]
    labels = label_frames(blind)["human"]
    assert all(labels[t].state == -1 and labels[t].action == -1 and labels[t].confidence == 0 for t in hidden)
    steps = collapse(labels, min_frames=2)
    covering = [s for s in steps if s.first <= 230 <= s.last]
    assert covering and covering[0].occluded


def test_an_inspection_counts_every_cameras_view_of_the_onion(episode):
    """An onion turned in front of an agent's face shows its blemish to one camera or
    another: with the agent's own view never showing a blemish (its choices all read
    Good), an inspection of a blemished onion still ends Bad from the other view."""
    import dataclasses

    from hrcdata.tasks.sorting.mdp import Action, Prediction, decode_state

    truths, frames = episode
    blind = [SceneFrame(f.stamp_ns, f.hands, {agent: tuple(dataclasses.replace(o, verdicts={agent: False}) for o in seen)
                                              for agent, seen in f.onions.items()}) for f in frames]
    for agent in ("robot", "human"):
        labels = label_frames(blind)[agent]
        actions = [t["agents"][agent]["action_index"] for t in truths]
        # Frames placing into the bin right after an inspection: the truth's verdict was Bad.
        after_inspection, previous = [], None
        for t, a in enumerate(actions):
            if a != (actions[t - 1] if t else None):
                previous = actions[t - 1] if t else None
            if a == Action.PlaceInBin and previous == Action.Inspect and labels[t].state >= 0:
                after_inspection.append(t)
        assert len(after_inspection) >= 5, agent
        bad = np.mean([decode_state(labels[t].state).prediction == Prediction.Bad for t in after_inspection])
        assert bad >= 0.8, (agent, bad)


def test_a_held_onion_keeps_its_identity_through_a_new_track_id():
    """The tracker may give an onion turned in a hand a new id: held without letting go,
    it is the same onion (its votes gathered under every id it went by)."""
    from hrcdata.labelers.sorting.rules import _continue_held_onion

    held = np.array([-1, 5, 5, 9, 9, -1, 9, 7, -1, 3])
    aliases = _continue_held_onion(held)
    assert held.tolist() == [-1, 5, 5, 5, 5, -1, 5, 5, -1, 3]
    assert aliases == {5: {5, 9, 7}}


def test_a_choice_unseen_in_its_first_frames_takes_the_verdict_seen_before_the_grasp():
    """The robot's own-side camera does not see the onion while the hand is at home (a
    body in between): the prediction of each Pick comes from the frames of the reach,
    before the grasp (an onion riding the belt keeps its side to the agent), not the
    detector's default."""
    import dataclasses

    from hrcdata.tasks.sorting.mdp import Prediction, decode_state
    from hrcdata.tasks.sorting.regions import REGION_RADIUS

    truths, frames = _oracle_episode(3)  # seed 3: the robot also picks onions it saw blemished
    home = np.asarray(REGIONS["robot"].home)

    def hidden_at_home(f):
        hand = f.hands["robot"]
        if hand is None or np.linalg.norm(hand - home) >= REGION_RADIUS:
            return f
        blind = tuple(dataclasses.replace(o, verdicts={"robot": None}) for o in f.onions["robot"])
        return SceneFrame(f.stamp_ns, f.hands, {**f.onions, "robot": blind})

    labels = label_frames([hidden_at_home(f) for f in frames])["robot"]
    picks = [(t, Prediction[a["state"]["prediction"]]) for t, a in enumerate(tr["agents"]["robot"] for tr in truths)
             if a["action"] == "Pick" and a["state"]["prediction"] in ("Bad", "Good") and labels[t].state >= 0]
    assert len(picks) >= 20 and any(p == Prediction.Bad for _, p in picks)
    agree = np.mean([decode_state(labels[t].state).prediction == p for t, p in picks])
    assert agree >= 0.9, agree


def test_an_inspection_reads_every_cameras_detections_at_the_hand(episode):
    """No track of the held onion shows its blemish (every onion reads unblemished in
    every view), but a camera's detection at the agent's hand does during the Inspect:
    the placement after it is of a bad onion. Without detections at the hand the same
    inspections read good."""
    import dataclasses

    from hrcdata.tasks.sorting.mdp import Prediction, decode_state

    truths, frames = episode
    blind = []
    for f, truth in zip(frames, truths):
        onions = {agent: tuple(dataclasses.replace(o, blemished=False, verdicts={agent: False}) for o in seen)
                  for agent, seen in f.onions.items()}
        at_hand = {}
        for agent, a in truth["agents"].items():
            focus = next((o for o in truth["objects"] if o["id"] == a.get("focus_onion")), None)
            if a["action"] == "Inspect" and focus is not None:
                at_hand[agent] = (bool(focus["blemished"]), False)   # one camera shows it, another not
        blind.append(dataclasses.replace(f, onions=onions, at_hand=at_hand))
    for agent in ("robot", "human"):
        placing_after = _bin_placements_after_inspection(truths, agent)
        assert len(placing_after) >= 5, agent
        for views, floor, ceiling in ((blind, 0.8, 1.0), ([dataclasses.replace(f, at_hand={}) for f in blind], 0, 0.2)):
            labels = label_frames(views)[agent]
            bad = np.mean([decode_state(labels[t].state).prediction == Prediction.Bad for t in placing_after
                           if labels[t].state >= 0])
            assert floor <= bad <= ceiling, (agent, bad)


def test_an_inspection_that_shows_no_blemish_reads_the_blemish_seen_on_the_belt(episode):
    """The cameras see each blemished onion's blemish while it rides the belt, and
    nothing in the hand (no detections at the hand, every view of a held onion reads
    unblemished): an inspection reads the onion's class, so the placements after the
    inspection of a bad onion are of a bad onion (`history_bad_share`). With the
    inspection's own frames alone (`history_bad_share=None`) they read good."""
    import dataclasses

    from hrcdata.labelers.sorting.rules import RuleLabelerConfig
    from hrcdata.labelers.sorting.truth import truth_onions
    from hrcdata.tasks.sorting.mdp import Prediction, decode_state

    truths, frames = episode
    views = []
    for f, truth in zip(frames, truths):
        onions = {}
        for agent, seen in f.onions.items():
            shown = [bool(o["blemished"]) and o["status"] == "on_belt" for o in truth_onions(truth["objects"])]
            assert len(shown) == len(seen)  # the oracle scene lists the truth's onions in order
            onions[agent] = tuple(dataclasses.replace(o, blemished=b, verdicts={agent: b}) for o, b in zip(seen, shown))
        views.append(dataclasses.replace(f, onions=onions, at_hand={}))
    for agent in ("robot", "human"):
        placing_after = _bin_placements_after_inspection(truths, agent)
        assert len(placing_after) >= 5, agent
        for config, floor, ceiling in ((RuleLabelerConfig(), 0.8, 1.0),
                                       (RuleLabelerConfig(history_bad_share=None), 0.0, 0.2)):
            labels = label_frames(views, config)[agent]
            bad = np.mean([decode_state(labels[t].state).prediction == Prediction.Bad for t in placing_after
                           if labels[t].state >= 0])
            assert floor <= bad <= ceiling, (agent, config.history_bad_share, bad)


def test_a_placement_holds_its_onion_until_the_hand_sets_it_down_unseen_or_not():
    """The glove hides the onion it carries back to the belt: a PlaceOnConveyor holds
    it (contends for the belt) until the hand's lowest point in its belt visit, and no
    longer after; a Pick holds its onion once the hand has left the belt."""
    from hrcdata.labelers.sorting.rules import _Track, lifted
    from hrcdata.tasks.sorting.mdp import Action

    z = [1.2, 1.15, 1.1, 1.05, 1.02, 1.0, 1.03, 1.08, 1.15, 1.2]   # down to the belt and up again
    over = np.array([False, False, False, True, True, True, True, False, False, False])
    n = len(z)
    track = _Track(hand=[np.array([0.0, 0.1, h]) for h in z], eef=np.zeros(n, int), held=np.full(n, -1),
                   speed=np.zeros(n), over_belt=over, at_home=np.zeros(n, bool), at_front=np.zeros(n, bool))
    place = [lifted(track, Action.PlaceOnConveyor, 0, t) for t in range(n)]
    assert place == [True] * 5 + [False] * 5  # set down at the lowest point, frame 5
    pick = [lifted(track, Action.Pick, 0, t) for t in range(n)]
    assert pick == [False] * 7 + [True] * 3
    assert not any(lifted(track, Action.Detect, 0, t) for t in range(n))
    track.held[6] = 4   # seen in the hand: held, whatever the action
    assert lifted(track, Action.PlaceOnConveyor, 0, 6) and lifted(track, Action.Detect, 0, 6)


@pytest.mark.parametrize("with_gripper", [True, False])
def test_the_onions_put_back_on_the_belt_are_followed_where_the_belt_carries_them(episode, with_gripper):
    """Against the cell's ground truth (the onions whose status is "returned_to_belt"):
    `returned_onions` leaves each onion a placement put back where the hand set it
    down and moves it on with the belt. The robot's placements are read from its
    gripper opening over the belt (a gripper from the true holding, as /joint_states
    would give it) or, without one, from the rule pass; the human's from the rule pass."""
    from hrcdata.labelers.sorting.rules import returned_onions, rule_passes
    from hrcdata.labelers.sorting.reach import RETURNED_RADIUS_M
    from hrcdata.tasks.sorting.regions import BELT_X

    truths, _ = episode
    stamps = [int(round(k * 1e8)) for k in range(len(truths))]
    eyes = {agent: np.asarray(REGIONS[agent].eye) for agent in REGIONS}
    gripping = np.array([int(any(o.get("status") == "held_by_robot" for o in t["objects"])) for t in truths])
    frames = from_groundtruth([t["agents"] for t in truths], [t["objects"] for t in truths], stamps, eyes,
                              gripping=gripping if with_gripper else None)
    followed = returned_onions(frames, rule_passes(frames))
    found = truth = right = made = 0
    for t, entry in enumerate(truths):
        back = np.array([o["position"] for o in entry["objects"] if o.get("status") == "returned_to_belt"
                         and o["position"][0] <= BELT_X[1] and o["position"][2] > 0.7]).reshape(-1, 3)
        for p in back:
            truth += 1
            found += bool(len(followed[t])) and np.linalg.norm(followed[t][:, :2] - p[:2], axis=1).min() <= RETURNED_RADIUS_M
        for q in followed[t]:
            made += 1
            right += bool(len(back)) and np.linalg.norm(back[:, :2] - q[:2], axis=1).min() <= RETURNED_RADIUS_M
    assert truth >= 300, truth  # onions ride the belt back for many frames in a 90 s episode
    assert found / truth >= 0.95 and right / made >= 0.85, (found, truth, right, made)


def test_an_onion_put_back_on_the_belt_is_no_onion_in_reach():
    from hrcdata.labelers.sorting.truth import truth_onion_points
    from hrcdata.labelers.sorting.reach import RETURNED_RADIUS_M, onions_in_reach

    inside = np.array([[0.0, -0.05, 0.82]])                      # in the robot's half and pick window
    assert list(onions_in_reach([inside, None], "robot")) == [1, -1]
    near = [inside + [RETURNED_RADIUS_M / 2, 0.0, 0.0]]
    assert list(onions_in_reach([inside], "robot", excluded=near)) == [0]
    far = [inside + [3 * RETURNED_RADIUS_M, 0.0, 0.0]]
    assert list(onions_in_reach([inside], "robot", excluded=far)) == [1]
    assert list(onions_in_reach([np.vstack([inside, inside + [0.1, 0.0, 0.0]])], "robot", excluded=near)) == [1]
    objects = [{"class": "onion", "position": [0.0, -0.05, 0.82], "status": "on_belt"},
               {"class": "onion", "position": [0.1, -0.05, 0.82], "status": "returned_to_belt"}]
    assert len(truth_onion_points(objects)) == 2 and truth_onion_points(objects, returned=False).tolist() == [
        [0.0, -0.05, 0.82]]


def _hand_track(hands, stamps):
    """The rule pass's per-frame features of a robot hand alone (`rules._features`)."""
    from hrcdata.labelers.sorting.rules import RuleLabelerConfig, _features

    frames = [SceneFrame(stamp, {"robot": None if h is None else np.asarray(h, float)}) for h, stamp in zip(hands, stamps)]
    return _features(frames, "robot", REGIONS["robot"], RuleLabelerConfig())


def test_a_hand_held_still_in_mid_air_is_found_and_one_at_its_poses_or_passing_through_is_not():
    from dataclasses import replace

    from hrcdata.labelers.sorting.rules import held_still

    home, front = REGIONS["robot"].home, REGIONS["robot"].in_front
    assert home == (0.0, -0.36, 1.1) and front == (0.05, -0.4, 1.28)
    path = ([(0.0, -0.36 + 0.02 * k, 1.1) for k in range(10)]        # leaves home, 0.2 m/s
            + [(0.0, -0.18, 1.1)] * 8                                  # held still 0.8 s in mid-air
            + [(0.0, -0.18 + 0.02 * k, 1.1) for k in range(1, 6)]
            + [(0.0, -0.08, 1.1)] * 3                                  # still 0.3 s: a release, not a wait
            + [(0.0, -0.08 - 0.04 * k, 1.1) for k in range(1, 8)]
            + [home] * 20 + [front] * 10)                              # at rest at its poses
    stamps = [k * 10**8 for k in range(len(path))]
    hands = [np.asarray(p) for p in path]
    track = _hand_track(hands, stamps)
    assert held_still(track, stamps) == [(10, 17)]
    no_home = replace(track, at_home=np.zeros(len(path), bool))
    assert held_still(no_home, stamps) == [(10, 17), (33, 52)]  # home is no pose then: 2 s there
    assert held_still(track, stamps, min_s=1.0) == []
    hands[14] = None   # not known: the stretch breaks there
    assert held_still(_hand_track(hands, stamps), stamps) == []
