"""Scene frames from perception's tracks: what `hrcdata extract` labels.

`make_perception` gives the perception `hrcdata extract` runs: `scene_frames(recording,
rig)` makes one `SceneFrame` per synchronised frame in the rig's world frame (from
/tf_static: world -> base gives T_world_base): each agent's hand from its own /tf
(`hand_frame`: the robot's grasp target) or from the most confident localised
detection of its class in its facing camera (`hand_label`: the human's glove), and per
agent the onions the camera facing it sees (the rig's `faces`), with track id and, as
the agent's verdict on each, the class the camera on the agent's own side gave the
same onion in that frame (the rig's `verdict_for`: a blemish shows from some sides
only and an agent believes what its own viewpoint showed, which the camera across the
belt does not see); every camera's classes of the onions at each agent's hand
(`SceneFrame.at_hand`), and the robot's gripper from /joint_states
(`perception.proprioception`). A hand not seen is None (occluded). Step rules live in
`labelers.sorting.rules`, not here.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import replace

import numpy as np

from hrcdata.detectors.base import ONION_LABELS, Detector
from hrcdata.detectors.loading import load_detector, resolve_kind
from hrcdata.errors import BadInputError
from hrcdata.geometry import transform_points
from hrcdata.labelers.scene import SceneFrame, SeenOnion, gripping_entry
from hrcdata.perception import GLOVE_LABEL, PerceivedRecording, PerceptionConfig
from hrcdata.perception.camera_poses import T_from_base, read_calibration_arg
from hrcdata.perception.pipeline import perceive_pass
from hrcdata.perception.proprioception import GripperJoints, robot_gripping
from hrcdata.rigs.resolve import check_frame
from hrcdata.rigs.spec import RigSpec


def _own_view_verdicts(world: np.ndarray, rows: list[int], candidates: list[int], blemished, radius_m: float) -> dict:
    """row -> the class (`blemished` per row) of the nearest onion detection among
    `candidates` (another camera's rows of the same frame, world frame) within
    `radius_m`; None where that camera does not see the onion."""
    if not candidates:
        return {i: None for i in rows}
    out = {}
    others = world[candidates]
    for i in rows:
        d = np.linalg.norm(others - world[i], axis=1)
        k = int(np.argmin(d))
        out[i] = blemished[candidates[k]] if d[k] <= radius_m else None
    return out


def scene_from_tracks(perceived: PerceivedRecording, facing: dict[str, str], T_world_base: np.ndarray,
                      robot_hands: dict[int, np.ndarray | None], verdict: dict[str, str] | None = None,
                      verdict_radius_m: float = 0.08, gripping: np.ndarray | None = None,
                      hand_radius_m: float = 0.06, hand_labels: dict[str, str] | None = None,
                      gripper_agent: str = "robot") -> list[SceneFrame]:
    """SceneFrames (module docstring) of a perception pass: per synchronised frame, the
    hands of the agents with a /tf hand (`robot_hands`, stamp -> agent -> world point
    or None) and the gripper of `gripper_agent` (`gripping`, per synchronised frame:
    `proprioception.robot_gripping`, or None), the hand of each agent found by a
    detector class (`hand_labels`, agent -> label; default the human's glove) from its
    facing camera's most confident localised detection of that class, each agent's
    onions from its camera, and the classes every camera gives the onions within
    `hand_radius_m` of each agent's hand (`SceneFrame.at_hand`), and every camera's
    localised onions (`SceneFrame.onion_points`).
    `verdict` (agent -> camera, the rig's): an agent's verdict on an onion is
    that camera's class of the same onion (its nearest localised onion detection within
    `verdict_radius_m`; unknown in a frame where it does not see it); None: the facing
    camera's class."""
    tracks = perceived.tracks
    verdict = verdict or {}
    hand_labels = {"human": GLOVE_LABEL} if hand_labels is None else hand_labels
    rows_by_frame: dict[tuple[int, str], list[int]] = defaultdict(list)
    for i, (sync, camera) in enumerate(zip(perceived.row_synced_stamp, tracks["camera"])):
        rows_by_frame[(int(sync), camera)].append(i)
    labels, detected = tracks["label"].to_numpy(), tracks["detected_label"].to_numpy()
    ids, scores = tracks["track_id"].to_numpy(), tracks["score"].to_numpy()
    world = transform_points(T_world_base, tracks[["x", "y", "z"]].to_numpy(float)) if len(tracks) else np.empty((0, 3))
    finite = np.isfinite(world).all(axis=1)
    onion_rows = np.isin(labels, list(ONION_LABELS)) & finite
    # Each row's class in its own frame: blemished or not, None where the detector's box is no onion.
    blemished = [(d == "onion_blemished") if d in ONION_LABELS else None for d in detected]
    cameras = sorted(set(facing.values()) | set(verdict.values()))
    frames = []
    for k, stamp in enumerate(perceived.synced_stamps):
        hands: dict[str, np.ndarray | None] = dict(robot_hands.get(stamp, {}))
        onions: dict[str, tuple[SeenOnion, ...]] = {}
        for agent, camera in facing.items():
            rows = rows_by_frame.get((stamp, camera), [])
            mine = [i for i in rows if onion_rows[i]]
            own = verdict.get(agent, camera)
            if own == camera:
                verdicts = {i: blemished[i] for i in mine}
            else:
                others = [j for j in rows_by_frame.get((stamp, own), []) if onion_rows[j] and blemished[j] is not None]
                verdicts = _own_view_verdicts(world, mine, others, blemished, verdict_radius_m)
            onions[agent] = tuple(SeenOnion(int(ids[i]), blemished[i], world[i], {agent: verdicts[i]}) for i in mine)
            if agent in hand_labels:
                found = [i for i in rows if labels[i] == hand_labels[agent] and finite[i]]
                hands[agent] = world[max(found, key=lambda i: scores[i])] if found else None
        localised = [i for camera in cameras for i in rows_by_frame.get((stamp, camera), []) if onion_rows[i]]
        classified = [i for i in localised if blemished[i] is not None]
        at_hand = {}
        for agent, hand in hands.items():
            if hand is not None and classified:
                near = np.linalg.norm(world[classified] - hand, axis=1) <= hand_radius_m
                at_hand[agent] = tuple(blemished[i] for i, n in zip(classified, near) if n)
        frames.append(SceneFrame(int(stamp), hands, onions, gripping_entry(gripping, k, gripper_agent), at_hand,
                                 world[localised].reshape(-1, 3)))
    return frames


class DetectorPerception:
    """Perception for `hrcdata extract` (module docstring): a detector and optionally a
    calibration; the rig (`RigSpec`) each recording is read with says which camera
    faces which agent, which camera judges each agent's blemish verdicts, each agent's
    hand (a /tf frame or a detector class), the robot's gripper joints, the base and
    world frames and the workspace."""

    def __init__(self, detector: Detector, calibration=None, config: PerceptionConfig = PerceptionConfig()):
        self.detector = detector
        self.calibration = read_calibration_arg(calibration)
        self.config = config
        self.name = f"detector:{getattr(detector, 'name', type(detector).__name__)}"

    @staticmethod
    def cameras(rig: RigSpec) -> list[str]:
        return sorted(set(rig.facing().values()) | set(rig.verdict().values()))

    def perceive(self, recording, rig: RigSpec, on_synced=None) -> PerceivedRecording:
        return perceive_pass(recording, self.detector, self.calibration, self.cameras(rig),
                             config=replace(self.config, workspace=rig.workspace), base_frame=rig.base_frame,
                             on_synced=on_synced)

    def scene_frames(self, recording, rig: RigSpec, on_synced=None, on_perceived=None) -> list[SceneFrame]:
        """The scene frames (module docstring); `on_synced` sees every synchronised frame
        of the one pass over the recording (`perception.pipeline.perceive_pass`),
        `on_perceived` the pass's `PerceivedRecording` (its tracks: what `hrcdata
        perceive` writes) before the scene is made of it."""
        missing = [c for c in self.cameras(rig) if c not in recording.camera_names]
        if missing:
            raise BadInputError(f"{recording.path}: no camera {missing[0]!r} (cameras: {', '.join(recording.camera_names)}); "
                                f"perception needs the camera facing each agent ({rig.facing()}) and the one judging "
                                f"its blemish verdicts ({rig.verdict()})")
        perceived = self.perceive(recording, rig, on_synced)
        if on_perceived is not None:
            on_perceived(perceived)
        return self.scene_of(recording.path, perceived, rig, self.gripping(recording, perceived, rig))

    @staticmethod
    def gripper_agent(rig: RigSpec) -> str | None:
        """The agent whose gripper the rig names (None: no gripper evidence)."""
        return next((a for a, r in rig.agents.items() if r.gripper_joints), None)

    def gripping(self, recording, perceived: PerceivedRecording, rig: RigSpec) -> np.ndarray | None:
        """The robot's gripper per synchronised frame of a perception pass (None without)."""
        agent = self.gripper_agent(rig)
        if agent is None:
            return None
        return robot_gripping(recording, perceived.synced_stamps, GripperJoints(rig.gripper_joints(agent)))

    def scene_of(self, where, perceived: PerceivedRecording, rig: RigSpec,
                 gripping: np.ndarray | None = None) -> list[SceneFrame]:
        """The scene frames of a perception pass (`perceive`'s result) and the robot's
        gripper in its synchronised frames (`gripping`)."""
        T_world_base = T_from_base(perceived.static, rig.world_frame, perceived.base_frame,
                                  f"{where}: /tf_static does not place the robot base {perceived.base_frame!r} in "
                                  f"the {rig.world_frame!r} frame the task's regions are given in (the rig's "
                                  "world_frame)")
        tf_hands = {a: r.hand_frame for a, r in rig.agents.items() if r.hand_frame}
        if tf_hands and perceived.timeline is None:
            raise BadInputError(f"{where}: no /tf topic; the robot's hand comes from its own /tf")
        known = perceived.frames()
        for agent, frame in tf_hands.items():
            check_frame(frame, known, f"{where}: the rig {rig.origin or rig.name}", f"agents.{agent}.hand_frame")
        hands: dict[int, dict] = {}
        for stamp in perceived.synced_stamps:
            hands[stamp] = {agent: transform_points(T_world_base, perceived.timeline.lookup(
                perceived.base_frame, frame, stamp)[:3, 3]) for agent, frame in tf_hands.items()}
        hand_labels = {a: r.hand_label for a, r in rig.agents.items() if r.hand_label}
        return scene_from_tracks(perceived, rig.facing(), T_world_base, hands, rig.verdict(), gripping=gripping,
                                 hand_labels=hand_labels, gripper_agent=self.gripper_agent(rig) or "robot")


def make_perception(detector_weights=None, calibration=None, detector=None,
                    config: PerceptionConfig = PerceptionConfig(), blemish=True) -> DetectorPerception:
    """The perception `hrcdata extract` runs: `detector` a kind (`hrcdata.detectors.loading.KINDS`; default
    classical, or centernet when `detector_weights` are given) loaded with `detector_weights` (default the
    shipped ones) and `blemish` (`load_detector`'s), or a Detector object;
    `calibration` a YAML path or Calibration (default /tf_static). The rig of each
    recording (`hrcdata.rigs.resolve_rig`) gives the rest."""
    if detector is None or isinstance(detector, str):
        detector = load_detector(resolve_kind(detector, detector_weights), detector_weights, blemish)
    return DetectorPerception(detector, calibration, config=config)
