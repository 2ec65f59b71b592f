"""Part poses from AprilTags: tags detected in a colour image, a 6-D pose per part from
the corners of all its visible tags at once, refined with the registered depth, into
the robot base frame.

- The tag layout (`TagLayout`, `hrcdata.perception.tag_layout`): which tag ids a part
  carries and where each tag's four corners are in the part's frame.
- Detection (`TagDetector`): OpenCV's `cv2.aruco.ArucoDetector` with the layout's
  dictionary (AprilTag 36h11), its thresholds opened for small tags (a 5 cm tag is
  15-30 px in a 640x480 D435 image at 1.2 m), corners refined to sub-pixel on the
  contour. Corners come in aruco's order: the marker image's top-left, top-right,
  bottom-right, bottom-left.
- Pose (`estimate_part_poses`): the corners are undistorted with the camera's K and D
  (plumb-bob), and every part seen with at least one tag gets
  `pycolmap.estimate_and_refine_absolute_pose` on all its corners together (LO-RANSAC,
  then a non-linear refinement; seeded, so a frame gives the same pose every time).
  A pose whose inliers reproject worse than `max_reprojection_px` is dropped.
- Depth (`refine_with_depth`): a monocular pose is least sure along the line of
  sight (a 20 px tag fixes the distance to ~1 %) and, for tags seen face on, in its
  tilt. Inside each tag (its inner half, away from the edges where a stereo sensor's
  depth flies) the measured depth is compared with where the pose puts the tag's
  plane; where enough pixels have depth that agrees within `depth_max_correction`,
  the pose is fitted again to the corners and that depth together.
- Base frame (`parts_in_base`): T_base_part = T_base_camera · T_camera_part, with
  T_base_camera from a calibration file (`hrcdata calibrate`; one made for another
  camera or resolution is refused in one line) or the rig's /tf_static.

Bad input ends in one line (`BadInputError`): a layout that is not one, an image of
the wrong shape, a calibration of another camera. No tag in view is not an error of
the image: `estimate_part_poses` returns no poses, and `require_parts` says in one line
which were not seen.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import cv2
import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics
from hrcdata.perception.tag_layout import TAG_FAMILIES, TagLayout

# The contour aruco fits a quad to runs through the centres of the dark region's boundary
# pixels, half a pixel inside the printed edge: its corners sit ~0.5 px towards the tag's
# centre along each edge's normal (measured on the assembly cell's renders: -0.7 px
# along the diagonal, at every tag size). Moving each edge out by half a pixel undoes it.
EDGE_OFFSET_PX = 0.5


# ----------------------------------------------------------------------------- detection
@dataclass(frozen=True)
class TagDetections:
    """Tags found in one image: ids [n] and corners [n, 4, 2] (pixels of the image as
    published, i.e. distorted), columnar."""

    ids: np.ndarray
    corners: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "ids", np.asarray(self.ids, np.int64).reshape(-1))
        object.__setattr__(self, "corners", np.asarray(self.corners, np.float64).reshape(-1, 4, 2))
        if len(self.ids) != len(self.corners):
            raise ValueError("ids and corners differ in length")

    def __len__(self) -> int:
        return len(self.ids)

    def select(self, mask) -> "TagDetections":
        return TagDetections(self.ids[mask], self.corners[mask])


class TagDetector:
    """OpenCV's ArucoDetector for one AprilTag family, tuned for small tags (module docstring)."""

    def __init__(self, family: str = "DICT_APRILTAG_36h11"):
        if family not in TAG_FAMILIES:
            raise BadInputError(f"tag family {family!r}: one of {', '.join(TAG_FAMILIES)}")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, family))
        p = cv2.aruco.DetectorParameters()
        # Tags 15-30 px across: a smaller minimum perimeter, finer threshold windows and
        # a looser polygon fit than the defaults (made for tags of 50 px and more).
        p.minMarkerPerimeterRate = 0.012
        p.adaptiveThreshWinSizeMin = 3
        p.adaptiveThreshWinSizeMax = 23
        p.adaptiveThreshWinSizeStep = 4
        p.polygonalApproxAccuracyRate = 0.06
        p.minCornerDistanceRate = 0.03
        p.perspectiveRemovePixelPerCell = 8
        p.perspectiveRemoveIgnoredMarginPerCell = 0.2
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
        self.family = family
        self.edge_offset_px = EDGE_OFFSET_PX
        self._detector = cv2.aruco.ArucoDetector(dictionary, p)

    def detect(self, color: np.ndarray) -> TagDetections:
        image = np.asarray(color)
        if image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8:
            gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        elif image.ndim == 2 and image.dtype == np.uint8:
            gray = image
        else:
            raise BadInputError(f"tag detection needs an RGB or grey uint8 image, got {image.dtype} {image.shape}")
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return TagDetections(np.zeros(0, np.int64), np.zeros((0, 4, 2)))
        corners = np.asarray(corners, float).reshape(-1, 4, 2)
        if self.edge_offset_px:
            corners = np.stack([offset_quad(c, self.edge_offset_px) for c in corners])
        found = TagDetections(ids.reshape(-1), corners)
        # One id twice in one image is a misread (ids are unique on the parts): drop both.
        values, counts = np.unique(found.ids, return_counts=True)
        return found.select(~np.isin(found.ids, values[counts > 1]))


