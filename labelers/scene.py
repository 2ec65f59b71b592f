"""What the labelers see of the work cell, frame by frame, in the world frame.

`SceneFrame`: each agent's hand position (None when it is not seen) and, per agent,
the onions the camera facing that agent sees (thesis 6.2.2: each agent's state-action
pairs come from the camera facing it), with a track id and the detector's verdict
(blemished or not), whether the robot's gripper is closed, and where every camera
localised an onion (`onion_points`: what `reach_frames` reads). Perception makes these
from its tracks, /tf and /joint_states (the robot's hand from its own /tf, the human's
from the glove track); `from_groundtruth` makes the same from the
simulator's /groundtruth: an oracle perception, for evaluating a labeler on its own
(it is never used to produce a dataset's labels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrcdata.geometry import quat_to_matrix
from hrcdata.tasks.sorting.spec import ReachWindow


@dataclass(frozen=True)
class SeenOnion:
    track: int
    blemished: bool | None       # the detector's class; None: not known in this frame
    position: np.ndarray         # world frame, metres
    # Each agent's verdict on the onion in this frame: what the camera on the agent's own
    # side shows of it (perception's `verdict_cameras`), None where that camera does not
    # see it; an agent without an entry reads `blemished`.
    verdicts: dict = field(default_factory=dict)

    def verdict_for(self, agent: str) -> bool | None:
        return self.verdicts.get(agent, self.blemished)

    def views(self, agent: str) -> tuple[bool, ...]:
        """Every class the cameras gave the onion in this frame: the facing camera's and
        the agent's own side's (an onion turned in front of an agent's face shows its
        blemish to one camera or the other)."""
        seen = (self.blemished, self.verdicts[agent]) if agent in self.verdicts else (self.blemished,)
        return tuple(v for v in seen if v is not None)


@dataclass(frozen=True)
class SceneFrame:
    stamp_ns: int
    hands: dict[str, np.ndarray | None]
    onions: dict[str, tuple[SeenOnion, ...]] = field(default_factory=dict)  # agent -> what its camera sees
    # agent -> whether its gripper is closed (the robot's /joint_states,
    # `perception.proprioception`); an agent without an entry: not known
    gripping: dict[str, bool] = field(default_factory=dict)
    # agent -> the class (blemished or not) every camera gives the onion detections at the
    # agent's hand in this frame (within perception's `hand_radius_m`): what an onion in
    # the hand shows, whichever camera tracks it (empty: none seen there, or not made)
    at_hand: dict[str, tuple[bool, ...]] = field(default_factory=dict)
    # [n, 3] every camera's localised onion detections in this frame (world frame; one
    # onion seen by two cameras is two points), None: not made
    onion_points: np.ndarray | None = None

    def onions_for(self, agent: str) -> tuple[SeenOnion, ...]:
        return self.onions.get(agent, ())


def blemish_faces(orientation_xyzw, blemish_direction, eye, threshold: float = 0.3) -> bool:
    """Whether a blemish on the side `blemish_direction` (onion frame) faces `eye`
    (the cell's own rule for what an agent sees when it looks)."""
    if blemish_direction is None:
        return False
    d = quat_to_matrix(np.asarray(orientation_xyzw, dtype=float)) @ np.asarray(blemish_direction, dtype=float)
    return bool(d @ eye > threshold)


def truth_onions(objects: list[dict]) -> list[dict]:
    """The onions among a /groundtruth/objects entry's objects."""
    return [o for o in objects if o.get("class", "onion") == "onion"]


def truth_onion_points(objects: list[dict], returned: bool = True) -> np.ndarray:
    """[n, 3] where the onions of a /groundtruth/objects entry are (world frame);
    `returned=False` leaves out those put back on the belt (status "returned_to_belt":
    the cell lets no hand take them again)."""
    return np.array([o["position"] for o in truth_onions(objects)
                     if returned or o.get("status") != "returned_to_belt"], dtype=float).reshape(-1, 3)


def from_groundtruth(agents_truth: list[dict], objects_truth: list[list[dict]], stamps: list[int],
                     eyes: dict[str, np.ndarray] | None = None, gripping=None) -> list[SceneFrame]:
    """Oracle scene frames: true hand positions and onion poses; for each agent an onion
    reads blemished when its blemish faces that agent's viewpoint (`eyes`: agent ->
    where it looks from; None: the true class); `gripping`: [len(stamps)] the robot's
    gripper, 1 closed, 0 open, -1 not known (`proprioception.robot_gripping`), or None."""
    frames = []
    ids: dict[str, int] = {}
    for k, (stamp, agents, objects) in enumerate(zip(stamps, agents_truth, objects_truth)):
        hands = {name: np.asarray(a["hand_position"], dtype=float) for name, a in agents.items()}
        seen = []
        for o in truth_onions(objects):
            position = np.asarray(o["position"], dtype=float)
            track = ids.setdefault(o["id"], len(ids))
            verdicts = {}
            for agent, eye in (eyes or {}).items():
                to_eye = eye - position
                verdicts[agent] = bool(o["blemished"]) and blemish_faces(
                    o["orientation_xyzw"], o["blemish_direction"], to_eye / np.linalg.norm(to_eye))
            seen.append(SeenOnion(track, bool(o["blemished"]), position, verdicts))
        frames.append(SceneFrame(int(stamp), hands, {agent: tuple(seen) for agent in hands},
                                 gripping_entry(gripping, k), onion_points=truth_onion_points(objects)))
    return frames


def cell_reach(agent: str, rig=None) -> ReachWindow:
    """`agent`'s reach window: the rig's belt speed and motion timing (its
    task_parameters, `SortingParameters`), the sorting cell's defaults without a rig."""
    from hrcdata.tasks.sorting.spec import SortingParameters

    params = SortingParameters(**rig.task_parameters) if rig is not None else SortingParameters()
    return params.reach(agent)


# How far (on the belt, metres) a localised onion may lie from where an onion put back
# on the belt is and still be taken for it (`onions_in_reach`'s `excluded`).
RETURNED_RADIUS_M = 0.06


def reach_frames(frames, agent: str, window: ReachWindow | None = None, excluded=None) -> np.ndarray:
    """[len(frames)] 1 where some camera localised an onion in `agent`'s reach
    (`regions.in_reach`, `window` or the cell's `cell_reach`), 0 where none, -1 in
    frames without `onion_points`; `excluded`: per frame, where the onions no agent
    may choose are ([k, 3] or None; `rules.returned_onions`)."""
    return onions_in_reach([f.onion_points for f in frames], agent, window, excluded)


def onions_in_reach(points_per_frame, agent: str, window: ReachWindow | None = None, excluded=None) -> np.ndarray:
    """`reach_frames` of onion positions ([n, 3] per frame, None: not known). A point
    within RETURNED_RADIUS_M on the belt (x, y) of one of the frame's `excluded` is
    that onion, and does not count: an onion put back on the belt after its inspection
    is sorted, and the cell lets no hand take it again, however long it rides in reach."""
    from hrcdata.tasks.sorting.regions import REGIONS, in_reach

    window = window or cell_reach(agent)
    regions = REGIONS[agent]
    out = np.full(len(points_per_frame), -1, np.int64)
    for t, points in enumerate(points_per_frame):
        if points is None:
            continue
        points = np.asarray(points, float).reshape(-1, 3)
        gone = None if excluded is None else excluded[t]
        if gone is not None and len(gone) and len(points):
            d = np.linalg.norm(points[:, None, :2] - np.asarray(gone, float)[None, :, :2], axis=2)
            points = points[d.min(axis=1) > RETURNED_RADIUS_M]
        out[t] = int(any(in_reach(p, regions, window.belt_speed_m_s, window.reach_s) for p in points))
    return out


def scene_gripping(frames) -> dict[str, np.ndarray]:
    """agent -> [len(frames)] its gripper in each scene frame (1 closed, 0 open, -1 not
    known), for the agents with a gripper in some frame."""
    agents = sorted({agent for f in frames for agent in f.gripping})
    return {agent: np.array([int(f.gripping[agent]) if agent in f.gripping else -1 for f in frames], np.int64)
            for agent in agents}


def gripping_entry(gripping, k: int, agent: str = "robot") -> dict[str, bool]:
    """A scene frame's `gripping` from `agent`'s per-frame gripper state (or None)."""
    if gripping is None or gripping[k] < 0:
        return {}
    return {agent: bool(gripping[k])}


class OraclePerception:
    """Scene frames from a recording's /groundtruth (see `from_groundtruth`): the
    perception a labeler would have if detection, tracking and localisation were
    perfect. For evaluating labelers and the extraction on their own only."""

    name = "oracle"

    def __init__(self, eyes: dict[str, np.ndarray] | None = None):
        from hrcdata.tasks.sorting.regions import REGIONS
        self.eyes = eyes if eyes is not None else {agent: np.asarray(r.eye) for agent, r in REGIONS.items()}

    def scene_frames(self, recording, rig=None, on_synced=None) -> list[SceneFrame]:
        """`on_synced` is not called: the oracle reads no camera frame."""
        from hrcdata.errors import BadInputError
        from hrcdata.perception.proprioception import robot_gripping

        keys = recording.groundtruth_keys()
        if "agents" not in keys or "objects" not in keys:
            raise BadInputError(f"{recording.path}: oracle perception needs /groundtruth/agents and /objects")
        agents, objects = {}, {}
        for message in recording.groundtruth(["agents", "objects"]):
            (agents if message.key == "agents" else objects)[message.stamp_ns] = message.data
        stamps = sorted(set(agents) & set(objects))
        return from_groundtruth([agents[s] for s in stamps], [objects[s] for s in stamps], stamps, self.eyes,
                                robot_gripping(recording, stamps))
