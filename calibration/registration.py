"""Two-camera registration: refine the relative pose of two depth cameras by ICP.

Hand-eye gives each camera's T_base_camera; where two cameras see the same scene
(the cell's facing cameras see the belt, the table and the agents from both sides),
aligning their point clouds checks and refines the pose between them. open3d's
point-to-plane ICP runs coarse to fine (voxel sizes 4x, 2x, 1x `voxel_m`) from the
initial guess and reports the relative pose with its fitness (share of source points
with a correspondence) and inlier RMSE, which say how far to trust it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics


def point_cloud_from_depth(depth_m: np.ndarray, intrinsics: CameraIntrinsics, stride: int = 2,
                           max_depth_m: float = 4.0) -> np.ndarray:
    """[N, 3] camera-frame points of every `stride`-th pixel with valid depth."""
    rows, cols = np.mgrid[0:depth_m.shape[0]:stride, 0:depth_m.shape[1]:stride]
    z = depth_m[rows, cols]
    ok = np.isfinite(z) & (z > 0) & (z <= max_depth_m)
    return intrinsics.deproject(cols[ok], rows[ok], z[ok])


@dataclass(frozen=True)
class RegistrationResult:
    """T_target_source maps source-cloud points into the target cloud's frame."""

    T_target_source: np.ndarray
    fitness: float
    inlier_rmse_m: float


def register_point_clouds(source: np.ndarray, target: np.ndarray, T_init: np.ndarray | None = None,
                          voxel_m: float = 0.02, max_correspondence_m: float | None = None) -> RegistrationResult:
    """Point-to-plane ICP of source onto target ([N, 3] arrays), coarse to fine."""
    import open3d as o3d  # local: open3d is heavy and needs system libraries

    if len(source) < 100 or len(target) < 100:
        raise BadInputError(f"registration needs at least 100 points per cloud, got {len(source)} and {len(target)}; "
                            "are the depth images empty?")
    clouds = []
    for points in (source, target):
        pcd = o3d.geometry.PointCloud()
        pcd.points = o3d.utility.Vector3dVector(np.asarray(points, float))
        clouds.append(pcd)
    T = np.eye(4) if T_init is None else np.asarray(T_init, float)
    result = None
    for scale in (4.0, 2.0, 1.0):
        voxel = voxel_m * scale
        src, tgt = (c.voxel_down_sample(voxel) for c in clouds)
        for c in (src, tgt):
            c.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
        distance = (max_correspondence_m or 2.5 * voxel_m) * scale
        result = o3d.pipelines.registration.registration_icp(
            src, tgt, distance, T, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=60))
        T = np.asarray(result.transformation)
    return RegistrationResult(T.copy(), float(result.fitness), float(result.inlier_rmse))


def register_cameras(depth_a: np.ndarray, intrinsics_a: CameraIntrinsics, T_base_a: np.ndarray,
                     depth_b: np.ndarray, intrinsics_b: CameraIntrinsics, T_base_b: np.ndarray,
                     voxel_m: float = 0.02) -> RegistrationResult:
    """Refined T_a_b (camera b's frame into camera a's) from one depth image each and
    their calibrated poses in the base frame as the start."""
    cloud_a = point_cloud_from_depth(depth_a, intrinsics_a)
    cloud_b = point_cloud_from_depth(depth_b, intrinsics_b)
    T_a_b_init = np.linalg.inv(T_base_a) @ T_base_b
    return register_point_clouds(cloud_b, cloud_a, T_a_b_init, voxel_m=voxel_m)
