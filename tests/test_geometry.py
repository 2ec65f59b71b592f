"""hrcdata.geometry against analytic cases and against what PyBullet's TinyRenderer renders."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from hrcdata.geometry import (OPENGL_TO_OPENCV, CameraIntrinsics, depth_m_to_mm_u16, depth_mm_u16_to_m,
                              invert_transform, make_transform, opengl_depth_to_metric, pose_from_transform,
                              transform_from_pose, transform_points)
from hrcdata.sim.camera import CameraSpec, make_camera_model, opencv_pose_from_view_matrix, tiny_renderer_intrinsics


@pytest.fixture()
def pb():
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


# ----------------------------------------------------------------------------- transforms
def test_transform_round_trips():
    rng = np.random.default_rng(0)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    T = transform_from_pose([0.1, -0.2, 0.3], q)
    p, q2 = pose_from_transform(T)
    assert np.allclose(p, [0.1, -0.2, 0.3])
    assert np.allclose(np.abs(q2 @ q), 1.0)  # same rotation (q and -q)
    assert np.allclose(invert_transform(T) @ T, np.eye(4))
    pts = rng.normal(size=(5, 3))
    assert np.allclose(transform_points(invert_transform(T), transform_points(T, pts)), pts)


def test_make_transform_rotation_about_z():
    c, s = np.cos(np.pi / 2), np.sin(np.pi / 2)
    T = make_transform([[c, -s, 0], [s, c, 0], [0, 0, 1]], [1, 0, 0])
    assert np.allclose(transform_points(T, [1, 0, 0]), [1, 1, 0])


# ----------------------------------------------------------------------------- depth
def test_opengl_depth_to_metric_analytic():
    near, far = 0.1, 5.0
    assert np.isclose(opengl_depth_to_metric(0.0, near, far), near)
    assert np.isclose(opengl_depth_to_metric(1.0, near, far), far)
    # Forward model of an OpenGL perspective depth buffer: d = (1/near - 1/z) / (1/near - 1/far).
    z = np.array([0.2, 0.5, 1.0, 2.5, 4.9])
    d = (1 / near - 1 / z) / (1 / near - 1 / far)
    assert np.allclose(opengl_depth_to_metric(d, near, far), z, rtol=1e-9)


def test_depth_mm_round_trip_and_missing():
    depth = np.array([[0.0, np.nan, 1.2344, 70.0]])
    mm = depth_m_to_mm_u16(depth)
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[0, 0, 1234, 65535]]
    back = depth_mm_u16_to_m(mm)
    assert np.isnan(back[0, 0]) and np.isnan(back[0, 1]) and np.isclose(back[0, 2], 1.234)


# ----------------------------------------------------------------------------- intrinsics
def test_intrinsics_from_fov_projection(pb):
    W, H, fov = 64, 48, 58.0
    proj = pb.computeProjectionMatrixFOV(fov, W / H, 0.1, 6.0)
    K = CameraIntrinsics.from_opengl_projection(proj, W, H)
    f = (H / 2) / np.tan(np.deg2rad(fov) / 2)  # the FOV is vertical
    assert np.isclose(K.fy, f) and np.isclose(K.fx, f)
    assert (K.cx, K.cy) == ((W - 1) / 2, (H - 1) / 2)


def test_intrinsics_of_off_centre_projection_match_gl_projection(pb):
    """An asymmetric frustum shifts the principal point; compare with projecting through the GL matrix."""
    W, H = 80, 60
    near, far = 0.1, 5.0
    proj = pb.computeProjectionMatrix(-0.05, 0.07, -0.03, 0.045, near, far)
    K = CameraIntrinsics.from_opengl_projection(proj, W, H)
    P = np.asarray(proj).reshape(4, 4, order="F")
    rng = np.random.default_rng(1)
    p_cv = np.c_[rng.uniform(-0.3, 0.3, 10), rng.uniform(-0.2, 0.2, 10), rng.uniform(0.5, 3.0, 10)]
    p_gl = p_cv * [1, -1, -1]
    clip = np.c_[p_gl, np.ones(10)] @ P.T
    ndc = clip[:, :3] / clip[:, 3:]
    # NDC -1..1 spans the image edges; OpenCV pixel centres sit at integers.
    u_gl = (ndc[:, 0] + 1) * W / 2 - 0.5
    v_gl = (1 - ndc[:, 1]) * H / 2 - 0.5
    assert np.allclose(K.project(p_cv), np.c_[u_gl, v_gl], atol=1e-9)


def test_project_deproject_round_trip():
    K = CameraIntrinsics(64, 48, 50.0, 52.0, 31.5, 23.5)
    pts = np.array([[0.1, -0.2, 1.5], [0.0, 0.0, 2.0]])
    uv = K.project(pts)
    assert np.allclose(K.deproject(uv[:, 0], uv[:, 1], pts[:, 2]), pts)


def test_camera_intrinsics_validation():
    with pytest.raises(ValueError):
        CameraIntrinsics(0, 48, 50, 50, 32, 24)
    with pytest.raises(ValueError):
        CameraIntrinsics(64, 48, -1, 50, 32, 24)


# ----------------------------------------------------------------------------- frames
def test_opengl_view_to_opencv_pose(pb):
    eye, target, up = np.array([1.0, -2.0, 1.5]), np.array([0.0, 0.5, 0.8]), np.array([0.0, 0.0, 1.0])
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
    T = opencv_pose_from_view_matrix(view)
    assert np.allclose(T[:3, 3], eye)
    forward = (target - eye) / np.linalg.norm(target - eye)
    assert np.allclose(T[:3, 2], forward)            # OpenCV z looks at the target
    assert T[:3, 1] @ up < 0                           # OpenCV y points down
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)   # right-handed rotation
    # The diag(1, -1, -1) conversion is its own inverse.
    assert np.allclose(OPENGL_TO_OPENCV @ OPENGL_TO_OPENCV, np.eye(4))
    # A point on the optical axis projects to the principal point.
    K = CameraIntrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    p_cam = transform_points(invert_transform(T), target)
    assert np.allclose(K.project(p_cam), [31.5, 23.5])


def _render_spheres(pb, cam, points, radius):
    vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1])
    uids = [pb.createMultiBody(0, -1, vis, list(map(float, p))) for p in points]
    _, _, _, depth, seg = pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix,
                                            renderer=pybullet.ER_TINY_RENDERER)
    depth = np.asarray(depth, np.float32).reshape(cam.height, cam.width)
    seg = np.asarray(seg).reshape(cam.height, cam.width)
    return uids, opengl_depth_to_metric(depth, cam.spec.near, cam.spec.far), seg


@pytest.mark.parametrize("size", [(64, 48), (320, 240)])
def test_tiny_renderer_principal_point(pb, size):
    """A sphere on the optical axis lands at (W/2, H/2 - 1): the published intrinsics say so."""
    W, H = size
    spec = CameraSpec("c", (0.0, 0.0, 0.0), (0.0, 2.0, 0.0), near=0.05, far=5.0)
    cam = make_camera_model(pb, spec, W, H, pb._client)
    uids, _, seg = _render_spheres(pb, cam, [[0.0, 2.0, 0.0]], radius=0.12)
    v, u = np.nonzero(seg == uids[0])
    assert abs(u.mean() - W / 2) < 0.1 and abs(v.mean() - (H / 2 - 1)) < 0.1
    assert (cam.intrinsics.cx, cam.intrinsics.cy) == (W / 2, H / 2 - 1)
    # Plain OpenGL convention would be ((W-1)/2, (H-1)/2): TinyRenderer is not that.
    assert tiny_renderer_intrinsics(cam.projection_matrix, W, H).cx != (W - 1) / 2


def test_deprojection_of_rendered_points(pb):
    """Render small spheres at known world points; mask centroid + depth + published K and
    T_world_camera give the points back within 3 mm (half a pixel of principal-point
    error would already cost ~4 mm here)."""
    W, H = 320, 240
    spec = CameraSpec("c", (0.6, -1.4, 1.8), (0.0, 0.3, 1.0), near=0.1, far=6.0)
    cam = make_camera_model(pb, spec, W, H, pb._client)
    rng = np.random.default_rng(3)
    truth = np.c_[rng.uniform(-0.4, 0.4, 6), rng.uniform(-0.2, 0.6, 6), rng.uniform(0.8, 1.4, 6)]
    radius = 0.02
    uids, z, seg = _render_spheres(pb, cam, truth, radius)
    for uid, p_true in zip(uids, truth):
        v, u = np.nonzero(seg == uid)
        assert len(u) > 10
        uc, vc = u.mean(), v.mean()
        # Depth of the sphere's nearest surface (the ray through the centre) plus the
        # radius along that ray gives the centre.
        surface = cam.intrinsics.deproject(uc, vc, z[int(round(vc)), int(round(uc))])
        ray = surface / np.linalg.norm(surface)
        centre_cam = surface + radius * ray
        p = transform_points(cam.T_world_camera, centre_cam)
        assert np.linalg.norm(p - p_true) < 0.003, (p, p_true)


def test_distorted_projection_matches_opencv_and_deprojects_back():
    import cv2

    K = CameraIntrinsics(640, 480, 600.0, 590.0, 322.0, 236.0, (-0.28, 0.09, 0.0012, -0.0007, -0.01))
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.4, 0.4, 50), rng.uniform(0.8, 2.0, 50)])
    reference, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K.K, np.asarray(K.distortion))
    uv = K.project(pts)
    np.testing.assert_allclose(uv, reference.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(K.deproject(uv[:, 0], uv[:, 1], pts[:, 2]), pts, atol=1e-9)
