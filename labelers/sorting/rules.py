"""A rule-based state-action labeler from 3D tracks: where each hand is against the
belt, the inspection pose and the bins, and which onion it holds.

The baseline and fallback beside the learned labeler. Per agent, in four passes over
its `SceneFrame`s (world frame):

1. Regions and holding: the end-effector location is `regions.eef_region` of the hand
   (the rule the simulator's ground truth uses: the last named region the hand was
   in); the hand holds the nearest onion within `hold_radius_m` once it is out of the
   belt region (at the belt, reaching for an onion and holding one look alike: holding
   is decided when the hand leaves).
2. Events: a grasp where holding starts, a release where it stops, at the belt, at the
   bin or elsewhere.
3. Actions, with hindsight as an annotator labels a video: from the moment the hand
   starts to move off home towards a grasp until it is home again holding, Pick; if
   the hand then visits the inspection pose before it lets go, Inspect until it moves
   off that pose; from there (or from home) to the release, PlaceOnConveyor or
   PlaceInBin by where it lets go; every other frame Detect. A static hand at home
   looks the same in Detect and Noop; the rule resolves it by the protocol: the robot
   yields (Noop) while its hand is still and the human contends for the belt, the
   human never yields, and a still hand otherwise is looking (Detect).
4. States: the onion is the held one (in front / at home with the hand, on the
   conveyor in transit) or, from a Pick's start until its grasp, the one it grasps
   (on the conveyor); the prediction is the detector's verdict on that onion (its
   share of blemished votes over the first frames of the focus, or, where the onion
   was not seen then, over every frame of the focus before the grasp; after an
   inspection the share over the Inspect's frames of every camera's detections at the
   hand, `SceneFrame.at_hand`, or where none are made, of every camera's view of the
   held onion at the inspection pose, `SeenOnion.views`; an inspection that shows no
   blemish is still Bad when `history_bad_share` of every view of the onion on the
   belt before the grasp showed one: an inspection reads the onion's class, and the
   cameras often miss a blemish turned in the hand); the interaction
   flag is set where both agents contend for the belt (`protocol.contends`; a Pick's
   onion counts as lifted once the hand has been over the belt and left it, and a
   PlaceOnConveyor's as held until the hand sets it down, seen in the hand or not:
   `lifted`).
A frame where the hand is not seen is unknown (-1), so the steps it falls in come out
occluded rather than guessed (`labelers.steps.collapse`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from hrcdata.labelers.scene import SceneFrame
from hrcdata.labelers.steps import UNKNOWN, FrameLabel
from hrcdata.labelers.sorting.task import mdp, protocol, regions as task_regions

Action, Eef, LocalState, Onion, Prediction = mdp.Action, mdp.Eef, mdp.LocalState, mdp.Onion, mdp.Prediction
REGION_RADIUS, REGIONS, AgentRegions = task_regions.REGION_RADIUS, task_regions.REGIONS, task_regions.AgentRegions
eef_region, over_belt = task_regions.eef_region, task_regions.over_belt


HOLD_STILL_S = 0.5  # a hand still this long away from its poses is held still (`held_still`)


@dataclass(frozen=True)
class RuleLabelerConfig:
    hold_radius_m: float = 0.10      # hand-to-onion-centre distance of a held onion
    still_speed_m_s: float = 0.03    # a hand slower than this is still
    choice_bad_share: float = 0.3    # share of the first frames of a focus that must show a blemish
    inspect_bad_share: float = 0.1   # share of the inspection's frames (turning the onion shows its blemish briefly)
    # share of every view of the onion on the belt, from the agent's last placement to the
    # grasp, that makes an inspection Bad though the inspection itself showed no blemish
    # (an inspection reads the onion's class, and a blemish one camera saw on the belt is
    # the onion's); None: the inspection's frames alone
    history_bad_share: float | None = 0.3


@dataclass
class _Track:
    """One agent's per-frame features (pass 1)."""

    hand: list
    eef: np.ndarray        # the last named region (sticky)
    held: np.ndarray       # onion track id, -1 none
    speed: np.ndarray
    over_belt: np.ndarray
    at_home: np.ndarray    # within REGION_RADIUS of home now (not sticky)
    at_front: np.ndarray   # within REGION_RADIUS of the inspection pose now
    aliases: dict = field(default_factory=dict)  # held onion id -> the track ids it went by


