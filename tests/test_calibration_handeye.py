"""Hand-eye calibration against synthetic sessions with a known answer, both set-ups."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hrcdata.calibration.charuco import CharucoTarget, estimate_board_pose, project_corners
from hrcdata.calibration.handeye import (METHODS, SETUPS, HandEyeData, PosePair, loop_residuals, setup_unknowns,
                                         solve_all_methods, solve_method)
from hrcdata.calibration.synthetic import pose_error, synthetic_hand_eye_scene
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform, make_transform

CAMERA = CameraIntrinsics(640, 480, 610.0, 608.0, 318.0, 242.0)
TARGET = CharucoTarget()


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("method", METHODS)
def test_every_method_is_exact_without_noise(setup, method):
    scene = synthetic_hand_eye_scene(setup, 12, seed=3)
    result = solve_method(HandEyeData(setup, scene.pairs), method)
    rot, trans = pose_error(result.T_camera, scene.X)
    assert rot < 1e-4 and trans < 1e-6
    rot, trans = pose_error(result.T_target, scene.Y)
    assert rot < 1e-4 and trans < 1e-6
    assert result.residuals.reprojection_rms_mrad < 1e-5


def test_unknowns_are_named_per_setup():
    assert setup_unknowns("eye-in-hand") == ("T_gripper_camera", "T_base_target")
    assert setup_unknowns("eye-to-hand") == ("T_base_camera", "T_gripper_target")


def test_eye_to_hand_result_places_the_camera_in_the_base_frame():
    """Independent check of the frame bookkeeping: a board corner seen by the camera,
    mapped through T_base_camera, lands where the gripper carries it."""
    scene = synthetic_hand_eye_scene("eye-to-hand", 10, seed=5)
    T_base_camera = solve_all_methods(HandEyeData("eye-to-hand", scene.pairs))[0].T_camera
    corner = np.array([0.03, 0.03, 0.0, 1.0])
    for pair in scene.pairs:
        via_camera = T_base_camera @ pair.T_camera_target @ corner
        via_robot = pair.T_base_gripper @ scene.Y @ corner
        np.testing.assert_allclose(via_camera, via_robot, atol=1e-9)


def noisy_pairs(scene, corner_noise_px: float, seed: int) -> tuple[PosePair, ...]:
    """Each T_camera_target re-estimated by PnP from projected corners with pixel noise."""
    rng = np.random.default_rng(seed)
    pairs = []
    for pair in scene.pairs:
        seen = project_corners(TARGET, CAMERA, pair.T_camera_target, corner_noise_px, rng)
        pose = estimate_board_pose(seen, CAMERA)
        pairs.append(PosePair(pair.T_base_gripper, pose.T_camera_target))
    return tuple(pairs)


@pytest.mark.parametrize("setup", SETUPS)
def test_noise_gives_bounded_error_that_grows_with_the_noise(setup):
    scene = synthetic_hand_eye_scene(setup, 20, seed=11)
    errors = []
    for noise in (0.1, 1.0):
        best = solve_all_methods(HandEyeData(setup, noisy_pairs(scene, noise, seed=2)))[0]
        errors.append(pose_error(best.T_camera, scene.X))
    (rot_low, trans_low), (rot_high, trans_high) = errors
    # 0.1 px corner noise moves a 0.5-1 m board by well under a millimetre.
    assert rot_low < 0.1 and trans_low < 0.001
    assert rot_high < 2.0 and trans_high < 0.03
    assert trans_high > trans_low


def test_best_is_the_lowest_residual_and_residual_tracks_error():
    scene = synthetic_hand_eye_scene("eye-in-hand", 15, seed=4)
    data = HandEyeData("eye-in-hand", noisy_pairs(scene, 0.5, seed=9))
    results = solve_all_methods(data)
    scores = [r.residuals.ranking_score for r in results]
    assert scores == sorted(scores)
    assert all(np.isfinite(r.residuals.loo_reprojection_rms_mrad) for r in results)
    # A held-out pair is predicted no better than the pairs a method was fitted to.
    assert all(r.residuals.loo_reprojection_rms_mrad >= r.residuals.reprojection_rms_mrad for r in results)
    # The loop residual of the true answer is no better than the best fit's by much
    # (the fit minimises it), and a wrong X is far worse.
    truth = loop_residuals(data.A(), data.B(), scene.X, scene.Y).reprojection_rms_mrad
    best_fit = min(r.residuals.reprojection_rms_mrad for r in results)
    assert best_fit <= truth * 1.5
    wrong_X = scene.X @ make_transform(Rotation.from_euler("z", 5, degrees=True).as_matrix(), [0.01, 0, 0])
    assert loop_residuals(data.A(), data.B(), wrong_X, scene.Y).reprojection_rms_mrad > 5 * truth


def test_fewer_than_three_pairs_is_refused():
    scene = synthetic_hand_eye_scene("eye-in-hand", 2, seed=0)
    with pytest.raises(BadInputError, match="at least 3"):
        HandEyeData("eye-in-hand", scene.pairs, source="poses.json")


def test_rotations_about_one_axis_are_refused():
    X = make_transform(Rotation.from_euler("x", 30, degrees=True).as_matrix(), [0.05, 0, 0.1])
    Y = make_transform(None, [0.5, 0, 0])
    pairs = []
    for angle in (0, 20, 45, 70, 100):
        A = make_transform(Rotation.from_euler("z", angle, degrees=True).as_matrix(), [0.3, 0.1 * angle / 100, 0.4])
        pairs.append(PosePair(A, invert_transform(A @ X) @ Y))
    with pytest.raises(BadInputError, match="one axis"):
        HandEyeData("eye-in-hand", pairs)


def test_a_non_rigid_transform_is_refused():
    scene = synthetic_hand_eye_scene("eye-to-hand", 5, seed=0)
    bad = scene.pairs[2].T_camera_target.copy()
    bad[:3, :3] *= 1.1
    pairs = list(scene.pairs)
    pairs[2] = PosePair(pairs[2].T_base_gripper, bad)
    with pytest.raises(BadInputError, match="pair 2 T_camera_target"):
        HandEyeData("eye-to-hand", pairs)
