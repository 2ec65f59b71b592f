"""A camera rig: RGB-D cameras placed in a scene, their sensor models, and what each sees.

`Rig` builds one camera per `CameraSpec` with its lens distortion (`hrcdata.sim.lens`),
a colour sensor (`hrcdata.sim.color`) and a D435-like depth sensor
(`hrcdata.sim.depth`), each seeded. Bodies the truth is about are registered first
(`register(category, uid, links)`, e.g. "robot", "gripper", "human", "glove",
"passerby", "onion:3", "blemish:3", or "static" for a surface with a depth dropout);
each registration gets its own label in the segmentation lookup. `render(lighting,
agents, objects)` renders every camera once and returns the published frames and,
per camera, the truth:

- "T_world_camera" (the true pose), "T_world_camera_published" (what /tf_static says:
  the true pose with the rig's mount error), "K", "D", "width", "height", "exposure"
  ({"gain", "time_s"} of the auto-exposure);
- "observes", "occlusion", "occlusion_by_agent" (share of an agent's keypoints in view
  that something nearer hides, None when none is in view), "passerby_pixel_fraction";
- "bodies": per group (robot, gripper, human, glove, passerby) {"visible", "pixels",
  "box" [u0, v0, u1, v1] inclusive or None, "keypoints_in_frame" (agents: share of
  keypoints in front of the camera that land inside the image)};
- "objects": per object given, {"id", "visible", "pixels", "box", "blemish_pixels",
  "blemish_visible"} (blemish visible: at least BLEMISH_VISIBLE_MIN_PX pixels of it).

Pixels, boxes and keypoint projections are in the published (distorted) image, the
one a detector sees; the occlusion test runs in the render's pinhole geometry.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from hrcdata.geometry import invert_transform
from hrcdata.sim.bullet import pybullet
from hrcdata.sim.camera import CameraModel, CameraSpec, make_camera_model
from hrcdata.sim.color import ColorSensor, ColorSensorModel, MovingPart
from hrcdata.sim.depth import DepthDegrader, DepthSensorModel
from hrcdata.sim.lens import DistortionWarp, draw_distortion, project_points
from hrcdata.sim.visibility import LabelTable, label_stats
from hrcdata.types import RenderedCamera

BLEMISH_VISIBLE_MIN_PX = 4
BODY_GROUPS = {"robot": ("robot", "gripper"), "gripper": ("gripper",), "human": ("human", "glove"),
               "glove": ("glove",), "passerby": ("passerby",)}
_FLAGS = pybullet.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX


@dataclasses.dataclass(frozen=True)
class WatchedAgent:
    """An agent the rig reports occlusion for: world keypoints and its body categories."""

    keypoints: np.ndarray
    categories: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class _Part:
    label: int
    category: str
    uid: int
    link: int | None  # the link whose motion it has (None: the base); `links` below are what it covers
    links: tuple | None
    mover: bool
    dropout: float


def mount_error(rng: np.random.Generator, translation_m: float, rotation_deg: float) -> np.ndarray:
    """A rigid error of exactly `translation_m` and `rotation_deg`, in random directions
    (camera frame): T_published = T_true @ error."""
    t = rng.normal(size=3)
    axis = rng.normal(size=3)
    t *= translation_m / np.linalg.norm(t)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rotation_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    T[:3, 3] = t
    return T


def draw_rig_errors(rig_seed: int, names, lens_distortion: float, mount_error_m: float,
                    mount_error_deg: float) -> tuple[dict, dict]:
    """(distortions, mount_errors) per camera name, drawn from `rig_seed` in the order of
    `names`: camera k's lens and mount are the same whatever is drawn after it, so a
    cell that adds a camera at the end keeps the others' (the calibration cell adds a
    wrist camera to the sorting rig)."""
    rig_rng = np.random.default_rng(np.random.SeedSequence(rig_seed))
    distortions, errors = {}, {}
    for name in names:
        distortions[name] = draw_distortion(rig_rng, lens_distortion)
        errors[name] = mount_error(rig_rng, mount_error_m, mount_error_deg)
    return distortions, errors


def register_panda(rig: "Rig", arm) -> None:
    """Label a `hrcdata.sim.agents.PandaArm`: its base and arm links "robot", its hand and
    fingers "gripper", each moving link blurred with its own motion."""
    rig.register("robot", arm.uid, links=[-1])
    for link in range(arm.HAND_LINK):
        rig.register("robot", arm.uid, links=[link], mover=True, motion_link=link)
    rig.register("gripper", arm.uid, links=[arm.HAND_LINK, *arm.FINGER_LINKS, arm.TCP_LINK], mover=True,
                 motion_link=arm.HAND_LINK)


class Rig:
    """Cameras of `specs`, rendered at width x height (module docstring).

    seeds: per camera name, the seed of its sensors' noise (the episode's);
    distortions / mount_errors: per camera name, its lens (plumb-bob D) and its mount
    error (4x4), which belong to the rig, not the episode.
    """

    def __init__(self, pb, specs: tuple[CameraSpec, ...], width: int, height: int, *, depth: DepthSensorModel,
                 color: ColorSensorModel, fps: float, seeds: dict, distortions: dict, mount_errors: dict, client: int,
                 renderer: int = pybullet.ER_TINY_RENDERER, shadows: bool = False):
        self.pb, self.client = pb, client
        self.specs = {s.name: s for s in specs}
        self.cameras: dict[str, CameraModel] = {
            s.name: make_camera_model(pb, s, width, height, client, distortions[s.name]) for s in specs}
        self.mount_errors = {name: np.asarray(mount_errors[name], float) for name in self.cameras}
        self.warps = {name: DistortionWarp(cam.intrinsics.K, cam.intrinsics.distortion, cam.render_intrinsics.K,
                                           width, height) for name, cam in self.cameras.items()}
        self.depth_sensors, self.color_sensors = {}, {}
        for name, cam in self.cameras.items():
            seed = seeds[name]
            depth_seed, color_seed = (seed if isinstance(seed, np.random.SeedSequence)
                                      else np.random.SeedSequence(seed)).spawn(2)
            self.depth_sensors[name] = DepthDegrader(depth, height, width, depth_seed, fx=cam.render_intrinsics.fx)
            self.color_sensors[name] = ColorSensor(color, height, width, color_seed, fps)
        self.renderer, self.shadows = renderer, shadows
        self._parts: list[_Part] = []
        self._table: LabelTable | None = None
        self._last_kwargs: dict[str, dict] = {}
        self._last_mover_positions: np.ndarray | None = None

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self.cameras)

    def published_pose(self, name: str) -> np.ndarray:
        """T_world_camera as the rig believes it (/tf_static): the truth with the mount error."""
        return self.cameras[name].T_world_camera @ self.mount_errors[name]

    # -- what the truth is about
    def register(self, category: str, uid: int, links=None, *, mover: bool = False, dropout: float = 0.0,
                 motion_link: int | None = None) -> None:
        """Label body `uid` (all of it, or `links`; -1 is the base) as `category`.
        mover: motion-blurred with the motion of `motion_link` (None: the base);
        dropout: the chance its surface has no depth (before the depth model's scale)."""
        if self._table is not None:
            raise RuntimeError("register every body before the first render")
        label = len(self._parts) + 1  # renumbered at the first render ("static" parts get none)
        if sum(p.category != "static" for p in self._parts) >= 255:
            raise ValueError("a rig holds at most 255 labelled parts")
        self._parts.append(_Part(label, category, int(uid), motion_link, None if links is None else tuple(links),
                                 mover, float(dropout)))

    def _finalize(self) -> None:
        n_bodies = self.pb.getNumBodies(physicsClientId=self.client)
        # Parts the truth is about get labels; surfaces with a depth dropout only an entry
        # in the dropout table (so the label image stays sparse and cheap to count).
        self._table, self._dropout = LabelTable(n_bodies), LabelTable(n_bodies, dtype=np.float32)
        self._n_labels = 1
        labelled = []
        for part in self._parts:
            if part.category != "static":
                part = dataclasses.replace(part, label=self._n_labels)
                self._n_labels += 1
                self._table.set(part.uid, part.label, part.links)
                labelled.append(part)
            if part.dropout > 0:
                self._dropout.set(part.uid, part.dropout, part.links)
        self._parts = labelled
        self._category_labels = {}
        for part in self._parts:
            self._category_labels.setdefault(part.category, []).append(part.label)
        self._category_labels = {c: np.array(v) for c, v in self._category_labels.items()}
        # Which labels make up each body group, as a matrix: one product counts them all.
        self._groups = np.zeros((len(BODY_GROUPS), self._n_labels), bool)
        for g, categories in enumerate(BODY_GROUPS.values()):
            self._groups[g, self.labels_of(categories)] = True
        self._any_dropout = self._dropout.any
        self._movers = [p for p in self._parts if p.mover]
        self._agent_masks: dict[tuple, np.ndarray] = {}

    def labels_of(self, categories) -> np.ndarray:
        """The labels of the parts in `categories`."""
        found = [self._category_labels.get(c, np.zeros(0, int)) for c in categories]
        return np.concatenate(found) if found else np.zeros(0, int)

    # -- rendering
    def render_kwargs(self, lighting_kwargs: dict) -> dict:
        return dict(renderer=self.renderer, shadow=int(self.shadows), flags=_FLAGS, **lighting_kwargs)

    def _mover_positions(self) -> np.ndarray:
        pb, c = self.pb, self.client
        out = np.empty((len(self._movers), 3))
        for k, part in enumerate(self._movers):
            if part.link is None:
                out[k] = pb.getBasePositionAndOrientation(part.uid, physicsClientId=c)[0]
            else:
                out[k] = pb.getLinkState(part.uid, part.link, computeForwardKinematics=True, physicsClientId=c)[4]
        return out

    def render(self, lighting_kwargs: dict, agents: dict[str, WatchedAgent], objects=()) -> tuple[dict, dict]:
        """(frames: name -> RenderedCamera, truth: name -> dict) of every camera.

        objects: (id, skin category, blemish category or None) of each object to report, each
        category registered once."""
        if self._table is None:
            self._finalize()
        kwargs = self.render_kwargs(lighting_kwargs)
        movers_now = self._mover_positions()
        movers_before = self._last_mover_positions if self._last_mover_positions is not None else movers_now
        self._last_mover_positions = movers_now
        frames, truth = {}, {}
        for name, cam in self.cameras.items():
            self._last_kwargs[name] = kwargs
            _, _, rgba, depth_buffer, seg = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix,
                                                                   cam.projection_matrix, physicsClientId=self.client,
                                                                   **kwargs)
            frames[name], truth[name] = self._camera(name, cam, rgba, depth_buffer, seg, agents, objects,
                                                     movers_now, movers_before)
        return frames, truth

    def snapshot(self, name: str, lighting_kwargs: dict) -> RenderedCamera:
        """One camera's frame now, for a consumer inside the loop (the robot's own
        perception in the closed loop): the same sensor models as `render` (noise,
        exposure, lens, depth degradation; they draw from the camera's streams) without
        motion blur and without the truth. Not for recordings: `render` renders every
        camera every tick."""
        if self._table is None:
            self._finalize()
        cam = self.cameras[name]
        kwargs = self.render_kwargs(lighting_kwargs)
        _, _, rgba, depth_buffer, seg = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix,
                                                               cam.projection_matrix, physicsClientId=self.client,
                                                               **kwargs)
        color, _, _, depth_mm = self._sensed_images(name, cam, rgba, depth_buffer, seg)
        return RenderedCamera(name, self.color_sensors[name](self.warps[name].color(color), []), depth_mm,
                              cam.intrinsics, cam.T_world_camera.copy())

    def _sensed_images(self, name, cam: CameraModel, rgba, depth_buffer, seg):
        """(colour as rendered, metric z as rendered, part labels as rendered, degraded depth
        in mm in the published image) of one getCameraImage."""
        h, w = cam.height, cam.width
        # cv2's RGBA -> RGB is ~40x faster than a numpy strided copy.
        color = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)
        depth_buffer = np.asarray(depth_buffer, dtype=np.float32).reshape(h, w)
        # Metric depth; nothing rendered (d = 1) reads `far`, beyond the sensor's range.
        near, far = np.float32(cam.spec.near), np.float32(cam.spec.far)
        z = (far * near) / (far - (far - near) * depth_buffer)
        index = LabelTable.index(np.asarray(seg).reshape(h, w))
        labels = self._table.lookup(index)
        dropout = self._dropout.lookup(index) if self._any_dropout else None
        depth_mm = self.warps[name].nearest(self.depth_sensors[name](z, dropout))
        return color, z, labels, depth_mm

    def _camera(self, name, cam: CameraModel, rgba, depth_buffer, seg, agents, objects, movers_now, movers_before):
        h, w = cam.height, cam.width
        warp = self.warps[name]
        color, z, labels, depth_mm = self._sensed_images(name, cam, rgba, depth_buffer, seg)

        T_camera_world = invert_transform(cam.T_world_camera)
        by_agent, in_frame = self._occlusion(cam, T_camera_world, z, labels, agents)
        published_labels = warp.nearest(labels)
        counts, boxes = label_stats(published_labels, self._n_labels)

        sensor = self.color_sensors[name]
        parts = self._moving_parts(cam, T_camera_world, published_labels, counts, boxes, movers_now, movers_before)
        color_out = sensor(warp.color(color), parts)
        gain = sensor.gain

        group_pixels = (self._groups @ counts).tolist()
        member = self._groups[:, :, None] & (boxes[None, :, 0:1] >= 0)
        lows = np.where(member, boxes[None, :, :2], 1 << 30).min(axis=1).tolist()
        highs = np.where(member, boxes[None, :, 2:], -1).max(axis=1).tolist()
        bodies = {}
        for g, key in enumerate(BODY_GROUPS):
            n = int(group_pixels[g])
            bodies[key] = {"visible": n > 0, "pixels": n, "box": lows[g] + highs[g] if n else None}
            if key in in_frame:
                bodies[key]["keypoints_in_frame"] = in_frame[key]
        # Plain lists: indexing them per object is ~10x cheaper than numpy scalars.
        count_of, box_of = counts.tolist(), boxes.tolist()
        single = self._category_labels
        reported = []
        for object_id, skin, blemish in objects:
            k = int(single[skin][0])
            n = count_of[k]
            nb = count_of[int(single[blemish][0])] if blemish is not None else 0
            reported.append({"id": object_id, "visible": n > 0, "pixels": n, "box": box_of[k] if n else None,
                             "blemish_pixels": nb, "blemish_visible": nb >= BLEMISH_VISIBLE_MIN_PX})
        observes = cam.spec.observes
        seen = [by_agent[a] for a in observes if by_agent.get(a) is not None]
        frame = RenderedCamera(name, color_out, depth_mm, cam.intrinsics, cam.T_world_camera.copy())
        return frame, {
            "T_world_camera": cam.T_world_camera.tolist(), "T_world_camera_published": self.published_pose(name).tolist(),
            "K": cam.intrinsics.K.tolist(), "D": list(cam.intrinsics.distortion), "width": w, "height": h,
            "exposure": {"gain": round(gain, 6), "time_s": round(sensor.exposure_s, 6)},
            "occlusion": float(np.mean(seen)) if seen else 0.0, "occlusion_by_agent": by_agent,
            "observes": list(observes), "passerby_pixel_fraction": bodies["passerby"]["pixels"] / float(w * h),
            "bodies": bodies, "objects": reported,
        }

    def _agent_mask(self, categories: tuple[str, ...]) -> np.ndarray:
        mask = self._agent_masks.get(categories)
        if mask is None:
            mask = self._agent_masks[categories] = np.zeros(256, bool)
            mask[self.labels_of(categories)] = True
        return mask

    def _occlusion(self, cam: CameraModel, T_camera_world, z, labels, agents: dict[str, WatchedAgent]):
        """Per agent (share of its keypoints in view that something else hides, None: none
        in view), and (share of its keypoints in front of the camera inside the published
        image), for all agents in one pass.

        A keypoint is hidden when its pixel shows another body more than 3 cm nearer.
        """
        names = list(agents)
        points = np.concatenate([agents[a].keypoints for a in names])
        owner = np.repeat(np.arange(len(names)), [len(agents[a].keypoints) for a in names])
        p_cam = points @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        in_front = p_cam[:, 2] > cam.spec.near
        safe = np.where(in_front[:, None], p_cam, [0.0, 0.0, 1.0])  # (behind: projected, then ignored)
        uv_pub = project_points(safe, cam.intrinsics.K, cam.intrinsics.distortion)
        inside = in_front & (uv_pub[:, 0] >= -0.5) & (uv_pub[:, 0] < cam.width - 0.5) & (uv_pub[:, 1] >= -0.5) & (
            uv_pub[:, 1] < cam.height - 0.5)
        uv = np.rint(cam.render_intrinsics.project(safe)).astype(int)
        u, v = uv[:, 0], uv[:, 1]
        sampled = inside & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        hidden = np.zeros(len(points), bool)
        k = np.nonzero(sampled)[0]
        nearer = z[v[k], u[k]] < p_cam[k, 2] - 0.03  # the background reads the far plane
        masks = np.stack([self._agent_mask(agents[a].categories) for a in names])
        hidden[k] = nearer & ~masks[owner[k], labels[v[k], u[k]]]
        by_agent, in_frame = {}, {}
        for i, name in enumerate(names):
            mine = owner == i
            front, seen = np.count_nonzero(mine & in_front), np.count_nonzero(mine & sampled)
            in_frame[name] = float(np.count_nonzero(mine & inside)) / front if front else 0.0
            by_agent[name] = float(np.count_nonzero(mine & hidden)) / seen if seen else None
        return by_agent, in_frame

    def _moving_parts(self, cam, T_camera_world, labels, counts, boxes, now, before) -> list[MovingPart]:
        """The parts in view that move a pixel or more while the shutter is open."""
        sensor = self.color_sensors[cam.spec.name]
        if not len(self._movers) or sensor.exposure_s <= 0:
            return []
        labels_of = np.array([p.label for p in self._movers])
        candidates = np.nonzero((np.linalg.norm(now - before, axis=1) > 1e-5) & (counts[labels_of] > 0))[0]
        if not len(candidates):
            return []
        ends = np.concatenate([before[candidates], now[candidates]]) @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        n = len(candidates)
        in_front = (ends[:n, 2] > cam.spec.near) & (ends[n:, 2] > cam.spec.near)
        uv = project_points(ends, cam.intrinsics.K, cam.intrinsics.distortion)
        motion = uv[n:] - uv[:n]
        share = sensor.exposure_s * sensor.fps  # the part of the frame interval the shutter is open
        parts = []
        for k in np.nonzero(in_front & (np.hypot(*motion.T) * share >= 1.0))[0]:
            label = self._movers[candidates[k]].label
            u0, v0, u1, v1 = (int(x) for x in boxes[label])
            mask = labels[v0:v1 + 1, u0:u1 + 1] == label
            parts.append(MovingPart((u0, v0, u1 + 1, v1 + 1), mask, (float(motion[k, 0]), float(motion[k, 1]))))
        return parts

    def render_reference(self, lighting_kwargs: dict) -> dict[str, tuple]:
        """One bare getCameraImage per camera with the rig's size, renderer, flags,
        matrices and the light of the last render: the recorder benchmark's reference."""
        out = {}
        for name, cam in self.cameras.items():
            kwargs = self._last_kwargs.get(name) or self.render_kwargs(lighting_kwargs)
            out[name] = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix,
                                               physicsClientId=self.client, **kwargs)
        return out