def _features(frames: Sequence[SceneFrame], agent: str, regions: AgentRegions, cfg: RuleLabelerConfig) -> _Track:
    n = len(frames)
    eef = np.full(n, UNKNOWN)
    held = np.full(n, -1)
    speed = np.zeros(n)
    belt = np.zeros(n, dtype=bool)
    at_home, at_front = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    hands = [f.hands.get(agent) for f in frames]
    previous_eef, previous_held = int(Eef.AtHome), -1
    for t, (frame, hand) in enumerate(zip(frames, hands)):
        if hand is None:
            continue
        previous_eef = eef[t] = eef_region(hand, regions, previous_eef)
        belt[t] = over_belt(hand, regions)
        at_home[t] = np.linalg.norm(hand - regions.home) < REGION_RADIUS
        at_front[t] = np.linalg.norm(hand - regions.in_front) < REGION_RADIUS
        if belt[t]:
            held[t] = previous_held  # decided when the hand leaves the belt
        else:
            near = [(float(np.linalg.norm(o.position - hand)), o.track) for o in frame.onions_for(agent)]
            near = [d for d in near if d[0] < cfg.hold_radius_m]
            held[t] = min(near)[1] if near else -1
        previous_held = held[t]
        if t > 0 and hands[t - 1] is not None:
            dt = max((frame.stamp_ns - frames[t - 1].stamp_ns) * 1e-9, 1e-6)
            speed[t] = float(np.linalg.norm(hand - hands[t - 1])) / dt
    aliases = _continue_held_onion(held)
    for first, after, _ in _holding_intervals(held):  # an onion falling past the hand is not held
        if after - first < 2:
            held[first:after] = -1
    return _Track(hands, eef, held, speed, belt, at_home, at_front, aliases)


def _continue_held_onion(held: np.ndarray) -> dict[int, set[int]]:
    """A hand that holds an onion in one frame and another track in the next, without
    letting go in between, holds the same onion under a new track id (a tracker's
    fragment: an onion turned in a hand changes its look): `held` is rewritten in place
    to the first id; returns first id -> every track id it went by."""
    canon: dict[int, int] = {}
    aliases: dict[int, set[int]] = {}
    for t in range(len(held)):
        if held[t] < 0:
            continue
        held[t] = canon.get(int(held[t]), int(held[t]))
        if t and held[t - 1] >= 0 and held[t] != held[t - 1]:
            canon[int(held[t])] = int(held[t - 1])
            aliases.setdefault(int(held[t - 1]), {int(held[t - 1])}).add(int(held[t]))
            held[t] = held[t - 1]
    return aliases


def _departure(track: _Track, leaving: int, earliest: int, cfg: RuleLabelerConfig) -> int:
    """The frame the hand started to move before it left a pose at `leaving`: back
    from there to the last still frame (a primitive starts from rest)."""
    t = leaving
    while t > earliest and track.speed[t] > cfg.still_speed_m_s:
        t -= 1
    return t + 1 if t < leaving else t


def _arrival(track: _Track, start: int, end: int, inside: np.ndarray) -> int:
    """The frame the hand comes to rest at a pose: its slowest frame in the first visit
    of `inside` within [start, end) (a primitive ends at rest); end if none."""
    visit = [t for t in range(start, end) if inside[t]]
    if not visit:
        return end
    first = visit[0]
    last = first
    while last + 1 < end and inside[last + 1]:
        last += 1
    return first + int(np.argmin(track.speed[first:last + 1]))


# Frames at the start of an agent's focus on an onion whose verdicts make its prediction.
_CHOICE_FRAMES = 3
# Frames a placement lasts after the onion leaves the hand (the release itself).
_RELEASE_FRAMES = 2


def _release(track: _Track, start: int, after: int) -> tuple[int, int]:
    """(first frame after the placement, which placement) for an onion let go before
    frame `after`. In the bin the onion drops from the hand (`after` is the release);
    on the belt the hand sets it down at its lowest point in its last belt visit (the
    hand then lifts while holding still reads true: see pass 1)."""
    # The region the hand is in as the onion leaves it (that frame or the one before).
    where = track.eef[after] if after < len(track.eef) and track.eef[after] in (Eef.InBin, Eef.OnConveyor) \
        else track.eef[after - 1]
    if where == Eef.InBin:
        return after, int(Action.PlaceInBin)
    if where != Eef.OnConveyor:
        return after, UNKNOWN
    visit = after - 1
    while visit - 1 >= start and track.over_belt[visit - 1]:
        visit -= 1
    heights = [track.hand[t][2] for t in range(visit, after)]
    lowest = visit + int(np.argmin(heights)) if heights else after - 1
    return min(after, lowest + _RELEASE_FRAMES + 1), int(Action.PlaceOnConveyor)


