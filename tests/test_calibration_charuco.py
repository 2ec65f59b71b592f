"""ChArUco rendering, detection and intrinsics; two-camera ICP registration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hrcdata.calibration.charuco import (BoardDetector, CharucoTarget, calibrate_intrinsics, estimate_board_pose,
                                         project_corners, render_board)
from hrcdata.calibration.extrinsics import BoardView, TransformTree, hand_eye_data_from_views
from hrcdata.calibration.registration import point_cloud_from_depth, register_point_clouds
from hrcdata.calibration.synthetic import look_at, pose_error, synthetic_hand_eye_scene
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform, make_transform, transform_points
from hrcdata.types import Transform

TARGET = CharucoTarget()
# A distorted 320x240 camera: the renderer's truth the calibration must recover.
CAMERA = CameraIntrinsics(320, 240, 300.0, 298.0, 161.5, 118.0, (-0.15, 0.06, 0.0, 0.0, 0.0))


def views(n, seed):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        R = Rotation.from_euler("xyz", [rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-30, 30)],
                                degrees=True).as_matrix()
        centre = np.array([0.105, 0.075, 0.0])
        poses.append(make_transform(R, np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07),
                                                 rng.uniform(0.3, 0.45)]) - R @ centre))
    return poses


def test_rendered_board_is_detected_where_it_projects():
    T = views(1, 0)[0]
    image = render_board(TARGET, CAMERA, T, noise_std=2.0, rng=np.random.default_rng(0))
    found = BoardDetector(TARGET).detect(image)
    expected = project_corners(TARGET, CAMERA, T)
    assert found is not None and len(found.ids) >= 20
    truth = dict(zip(expected.ids.tolist(), expected.image_points))
    offsets = [np.linalg.norm(p - truth[i]) for i, p in zip(found.ids, found.image_points)]
    assert np.median(offsets) < 0.15
    pose = estimate_board_pose(found, CAMERA)
    rot, trans = pose_error(pose.T_camera_target, T)
    assert rot < 0.5 and trans < 0.002


def test_intrinsics_from_rendered_views_match_the_renderer():
    images = [render_board(TARGET, CAMERA, T, noise_std=1.5, rng=np.random.default_rng(k)) for k, T in enumerate(views(14, 1))]
    result = calibrate_intrinsics(images, TARGET)
    k = result.intrinsics
    assert result.views_used == 14 and result.reprojection_rms_px < 0.3
    assert abs(k.fx / CAMERA.fx - 1) < 0.01 and abs(k.fy / CAMERA.fy - 1) < 0.01
    # The principal point is the least determined intrinsic (it trades off against
    # tangential distortion): about 1 % of the image.
    assert abs(k.cx - CAMERA.cx) < 3.0 and abs(k.cy - CAMERA.cy) < 3.0
    assert abs(k.distortion[0] - CAMERA.distortion[0]) < 0.03


def test_intrinsics_without_the_board_is_one_line():
    blank = [np.full((240, 320), 128, np.uint8)] * 4
    with pytest.raises(BadInputError, match="found in 0 of 4 images"):
        calibrate_intrinsics(blank, TARGET)


def test_views_become_pose_pairs_and_a_board_never_seen_is_refused():
    scene = synthetic_hand_eye_scene("eye-in-hand", 4, seed=2)
    camera = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    seen = [BoardView(p.T_base_gripper, render_board(TARGET, camera, p.T_camera_target)) for p in scene.pairs]
    data = hand_eye_data_from_views(seen, "eye-in-hand", TARGET, camera)
    assert len(data.pairs) == 4
    for got, true in zip(data.pairs, scene.pairs):
        assert pose_error(got.T_camera_target, true.T_camera_target)[1] < 0.003
    blank = [BoardView(p.T_base_gripper, np.full((480, 640), 90, np.uint8)) for p in scene.pairs]
    with pytest.raises(BadInputError, match="seen in none of 4 views"):
        hand_eye_data_from_views(blank, "eye-in-hand", TARGET, camera, where="calib.mcap cam_wrist")


def test_transform_tree_chains_static_transforms():
    T_world_base = make_transform(Rotation.from_euler("z", 90, degrees=True).as_matrix(), [0, -0.6, 0.7])
    T_world_cam = look_at([1, 1, 2], [0, 0, 0.8])
    tree = TransformTree([Transform("world", "panda_link0", T_world_base), Transform("world", "cam_optical", T_world_cam)])
    np.testing.assert_allclose(tree.lookup("panda_link0", "cam_optical"), invert_transform(T_world_base) @ T_world_cam,
                               atol=1e-12)
    with pytest.raises(BadInputError, match="no frame 'cam_x'"):
        tree.lookup("panda_link0", "cam_x")


def test_icp_recovers_the_relative_pose_of_two_views():
    """A floor, two walls and a few boxes, seen as depth by two cameras facing each
    other; the relative pose is found from a guess 3 deg and 4 cm off."""
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(-1, 1, 6000), rng.uniform(-1, 1, 6000), np.zeros(6000)])
    wall_x = np.column_stack([np.full(3000, -1.0), rng.uniform(-1, 1, 3000), rng.uniform(0, 1, 3000)])
    wall_y = np.column_stack([rng.uniform(-1, 1, 3000), np.full(3000, 1.0), rng.uniform(0, 1, 3000)])
    boxes = [c + rng.uniform(-0.1, 0.1, (800, 3)) * [1, 1, 2] for c in ([0.2, 0.1, 0.2], [-0.4, 0.5, 0.2], [0.5, -0.5, 0.2])]
    world = np.vstack([floor, wall_x, wall_y, *boxes])
    T_world_a = look_at([1.5, -1.5, 1.6], [0, 0, 0.3])
    T_world_b = look_at([-1.6, -1.4, 1.7], [0, 0.1, 0.3])
    cloud_a = transform_points(invert_transform(T_world_a), world) + rng.normal(scale=0.002, size=world.shape)
    cloud_b = transform_points(invert_transform(T_world_b), world) + rng.normal(scale=0.002, size=world.shape)
    T_a_b = invert_transform(T_world_a) @ T_world_b
    guess = T_a_b @ make_transform(Rotation.from_euler("xyz", [2, -2, 1], degrees=True).as_matrix(), [0.03, -0.02, 0.02])
    result = register_point_clouds(cloud_b, cloud_a, guess, voxel_m=0.02)
    rot, trans = pose_error(result.T_target_source, T_a_b)
    assert rot < 0.2 and trans < 0.005
    assert result.fitness > 0.9 and result.inlier_rmse_m < 0.01


def test_point_cloud_from_depth_of_a_plane():
    K = CameraIntrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    depth = np.full((48, 64), 1.5, np.float32)
    depth[:5] = np.nan
    points = point_cloud_from_depth(depth, K, stride=1)
    assert len(points) == 43 * 64 and np.allclose(points[:, 2], 1.5)
