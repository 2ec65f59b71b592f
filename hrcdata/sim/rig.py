"""A camera rig: RGB-D cameras placed in a scene, rendered with degraded depth and the
occlusion ground truth of the agents they are meant to see.

`Rig(pb, specs, width, height, depth, depth_seeds)` builds one `CameraModel` per
`CameraSpec` (TinyRenderer intrinsics, OpenCV optical-frame pose) and a seeded depth
degrader per camera. `render(lighting_kwargs, agents, occluders)` renders every camera
once and returns the frames the recorder publishes and, per camera, the truth:

- "T_world_camera", "K", "width", "height";
- "observes": the agents the camera is meant to see (its spec's `observes`);
- "occlusion_by_agent": {agent: share of the agent's keypoints in view that something
  nearer hides, or None when none is in view}; "occlusion": the mean of those shares
  over the agents it observes (0 when none is in view);
- "passerby_pixel_fraction": share of the image covered by the occluders' bodies (the
  passer-by's).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from hrcdata.sim.bullet import pybullet
from hrcdata.sim.camera import CameraModel, CameraSpec, DepthDegrader, DepthSensorModel, make_camera_model
from hrcdata.types import RenderedCamera


@dataclasses.dataclass(frozen=True)
class WatchedAgent:
    """An agent the rig reports occlusion for: keypoints (world) and its body ids."""

    keypoints: np.ndarray
    is_body: np.ndarray  # bool table indexed by segmentation value + 1 (-1 = background)


class Rig:
    def __init__(self, pb, specs: tuple[CameraSpec, ...], width: int, height: int, depth: DepthSensorModel,
                 depth_seeds: dict, client: int, renderer: int = pybullet.ER_TINY_RENDERER, shadows: bool = False):
        self.pb = pb
        self.specs = {s.name: s for s in specs}
        self.cameras: dict[str, CameraModel] = {s.name: make_camera_model(pb, s, width, height, client) for s in specs}
        self.degraders = {name: DepthDegrader(depth, height, width, depth_seeds[name], fx=cam.intrinsics.fx)
                          for name, cam in self.cameras.items()}
        self.renderer, self.shadows = renderer, shadows
        self._last_kwargs: dict[str, dict] = {}

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self.cameras)

    def body_table(self, body_ids) -> np.ndarray:
        """Bool lookup table over segmentation values (+1) that marks `body_ids`; make it
        once every body of the scene exists."""
        table = np.zeros(self.pb.getNumBodies() + 2, dtype=bool)
        table[np.asarray(body_ids) + 1] = True
        return table

    def render_kwargs(self, lighting_kwargs: dict) -> dict:
        return dict(renderer=self.renderer, shadow=int(self.shadows), **lighting_kwargs)

    def render(self, lighting_kwargs: dict, agents: dict[str, WatchedAgent], occluder_uids=()) -> tuple[dict, dict]:
        """(frames: name -> RenderedCamera, truth: name -> dict) of every camera."""
        kwargs = self.render_kwargs(lighting_kwargs)
        frames, truth = {}, {}
        for name, cam in self.cameras.items():
            self._last_kwargs[name] = kwargs
            _, _, rgba, depth_buffer, seg = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix,
                                                                   cam.projection_matrix, **kwargs)
            # cv2's RGBA -> RGB is ~40x faster than a numpy strided copy.
            color = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4), cv2.COLOR_RGBA2RGB)
            depth_buffer = np.asarray(depth_buffer, dtype=np.float32).reshape(cam.height, cam.width)
            seg = np.asarray(seg).reshape(cam.height, cam.width)
            # Metric depth; nothing rendered (d = 1) reads `far`, beyond the sensor's range.
            near, far = np.float32(cam.spec.near), np.float32(cam.spec.far)
            z = (far * near) / (far - (far - near) * depth_buffer)
            depth_mm = self.degraders[name](z, color)
            frames[name] = RenderedCamera(name, color, depth_mm, cam.intrinsics, cam.T_world_camera.copy())
            by_agent = {a: occluded_fraction(cam, z, seg, w.keypoints, w.is_body) for a, w in agents.items()}
            observes = cam.spec.observes
            seen = [by_agent[a] for a in observes if by_agent.get(a) is not None]
            occluder_px = int(np.count_nonzero(np.isin(seg, occluder_uids))) if len(occluder_uids) else 0
            truth[name] = {
                "T_world_camera": cam.T_world_camera.tolist(), "K": cam.intrinsics.K.tolist(),
                "width": cam.width, "height": cam.height,
                "occlusion": float(np.mean(seen)) if seen else 0.0,
                "occlusion_by_agent": by_agent, "observes": list(observes),
                "passerby_pixel_fraction": occluder_px / float(cam.width * cam.height),
            }
        return frames, truth

    def render_reference(self, lighting_kwargs: dict) -> dict[str, tuple]:
        """One bare getCameraImage per camera with the rig's size, renderer, flags,
        matrices and the light of the last render: the recorder benchmark's reference."""
        out = {}
        for name, cam in self.cameras.items():
            kwargs = self._last_kwargs.get(name) or self.render_kwargs(lighting_kwargs)
            out[name] = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix, **kwargs)
        return out


def occluded_fraction(cam: CameraModel, z: np.ndarray, seg: np.ndarray, points: np.ndarray,
                      is_agent_body: np.ndarray) -> float | None:
    """Share of the agent's keypoints in view that something else hides (None: none in view).

    A keypoint is hidden when the pixel it projects to shows another body that is
    more than 3 cm nearer than the keypoint.
    """
    p_cam = (points - cam.T_world_camera[:3, 3]) @ cam.T_world_camera[:3, :3]
    in_front = p_cam[:, 2] > cam.spec.near
    if not in_front.any():
        return None
    uv = cam.intrinsics.project(p_cam[in_front])
    u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    if not inside.any():
        return None
    u, v, depth = u[inside], v[inside], p_cam[in_front][inside, 2]
    seen_ids = seg[v, u]
    nearer = z[v, u] < depth - 0.03  # the background reads the far plane
    hidden = nearer & ~is_agent_body[seen_ids + 1]
    return float(np.count_nonzero(hidden)) / len(hidden)