def _holding_intervals(held: np.ndarray) -> list[tuple[int, int, int]]:
    """(first held frame, first frame after, onion) of each stretch holding one onion."""
    out, t, n = [], 0, len(held)
    while t < n:
        if held[t] < 0:
            t += 1
            continue
        onion, first = held[t], t
        while t < n and held[t] == onion:
            t += 1
        out.append((first, t, int(onion)))
    return out


def _verdict(frames: Sequence[SceneFrame], onion: int, span: range, bad_share: float, agent: str,
             every_view: bool = False, aliases: dict | None = None) -> int:
    """The verdict on `onion` over `span`: its share of blemished votes against `bad_share`;
    each frame votes with the agent's own verdict (`SeenOnion.verdict_for`), or with
    every camera's class (`every_view`, an inspection); `aliases`: the onion's other
    track ids (`_continue_held_onion`)."""
    aliases = aliases or {}
    ids = aliases.get(onion, {onion})
    seen = [v for t in span for o in frames[t].onions_for(agent) if o.track in ids
            for v in (o.views(agent) if every_view else (o.verdict_for(agent),))]
    return share_verdict([v for v in seen if v is not None], bad_share)


def _at_hand_verdict(frames: Sequence[SceneFrame], span: range, bad_share: float, agent: str) -> int:
    """The verdict of every camera's onion detections at the agent's hand over `span`
    (`SceneFrame.at_hand`); Unknown where no camera saw an onion there."""
    return share_verdict([v for t in span for v in frames[t].at_hand.get(agent, ())], bad_share)


def share_verdict(votes: list, bad_share: float) -> int:
    """Bad where at least `bad_share` of the votes show a blemish, Good below, Unknown
    without votes (`perception.robot_senses.blemish_verdict`, as the robot reads it)."""
    from hrcdata.perception.robot_senses import blemish_verdict

    bad = blemish_verdict(votes, bad_share)
    return int(Prediction.Unknown if bad is None else Prediction.Bad if bad else Prediction.Good)


def _label_agent(frames: Sequence[SceneFrame], agent: str, regions: AgentRegions, cfg: RuleLabelerConfig,
                 other_contends: np.ndarray | None) -> tuple[np.ndarray, list[LocalState | None], _Track]:
    n = len(frames)
    track = _features(frames, agent, regions, cfg)
    action = np.full(n, int(Action.Detect))
    onion_of = np.full(n, -1)     # the onion in focus
    prediction = np.full(n, int(Prediction.Unknown))
    cursor = 0
    for first, after, onion in _holding_intervals(track.held):
        # Pick: from the hand's departure from home (its last visit before the grasp)
        # until it is at rest at home again.
        home = [t for t in range(cursor, first) if track.at_home[t]]
        start = _departure(track, home[-1], cursor, cfg) if home else cursor
        focus_from = start
        if other_contends is not None:  # the robot, still at home, waiting for the human: Noop with its onion chosen
            t = start - 1
            while t >= cursor and track.at_home[t] and track.speed[t] <= cfg.still_speed_m_s and other_contends[t]:
                action[t] = Action.Noop
                focus_from = t
                t -= 1
        back = _arrival(track, first, after, track.at_home)
        action[start:back] = Action.Pick
        onion_of[focus_from:after] = onion
        # What the agent saw when it chose the onion: the first frames of its focus.
        chosen = range(focus_from, min(first, focus_from + _CHOICE_FRAMES)) if focus_from < first else range(first, back)
        choice = _verdict(frames, onion, chosen, cfg.choice_bad_share, agent, aliases=track.aliases)
        if choice == Prediction.Unknown and focus_from < first:
            # Not seen then (the other agent's body, or the own-side camera's view of it, in
            # between): an onion riding the belt keeps its side to the agent until the grasp.
            choice = _verdict(frames, onion, range(focus_from, first), cfg.choice_bad_share, agent,
                              aliases=track.aliases)
        prediction[focus_from:after] = choice
        place_from = back
        front = [t for t in range(back, after) if track.at_front[t]]
        if front:
            last = front[0]
            while last + 1 < after and track.at_front[last + 1]:
                last += 1
            leave = _departure(track, last, front[0], cfg)
            action[back:leave] = Action.Inspect
            # Every camera's detections at the hand through the whole Inspect, where there are
            # any: the onion turned in the hand fragments and changes tracks, its place does not.
            after_inspection = _at_hand_verdict(frames, range(back, leave), cfg.inspect_bad_share, agent)
            if after_inspection == Prediction.Unknown:
                after_inspection = _verdict(frames, onion, range(front[0], last + 1), cfg.inspect_bad_share, agent,
                                            every_view=True, aliases=track.aliases)
            if cfg.history_bad_share is not None and after_inspection != Prediction.Bad and _verdict(
                    frames, onion, range(cursor, first), cfg.history_bad_share, agent, every_view=True,
                    aliases=track.aliases) == Prediction.Bad:
                after_inspection = int(Prediction.Bad)
            if after_inspection != Prediction.Unknown:
                prediction[leave:after] = after_inspection
            place_from = leave
        if after < n:  # let go: where decides which placement it was
            end, released = _release(track, place_from, after)
            action[place_from:end] = released
            onion_of[end:after] = -1
        cursor = after
    held = track.held >= 0
    states: list[LocalState | None] = []
    for t in range(n):
        if track.hand[t] is None:
            states.append(None)
            action[t] = UNKNOWN
            continue
        has_focus = onion_of[t] >= 0
        state = protocol.observed_state(has_focus, bool(held[t]), int(track.eef[t]),
                                        int(prediction[t]) if has_focus else int(Prediction.Unknown))
        if has_focus and not held[t]:
            state = LocalState(int(Onion.OnConveyor), state.eef, state.prediction, 0)
        states.append(state)
    if other_contends is not None:  # the robot yields: still, contending itself, while the other contends
        still = track.speed <= cfg.still_speed_m_s
        # Contending by the action under way (an Inspect never does), or by the state between actions.
        own = np.array([s is not None and protocol.contends(None if action[t] in (UNKNOWN, Action.Detect, Action.Noop)
                                                            else int(action[t]), s, bool(held[t]), bool(track.over_belt[t]))
                        for t, s in enumerate(states)])
        action[still & own & other_contends & (action != UNKNOWN)] = Action.Noop
    return action, states, track


