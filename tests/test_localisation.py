"""Depth-ROI localisation of rendered spheres at known positions (PyBullet)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform, opengl_depth_to_metric, transform_points
from hrcdata.perception.localisation import (ROI_METHODS, DepthROIConfig, depth_roi_point, ellipse_roi, localise_boxes,
                                           require_valid_depth, roi_depth, surface_offset)
from hrcdata.sim.bullet import connect_direct, pybullet
from hrcdata.sim.camera import CameraSpec, make_camera_model
from hrcdata.sim.depth import DepthSensorModel, degrade_depth

RADIUS = 0.04
W, H = 320, 240


@pytest.fixture(scope="module")
def scene():
    """Three spheres lying on a grey table, seen obliquely from 1.6-2 m (like the cell's
    side cameras), with exact and degraded depth, and each sphere's true box."""
    pb = connect_direct()
    spec = CameraSpec("c", (-0.9, -1.1, 1.9), (0.0, 0.2, 0.8), vertical_fov_deg=48.0, near=0.1, far=6.0)
    cam = make_camera_model(pb, spec, W, H, pb._client)
    table = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[1.0, 1.0, 0.01], rgbaColor=[0.45, 0.45, 0.45, 1])
    pb.createMultiBody(0, -1, table, [0, 0, 0.79])
    ball = pb.createVisualShape(pb.GEOM_SPHERE, radius=RADIUS, rgbaColor=[0.8, 0.6, 0.35, 1])
    centres = np.array([[0.0, 0.0, 0.8 + RADIUS], [0.25, 0.1, 0.8 + RADIUS], [-0.2, 0.25, 0.8 + RADIUS]])
    uids = [pb.createMultiBody(0, -1, ball, c.tolist()) for c in centres]
    _, _, rgba, depth_buffer, seg = pb.getCameraImage(W, H, cam.view_matrix, cam.projection_matrix,
                                                      renderer=pybullet.ER_TINY_RENDERER)
    pb.disconnect()
    z = opengl_depth_to_metric(np.asarray(depth_buffer, np.float32).reshape(H, W), spec.near, spec.far).astype(np.float32)
    color = np.asarray(rgba, np.uint8).reshape(H, W, 4)[..., :3].copy()
    seg = np.asarray(seg).reshape(H, W)
    boxes = []
    for uid in uids:
        v, u = np.nonzero(seg == uid)
        boxes.append([u.min() - 0.5, v.min() - 0.5, u.max() + 0.5, v.max() + 0.5])
    degraded = degrade_depth(z, DepthSensorModel(), seed=0, fx=cam.intrinsics.fx).astype(np.float32) / 1000.0
    degraded[degraded == 0] = np.nan
    return dict(cam=cam, z=z, degraded=degraded, centres=centres, boxes=np.array(boxes))


def errors(scene, depth, config):
    T_base_camera = scene["cam"].T_world_camera  # "base" = world here
    points = localise_boxes(scene["boxes"], depth, scene["cam"].intrinsics, T_base_camera, config)
    return np.linalg.norm(points - scene["centres"], axis=1)


@pytest.mark.parametrize("method", ROI_METHODS)
def test_every_method_finds_the_centre_on_exact_depth(scene, method):
    # With the surface correction every estimator lands on the centre (a few mm:
    # the box is quantised to pixels of ~6 mm at this range; the ROI maximum, read at
    # the ROI's rim where depth changes fastest, feels that most).
    err = errors(scene, scene["z"], DepthROIConfig(method=method))
    assert err.max() < (0.015 if method == "max" else 0.008), err


def test_thesis_roi_on_degraded_depth(scene):
    err = errors(scene, scene["degraded"], DepthROIConfig())
    assert np.isfinite(err).all() and err.max() < 0.01, err


def test_known_radius_gives_the_same_answer(scene):
    auto = errors(scene, scene["z"], DepthROIConfig())
    known = errors(scene, scene["z"], DepthROIConfig(radius_m=RADIUS))
    assert known.max() < 0.008 and np.abs(auto - known).max() < 0.005


def test_without_the_surface_correction_the_point_is_a_radius_short(scene):
    err = errors(scene, scene["z"], DepthROIConfig(method="center", radius_m=0.0))
    assert np.all((err > 0.7 * RADIUS) & (err < 1.2 * RADIUS)), err


def test_surface_offset_is_the_sphere_profile():
    # Percentile p of depth over the disc rho <= f sits at rho² = p·f²: closed form.
    f = 0.85
    expected = 0.5 * (np.sqrt(1 - 0.05 * f * f) + np.sqrt(1 - 0.95 * f * f))
    assert surface_offset(DepthROIConfig()) == pytest.approx(expected, abs=1e-3)
    assert surface_offset(DepthROIConfig(method="max")) == pytest.approx(np.sqrt(1 - f * f), abs=1e-3)
    assert surface_offset(DepthROIConfig(method="center")) == 1.0


