"""The sorting cell's scene from its /groundtruth: the perception a labeler would have
if detection, tracking and localisation were perfect (`OraclePerception`, for
evaluating labelers and the extraction on their own), and the truth's onions."""

from __future__ import annotations

import numpy as np

from hrcdata.geometry import quat_to_matrix
from hrcdata.labelers.scene import SceneFrame, SeenOnion, gripping_entry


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


class OraclePerception:
    """Scene frames from a recording's /groundtruth (see `from_groundtruth`): the
    perception a labeler would have if detection, tracking and localisation were
    perfect. For evaluating labelers and the extraction on their own only."""

    name = "oracle"

    def __init__(self, eyes: dict[str, np.ndarray] | None = None):
        from hrcdata.labelers.sorting.task import TASK
        self.eyes = eyes if eyes is not None else {agent: np.asarray(r.eye) for agent, r in TASK.regions.items()}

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