def lifted(track: _Track, action: int | None, since: int, t: int) -> bool:
    """Whether the agent holds its onion at frame `t` of an action started at `since`
    (what `protocol.contends` asks): seen held, or the hand of a Pick has been over the
    belt and left it, or the hand of a PlaceOnConveyor has not yet set it down (the
    lowest point of its first belt visit, `_set_down`). An onion in a hand is often not
    seen at all: the glove hides it."""
    if track.held[t] >= 0:
        return True
    if action == Action.Pick:
        return bool(track.over_belt[since:t].any()) and not track.over_belt[t]
    if action == Action.PlaceOnConveyor:
        down = _set_down(track, since)
        return down is None or t < down
    return False


def _set_down(track: _Track, since: int) -> int | None:
    """The frame a placement started at `since` sets its onion on the belt: the hand's
    lowest point in its first visit to the belt from then (hindsight), None before any."""
    belt = np.flatnonzero(track.over_belt[since:])
    if not len(belt):
        return None
    first = last = since + int(belt[0])
    while last + 1 < len(track.over_belt) and track.over_belt[last + 1]:
        last += 1
    heights = [(track.hand[u][2], u) for u in range(first, last + 1) if track.hand[u] is not None]
    return min(heights)[1] if heights else first


def held_still(track: _Track, stamps_ns, cfg: RuleLabelerConfig = RuleLabelerConfig(),
               min_s: float = HOLD_STILL_S) -> list[tuple[int, int]]:
    """(first, last) frame of each stretch where the hand of a rule pass's `track` is
    still (slower than `still_speed_m_s` since the frame before, both seen), away from
    home and the inspection pose, for `min_s` or longer. No motion of the cell's
    actions stops in mid-air that long (a release at the belt takes 0.3 s); a robot
    that yields to the human part-way through a pick or a placement does, and waits
    there (`decoding.split_waits`)."""
    n = len(track.hand)
    seen = np.array([h is not None for h in track.hand])
    still = seen & np.r_[False, seen[:-1]] & (track.speed <= cfg.still_speed_m_s) & ~track.at_home & ~track.at_front
    out, t = [], 0
    while t < n:
        if not still[t]:
            t += 1
            continue
        first = t
        while t + 1 < n and still[t + 1]:
            t += 1
        if (int(stamps_ns[t]) - int(stamps_ns[first - 1])) * 1e-9 >= min_s:
            out.append((first, t))
        t += 1
    return out