def test_roi_grows_when_its_depth_is_missing_and_never_leaves_the_box(scene):
    depth = scene["z"].copy()
    box = scene["boxes"][0]
    rows, cols = ellipse_roi(box, 0.85, depth.shape)
    depth[rows, cols] = np.nan  # the inner ROI lost all depth, the rim kept it
    found = roi_depth(box, depth, DepthROIConfig())
    assert found.roi_fraction == 1.0 and found.valid_pixels > 0
    # With no depth in the whole ellipse, NaN, not the table next to it.
    rows, cols = ellipse_roi(box, 1.0, depth.shape)
    depth[rows, cols] = np.nan
    point = depth_roi_point(box, depth, scene["cam"].intrinsics, DepthROIConfig())
    assert np.isnan(point).all()


def test_an_occluder_in_the_roi_gives_nan_not_a_wrong_point(scene):
    depth = scene["z"].copy()
    box = scene["boxes"][1]
    u0, v0, u1, v1 = box.astype(int)
    depth[v0:v1, u0:(u0 + u1) // 2] = 0.9  # a hand 1 m in front covers half the onion
    assert np.isnan(depth_roi_point(box, depth, scene["cam"].intrinsics, DepthROIConfig())).all()


def test_distortion_is_undone_before_deprojection():
    K = CameraIntrinsics(320, 240, 260.0, 260.0, 160.0, 120.0, (-0.3, 0.1, 0.0, 0.0, 0.0))
    centre = np.array([0.35, -0.2, 1.5])
    depth = np.full((240, 240 + 80), np.nan, np.float32)
    uc, vc = K.project(centre)
    box = [uc - 6, vc - 6, uc + 6, vc + 6]
    rows, cols = ellipse_roi(box, 1.0, depth.shape)
    depth[rows, cols] = centre[2]
    p = depth_roi_point(box, depth, K, DepthROIConfig(method="median", radius_m=0.0))
    np.testing.assert_allclose(p, centre, atol=1e-6)
    undistorted = dataclasses.replace(K, distortion=(0.0,) * 5)
    assert np.linalg.norm(depth_roi_point(box, depth, undistorted, DepthROIConfig(method="median", radius_m=0.0))
                          - centre) > 0.005


def test_no_valid_depth_is_one_clear_line():
    with pytest.raises(BadInputError, match="no valid pixel"):
        require_valid_depth(np.zeros((4, 4), np.float32), "rec.mcap cam_robot at 0 ns")
    with pytest.raises(BadInputError, match="registered"):
        localise_boxes([[0, 0, 2, 2]], np.ones((4, 4), np.float32), CameraIntrinsics(8, 8, 5, 5, 4, 4), np.eye(4))


def test_points_land_in_the_base_frame(scene):
    """Through a base frame that is not the world: T_base_camera = T_base_world·T_world_camera."""
    T_world_base = np.eye(4)
    T_world_base[:3, 3] = [0.1, -0.6, 0.7]
    T_base_camera = invert_transform(T_world_base) @ scene["cam"].T_world_camera
    points = localise_boxes(scene["boxes"], scene["z"], scene["cam"].intrinsics, T_base_camera)
    expected = transform_points(invert_transform(T_world_base), scene["centres"])
    assert np.linalg.norm(points - expected, axis=1).max() < 0.008


def test_fingers_in_a_minority_of_the_roi_are_cut_away_a_majority_occluder_is_not(scene):
    # An onion held in a hand: fingers 1 m in front over a third of its ROI. The
    # thesis ROI alone refuses it (spread); with majority_share its own depth layer,
    # most of the ROI, gives the centre. Over half covered, the occluder would be the
    # majority layer: the share asked for (0.6) leaves no layer, NaN.
    box = scene["boxes"][1]
    u0, v0, u1, v1 = box.astype(int)
    _, cols = ellipse_roi(box, 0.85, scene["z"].shape)
    held = DepthROIConfig(majority_share=0.6)

    def covered(share):
        depth = scene["z"].copy()
        depth[v0:v1 + 1, u0:int(np.quantile(cols, share)) + 1] = 0.9
        rows_, cols_ = ellipse_roi(box, 0.85, depth.shape)
        return depth, float(np.mean(depth[rows_, cols_] < 1.0))

    third, s = covered(0.3)
    assert 0.2 < s < 0.4
    assert np.isnan(depth_roi_point(box, third, scene["cam"].intrinsics, DepthROIConfig())).all()
    p = transform_points(scene["cam"].T_world_camera, depth_roi_point(box, third, scene["cam"].intrinsics, held))
    assert np.linalg.norm(p - scene["centres"][1]) < 0.01
    half, s = covered(0.5)
    assert 0.42 < s < 0.58
    assert np.isnan(depth_roi_point(box, half, scene["cam"].intrinsics, held)).all()
