"""What a labeler reads of one synchronised frame (`SceneFrame`), whatever the task.

Each agent's hand (None: occluded), the objects the camera facing each agent sees
(`SeenOnion`: track id, class, position, each agent's verdict), the classes every camera
gives the objects at each hand (`at_hand`), every camera's localised objects
(`onion_points`) and the robot's gripper (`gripping`). `labelers.tracked_scene` makes
these from perception's tracks and the rig; a task's labelling package (`labelers.
sorting.truth`) makes them from a recording's /groundtruth for evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