def returned_onions(frames: Sequence[SceneFrame], passes: dict[str, "RulePass"], gripping: dict | None = None,
                    belt_speed_m_s: float | None = None) -> list[np.ndarray]:
    """Per frame, [k, 3] where the onions the agents have put back on the belt are
    (world frame). Each is left where the hand set it down, and the belt carries it on
    along +x at `belt_speed_m_s` (None: the cell's) until it runs off the belt's end.
    Where it was set down: for an agent with a gripper (`gripping`, agent -> its
    gripper per frame, None: `scene.scene_gripping(frames)`, the robot's
    /joint_states), where the gripper opens over the belt; for another, where
    the hand of the rule pass's PlaceOnConveyor is lowest on its belt visit
    (`_set_down`). The cell lets no hand take such an onion again, so it is no onion
    an agent at rest could be waiting on (`reach.reach_frames`'s `excluded`)."""
    from hrcdata.labelers.scene import scene_gripping
    from hrcdata.labelers.sorting.reach import cell_reach
    BELT_X = task_regions.BELT_X

    speed = cell_reach("robot").belt_speed_m_s if belt_speed_m_s is None else belt_speed_m_s
    stamps = np.array([f.stamp_ns for f in frames], np.int64)
    gripping = scene_gripping(frames) if gripping is None else gripping
    out: list[list] = [[] for _ in frames]
    for agent, p in passes.items():
        track = p.track
        if agent in gripping:
            grip, downs, closed = gripping[agent], [], False
            for t in range(len(frames)):
                if grip[t] < 0:
                    continue
                if closed and grip[t] == 0 and track.over_belt[t]:
                    downs.append(t)
                closed = grip[t] == 1
        else:
            placing = p.action == Action.PlaceOnConveyor
            downs = [_set_down(track, int(since)) for since in np.flatnonzero(placing & ~np.r_[False, placing[:-1]])]
        for down in downs:
            if down is None or track.hand[down] is None:
                continue
            at = np.asarray(track.hand[down], float)
            for t in range(down, len(frames)):
                x = at[0] + speed * (stamps[t] - stamps[down]) * 1e-9
                if x > BELT_X[1]:
                    break
                out[t].append((x, at[1], at[2]))
    return [np.array(v, float).reshape(-1, 3) for v in out]


def contention(action: np.ndarray, states: list, track: _Track) -> np.ndarray:
    out = np.zeros(len(action), dtype=bool)
    since = 0
    for t, (a, s) in enumerate(zip(action, states)):
        if t and a != action[t - 1]:
            since = t
        if s is not None:
            a = None if a < 0 else int(a)
            out[t] = protocol.contends(a, s, lifted(track, a, since, t), bool(track.over_belt[t]))
    return out


@dataclass
class RulePass:
    """One agent's rule labels per frame, and what other labelers borrow from them: the
    hand's visibility, holding and belt contact, and the prediction of its onion."""

    action: np.ndarray
    states: list          # LocalState per frame (interaction 0), None where the hand is unseen
    track: _Track

    @property
    def visible(self) -> np.ndarray:
        return np.array([s is not None for s in self.states])

    @property
    def held(self) -> np.ndarray:
        return self.track.held >= 0


def rule_passes(frames: Sequence[SceneFrame], config: RuleLabelerConfig = RuleLabelerConfig(),
                regions: dict[str, AgentRegions] = REGIONS) -> dict[str, RulePass]:
    human = RulePass(*_label_agent(frames, "human", regions["human"], config, None))
    human_contends = contention(human.action, human.states, human.track)
    robot = RulePass(*_label_agent(frames, "robot", regions["robot"], config, human_contends))
    return {"robot": robot, "human": human}


def interaction_flags(actions: dict[str, np.ndarray], states: dict[str, list], passes: dict[str, RulePass]) -> np.ndarray:
    """Both agents contend for the belt (`protocol.contends`), frame by frame."""
    flags = None
    for agent in ("robot", "human"):
        c = contention(actions[agent], states[agent], passes[agent].track)
        flags = c if flags is None else flags & c
    return flags


def label_frames(frames: Sequence[SceneFrame], config: RuleLabelerConfig = RuleLabelerConfig(),
                 regions: dict[str, AgentRegions] = REGIONS) -> dict[str, list[FrameLabel]]:
    """Per agent ("human", "robot") one FrameLabel per SceneFrame (module docstring)."""
    passes = rule_passes(frames, config, regions)
    flag = interaction_flags({a: p.action for a, p in passes.items()}, {a: p.states for a, p in passes.items()}, passes)
    out = {}
    for agent, p in passes.items():
        action, states = p.action, p.states
        labels = []
        for t, (frame, a, s) in enumerate(zip(frames, action, states)):
            if s is None:
                labels.append(FrameLabel(frame.stamp_ns, UNKNOWN, UNKNOWN, 0.0))
            else:
                labels.append(FrameLabel(frame.stamp_ns, s.with_interaction(int(flag[t])).index, int(a), 1.0))
        out[agent] = labels
    return out


class RuleLabeler:
    """The rule-based labeler as `hrcdata extract` runs it (`extraction.Labeler`)."""

    name = "rules"

    def label(self, recording, scene, rig=None, frames=None):
        return label_frames(scene)