def offset_quad(corners: np.ndarray, offset_px: float) -> np.ndarray:
    """The quad [4, 2] with every edge moved outward by `offset_px` (its corners where
    the moved edges meet)."""
    c = np.asarray(corners, float)
    centre = c.mean(axis=0)
    lines = []
    for k in range(4):
        a, b = c[k], c[(k + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([d[1], -d[0]])
        if n @ (a - centre) < 0:
            n = -n
        lines.append((a + n * offset_px, d))
    out = np.empty_like(c)
    for k in range(4):
        (p, d), (q, e) = lines[k - 1], lines[k]
        # p + s·d = q + t·e
        s_t = np.linalg.solve(np.stack([d, -e], axis=1), q - p)
        out[k] = p + s_t[0] * d
    return out


# ----------------------------------------------------------------------------- poses
@dataclass(frozen=True)
class PartPoseConfig:
    """How corners become a pose (module docstring)."""

    ransac_max_error_px: float = 2.0
    max_reprojection_px: float = 1.5
    corner_sigma_px: float = 0.4           # a detected corner's error (RMS)
    depth: bool = True                     # refine the pose with the registered depth
    depth_sigma_at_1m_m: float = 0.0075    # the depth's noise (RMS) at 1 m, growing with z² (D435-grade)
    depth_weight: float = 0.1              # what one depth pixel counts for (its noise is correlated)
    depth_min_pixels: int = 12             # valid depth pixels inside the tags, at least
    depth_max_correction: float = 0.05     # depth further than this share from the pose's is not the part's
    depth_inner_share: float = 0.9         # the share of each tag's square sampled (its middle)


@dataclass(frozen=True)
class PartPose:
    """A part's pose in one camera: T_camera_part, from which tags, how well it fits."""

    part: str
    T_camera_part: np.ndarray
    tag_ids: tuple[int, ...]
    n_inliers: int
    reprojection_px: float
    depth_pixels: int = 0                  # depth pixels the refinement used (0: not refined)


def _undistorted_pixels(points: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
    """Pixels of an ideal pinhole with K for distorted pixels [n, 2]."""
    if not K.distorted:
        return np.asarray(points, float)
    xy = K.normalised_rays(points[:, 0], points[:, 1])
    return xy * [K.fx, K.fy] + [K.cx, K.cy]


def _colmap_camera(K: CameraIntrinsics):
    import pycolmap

    return pycolmap.Camera(model="PINHOLE", width=K.width, height=K.height, params=[K.fx, K.fy, K.cx, K.cy])


def _reprojection_rms(T: np.ndarray, points3d: np.ndarray, pixels: np.ndarray, K: CameraIntrinsics) -> float:
    p = points3d @ T[:3, :3].T + T[:3, 3]
    if np.any(p[:, 2] <= 0):
        return float("inf")
    uv = p[:, :2] / p[:, 2:] * [K.fx, K.fy] + [K.cx, K.cy]
    return float(np.sqrt(np.mean(np.sum((uv - pixels) ** 2, axis=1))))


def estimate_part_poses(detections: TagDetections, layout: TagLayout, intrinsics: CameraIntrinsics,
                        depth_m: np.ndarray | None = None, config: PartPoseConfig = PartPoseConfig()
                        ) -> dict[str, PartPose]:
    """part -> PartPose of every part with a tag among `detections` whose pose fits
    (module docstring); `depth_m`: the registered depth image (metres, 0 or NaN = none)."""
    import pycolmap

    if depth_m is not None and np.shape(depth_m) != (intrinsics.height, intrinsics.width):
        raise BadInputError(f"depth image {np.shape(depth_m)} does not match the camera's "
                            f"{intrinsics.height}x{intrinsics.width}")
    by_part: dict[str, list[int]] = {}
    for k, tag_id in enumerate(detections.ids):
        part = layout.part_of(int(tag_id))
        if part is not None:
            by_part.setdefault(part, []).append(k)
    camera = _colmap_camera(intrinsics)
    estimation = pycolmap.AbsolutePoseEstimationOptions()
    estimation.ransac.max_error = config.ransac_max_error_px
    estimation.ransac.random_seed = 0
    refinement = pycolmap.AbsolutePoseRefinementOptions()
    refinement.gradient_tolerance = 1e-10
    poses = {}
    for part, rows in by_part.items():
        ids = tuple(int(detections.ids[k]) for k in rows)
        points3d = np.concatenate([layout.parts[part][i] for i in ids])
        pixels = _undistorted_pixels(detections.corners[rows].reshape(-1, 2), intrinsics)
        T = _single_tag_pose(points3d, pixels, intrinsics) if len(rows) == 1 else None
        n_inliers = len(pixels)
        if T is None:
            result = pycolmap.estimate_and_refine_absolute_pose(pixels, points3d, camera, estimation, refinement)
            if result is None:
                continue
            T = np.eye(4)
            T[:3, :] = result["cam_from_world"].matrix()
            n_inliers = int(result["num_inliers"])
            inliers = np.asarray(result["inlier_mask"], bool)
        else:
            inliers = np.ones(len(pixels), bool)
        if n_inliers < 4:
            continue
        rms = _reprojection_rms(T, points3d[inliers], pixels[inliers], intrinsics)
        if not rms <= config.max_reprojection_px:
            continue
        n_depth = 0
        if config.depth and depth_m is not None:
            T, n_depth = refine_with_depth(T, [layout.parts[part][i] for i in ids], pixels, intrinsics, depth_m, config)
        poses[part] = PartPose(part, T, ids, n_inliers, rms, n_depth)
    return poses


def _single_tag_pose(points3d: np.ndarray, pixels: np.ndarray, K: CameraIntrinsics) -> np.ndarray | None:
    """A lone tag's four corners: RANSAC has nothing to vote on, and P3P on a square
    has a mirror solution; OpenCV's IPPE for a square marker gives both, and the one
    that reprojects better wins (pycolmap still refines the pose of two or more tags)."""
    c = points3d
    centre = c.mean(axis=0)
    # The tag's own frame as OpenCV's IPPE_SQUARE has it: x along the top edge, y up
    # (bottom-left to top-left), z out of the face.
    x = c[1] - c[0]
    x /= np.linalg.norm(x)
    y = c[0] - c[3]
    y -= (y @ x) * x
    y /= np.linalg.norm(y)
    R_part_tag = np.stack([x, y, np.cross(x, y)], axis=1)
    s = np.linalg.norm(c[1] - c[0]) / 2
    square = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
    # IPPE_SQUARE needs the corners in exactly this layout in the tag's own frame.
    local = (c - centre) @ R_part_tag
    if np.abs(local - square).max() > 1e-4:
        return None
    ok, rvecs, tvecs, errors = cv2.solvePnPGeneric(square, pixels.reshape(-1, 1, 2), K.K, None,
                                                   flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    best = int(np.argmin(np.asarray(errors).reshape(-1)))
    R_cam_tag = cv2.Rodrigues(rvecs[best])[0]
    T_cam_tag = np.eye(4)
    T_cam_tag[:3, :3], T_cam_tag[:3, 3] = R_cam_tag, np.asarray(tvecs[best]).reshape(3)
    T_tag_part = np.eye(4)
    T_tag_part[:3, :3] = R_part_tag.T
    T_tag_part[:3, 3] = -R_part_tag.T @ centre
    return T_cam_tag @ T_tag_part


def tag_depth_samples(T_camera_part: np.ndarray, tags: list[np.ndarray], K: CameraIntrinsics, depth_m: np.ndarray,
                      inner_share: float = 0.5) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Per visible tag (its index in `tags`): the pixels [n, 2] (distorted image) inside
    the middle `inner_share` of its square as the pose projects it, and their measured
    depth [n] (metres; only pixels with depth)."""
    out = []
    h, w = depth_m.shape
    for k, corners in enumerate(tags):
        p = corners @ T_camera_part[:3, :3].T + T_camera_part[:3, 3]
        centre = p.mean(axis=0)
        uv = K.project(centre + (p - centre) * inner_share)
        u0, v0 = np.floor(uv.min(axis=0)).astype(int)
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int)
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w - 1), min(v1, h - 1)
        if u1 < u0 or v1 < v0:
            continue
        # The projected inner square, rasterised over its box.
        mask = np.zeros((v1 - v0 + 1, u1 - u0 + 1), np.uint8)
        cv2.fillConvexPoly(mask, np.round((uv - [u0, v0]) * 16).astype(np.int32), 1, shift=4)
        vv, uu = np.nonzero(mask)
        uu, vv = uu + u0, vv + v0
        z = np.asarray(depth_m, float)[vv, uu]
        valid = np.isfinite(z) & (z > 0)
        if valid.any():
            out.append((k, np.stack([uu[valid], vv[valid]], axis=1).astype(float), z[valid]))
    return out


def _plane_depth(T: np.ndarray, corners: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Depth (z) at which each ray [n, 3] (z = 1) meets the plane of a tag of pose T."""
    p = corners[:3] @ T[:3, :3].T + T[:3, 3]
    normal = np.cross(p[1] - p[0], p[2] - p[0])
    return (normal @ p[0]) / (rays @ normal)


def refine_with_depth(T_camera_part: np.ndarray, tags: list[np.ndarray], pixels: np.ndarray, K: CameraIntrinsics,
                      depth_m: np.ndarray, config: PartPoseConfig = PartPoseConfig()) -> tuple[np.ndarray, int]:
    """(the pose refined with the depth, the depth pixels it used; 0 and the pose as
    given where too few agree with it). One least-squares fit of the pose (robust,
    Huber) to the tags' corners (`pixels`: undistorted, in the order of `tags`' corners,
    weighted by `corner_sigma_px`) and to the measured depth of the tags' middles
    (each pixel's depth against where the tag's plane meets its ray, weighted by
    `depth_sigma_at_1m_m` · z²): the depth fixes the distance and the tilt a small
    tag leaves loose, the corners the rest."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    samples = tag_depth_samples(T_camera_part, tags, K, depth_m, config.depth_inner_share)
    rows, rays, measured = [], [], []
    for k, uv, z in samples:
        r = K.normalised_rays(uv[:, 0], uv[:, 1])
        r = np.concatenate([r, np.ones((len(r), 1))], axis=1)
        predicted = _plane_depth(T_camera_part, tags[k], r)
        # Depth that disagrees with the pose by more than the largest correction is
        # something else (a finger on the tag, a flying pixel at an edge).
        ok = np.abs(z / predicted - 1.0) <= config.depth_max_correction
        rows.append(np.full(int(ok.sum()), k))
        rays.append(r[ok])
        measured.append(z[ok])
    n_depth = int(sum(len(z) for z in measured))
    if n_depth < config.depth_min_pixels:
        return T_camera_part, 0
    rows, rays, measured = np.concatenate(rows), np.concatenate(rays), np.concatenate(measured)
    points3d = np.concatenate(tags)
    sigma_z = config.depth_sigma_at_1m_m * measured ** 2
    # Neighbouring depth pixels are not independent (the sensor's noise is correlated
    # over a few pixels): each counts as `depth_weight` of an observation.
    weight = np.sqrt(config.depth_weight)

    def pose(x):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix() @ T_camera_part[:3, :3]
        T[:3, 3] = T_camera_part[:3, 3] + x[3:]
        return T

    def residuals(x):
        T = pose(x)
        p = points3d @ T[:3, :3].T + T[:3, 3]
        uv = p[:, :2] / p[:, 2:] * [K.fx, K.fy] + [K.cx, K.cy]
        reprojection = ((uv - pixels) / config.corner_sigma_px).ravel()
        depth = np.empty(len(measured))
        for k in np.unique(rows):
            m = rows == k
            depth[m] = _plane_depth(T, tags[k], rays[m])
        return np.concatenate([reprojection, weight * (measured - depth) / sigma_z])

    fit = least_squares(residuals, np.zeros(6), loss="huber", f_scale=2.0, x_scale=[0.01, 0.01, 0.01, 0.002, 0.002, 0.002])
    return pose(fit.x), n_depth


def parts_in_base(poses: Mapping[str, PartPose], T_base_camera: np.ndarray) -> dict[str, np.ndarray]:
    """part -> T_base_part."""
    T = np.asarray(T_base_camera, float)
    return {part: T @ pose.T_camera_part for part, pose in poses.items()}


def require_parts(poses: Mapping[str, PartPose], wanted, where: str) -> None:
    """One line naming the parts of `wanted` no tag showed."""
    missing = [p for p in wanted if p not in poses]
    if missing:
        raise BadInputError(f"{where}: no tag of {', '.join(missing)} in view; nothing to estimate "
                            f"{'its' if len(missing) == 1 else 'their'} pose from")


# ----------------------------------------------------------------------------- a frame, end to end
@dataclass(frozen=True)
class PartsSeen:
    """What one camera frame shows of the parts: the detections, the poses in the camera
    and in the rig's base frame."""

    camera: str
    detections: TagDetections
    poses: dict[str, PartPose]
    T_base_part: dict[str, np.ndarray]
    base_frame: str
    completion_tag_seen: bool


def perceive_parts(color: np.ndarray, depth_m: np.ndarray | None, camera: str, intrinsics: CameraIntrinsics, *,
                   task, rig, layout: TagLayout, T_base_camera: np.ndarray | None = None, calibration=None,
                   detector: TagDetector | None = None, config: PartPoseConfig = PartPoseConfig()) -> PartsSeen:
    """The parts in one frame of `camera` (module docstring), for a task (`TaskSpec`)
    and a rig (`RigSpec`): the camera must be the rig's, the layout's parts the task's.
    The camera's pose comes from `calibration` (a `hrcdata.calibration.files.Calibration`;
    checked to be this camera's) or `T_base_camera` (the rig's /tf_static)."""
    if camera not in rig.cameras:
        raise BadInputError(f"rig {rig.name!r} has no camera {camera!r} (cameras: {', '.join(rig.cameras)})")
    if rig.task != task.name:
        raise BadInputError(f"rig {rig.name!r} is a {rig.task} rig, not one for the {task.name} task")
    layout.check_task(task)
    if np.shape(color)[:2] != (intrinsics.height, intrinsics.width):
        raise BadInputError(f"{camera}: image {np.shape(color)[1::-1]} does not match its camera_info "
                            f"{intrinsics.width}x{intrinsics.height}")
    base_frame = rig.base_frame or "base"
    if calibration is not None:
        entry = calibration.camera(camera, intrinsics)
        if entry.setup != "eye-to-hand":
            raise BadInputError(f"{calibration.source}: camera {camera!r} is on the wrist; part poses need a fixed camera")
        T_base_camera, base_frame = entry.transform, calibration.base_frame
        intrinsics = entry.intrinsics or intrinsics
    if T_base_camera is None:
        raise BadInputError(f"{camera}: no pose of the camera in {base_frame}; pass a calibration (hrcdata calibrate)")
    detector = detector or TagDetector(layout.family)
    detections = detector.detect(color)
    poses = estimate_part_poses(detections, layout, intrinsics, depth_m, config)
    return PartsSeen(camera, detections, poses, parts_in_base(poses, T_base_camera), base_frame,
                     layout.completion_tag is not None and bool(np.any(detections.ids == layout.completion_tag)))


def rotation_error_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (np.trace(np.asarray(R_a)[:3, :3].T @ np.asarray(R_b)[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
