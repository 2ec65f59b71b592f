"""The recorded calibration path end to end (record calibration -> calibrate hand-eye),
checked against the simulator's ground truth, and the hand-eye solvers' failure paths."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from hrcdata.calibration import handeye
from hrcdata.calibration.charuco import BoardDetector, CharucoTarget
from hrcdata.calibration.files import read_calibration
from hrcdata.calibration.handeye import HandEyeData, PosePair, calibrate_hand_eye
from hrcdata.calibration.recorded import true_camera_extrinsic
from hrcdata.calibration.synthetic import pose_error, synthetic_hand_eye_scene
from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.geometry import invert_transform, make_transform
from hrcdata.recording.reader import Recording
from hrcdata.sim.cells.calibration.config import BOARDS
from hrcdata.sim.cells.sorting.config import CAMERA_NAMES
from hrcdata.sim.rig import draw_rig_errors

POSES = 5


@pytest.fixture(scope="module")
def wrist_recording(tmp_path_factory):
    """An eye-in-hand calibration run at 320x240 with few poses (~45 frames)."""
    out = tmp_path_factory.mktemp("calibration") / "rec"
    assert main(["record", "calibration", "--setup", "eye-in-hand", "--poses", str(POSES), "--width", "320",
                 "--height", "240", "--move-seconds", "0.5", "--hold-frames", "2", "--seed", "3", "--out", str(out),
                 "--quiet"]) == 0
    return out / "calibration_3_000.mcap"


def test_rendered_board_is_detected_where_the_truth_puts_it(wrist_recording):
    board = BOARDS["eye-in-hand"]
    target = CharucoTarget(board.squares_x, board.squares_y, board.square_m, board.marker_m, board.dictionary)
    detector = BoardDetector(target)
    with Recording(wrist_recording) as recording:
        truth = {}
        for g in recording.groundtruth(["cameras", "board", "pose"]):
            truth.setdefault(g.stamp_ns, {})[g.key] = g.data
        offsets, held = [], 0
        for synced in recording.frames():
            t = truth[synced.stamp_ns]
            if not t["pose"]["still"]:
                continue
            held += 1
            frame = synced.frames["cam_wrist"]
            found = detector.detect(frame.color)
            assert found is not None
            T_camera_board = invert_transform(np.asarray(t["cameras"]["cam_wrist"]["T_world_camera"])) \
                @ np.asarray(t["board"]["T_world_board"])
            uv, _ = cv2.projectPoints(found.object_points, cv2.Rodrigues(T_camera_board[:3, :3])[0],
                                      T_camera_board[:3, 3], frame.intrinsics.K, np.asarray(frame.intrinsics.distortion))
            offsets.append(found.image_points - uv.reshape(-1, 2))
    assert held == POSES * 2
    offsets = np.concatenate(offsets)
    # Sub-pixel agreement with the truth, with no bias (a wrong principal point or
    # texture mapping would shift every corner alike).
    assert np.sqrt(np.mean(np.sum(offsets ** 2, axis=1))) < 0.8
    assert np.abs(offsets.mean(axis=0)).max() < 0.25


def test_recorded_calibration_end_to_end(wrist_recording, tmp_path, capsys):
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(wrist_recording), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"{POSES} still poses" in printed and "refined" in printed
    calibration = read_calibration(out)
    with Recording(wrist_recording) as recording:
        intrinsics = recording.intrinsics["cam_wrist"]
    # The YAML names the recording's camera, with its camera_info; a recording of
    # that camera is accepted by it.
    entry = calibration.camera("cam_wrist", intrinsics)
    assert entry.setup == "eye-in-hand" and entry.gripper_frame == "panda_hand"
    assert np.allclose(entry.intrinsics.K, intrinsics.K) and entry.intrinsics.distortion == intrinsics.distortion
    assert set(yaml.safe_load(out.read_text())["cameras"]["cam_wrist"]) >= {"T_gripper_camera", "K", "D", "R", "P",
                                                                            "width", "height", "method", "residuals"}
    key, truth = true_camera_extrinsic(wrist_recording, "cam_wrist")
    assert key == "T_gripper_camera"
    # The published mount is 4 mm / 1 degree off the truth; 5 poses at 320x240 get well within it.
    rot, trans = pose_error(entry.transform, truth)
    assert rot < 1.0 and trans < 0.012
    published = read_published_wrist_mount(wrist_recording)
    assert pose_error(entry.transform, truth)[0] < pose_error(published, truth)[0]


def read_published_wrist_mount(path):
    with Recording(path) as recording:
        return next(tf.matrix for tf in recording.static_transforms() if tf.child == "cam_wrist_color_optical_frame")


def test_board_never_seen_is_one_line(wrist_recording, tmp_path, capsys):
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(wrist_recording), "--out", str(out), "--board-dictionary",
                 "DICT_6X6_250"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "seen in none" in err
    assert not out.exists()


def test_too_few_pairs_is_one_line(wrist_recording, tmp_path, capsys):
    out = tmp_path / "calib.yaml"
    # Every board pose rejected: no pairs at all.
    assert main(["calibrate", "hand-eye", str(wrist_recording), "--out", str(out), "--max-reprojection", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no camera could be calibrated" in err and "reproject worse" in err
    assert not out.exists()


def test_calibration_rig_keeps_the_sorting_rigs_cameras():
    sorting = draw_rig_errors(7, CAMERA_NAMES, 1.0, 0.004, 1.0)
    calibration = draw_rig_errors(7, (*CAMERA_NAMES, "cam_wrist"), 1.0, 0.004, 1.0)
    for name in CAMERA_NAMES:
        assert sorting[0][name] == calibration[0][name]
        assert np.array_equal(sorting[1][name], calibration[1][name])


# ----------------------------------------------------------------------------- failure paths
def test_pose_file_with_nan_is_one_line(tmp_path, capsys):
    scene = synthetic_hand_eye_scene("eye-to-hand", 6, seed=0)
    pairs = [{"T_base_gripper": p.T_base_gripper.tolist(), "T_camera_target": p.T_camera_target.tolist()}
             for p in scene.pairs]
    pairs[2]["T_camera_target"][0][3] = float("nan")
    path = tmp_path / "poses.json"
    path.write_text(json.dumps({"setup": "eye-to-hand", "pairs": pairs}))  # writes NaN, as Python's json does
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pair 2" in err and "NaN" in err
    assert not out.exists()


def _patched_hand_eye(monkeypatch, failures: dict):
    """cv2.calibrateHandEye as handeye calls it, with `failures`: method flag ->
    an exception to raise or a translation to answer."""
    original = cv2.calibrateHandEye

    def fake(*args, method):
        what = failures.get(method)
        if isinstance(what, BaseException):
            raise what
        R, t = original(*args, method=method)
        return (R, np.full((3, 1), what)) if what is not None else (R, t)

    monkeypatch.setattr(handeye.cv2, "calibrateHandEye", fake)


def test_a_solver_that_raises_or_answers_nonsense_is_skipped(monkeypatch):
    scene = synthetic_hand_eye_scene("eye-in-hand", 8, seed=5)
    _patched_hand_eye(monkeypatch, {cv2.CALIB_HAND_EYE_PARK: np.linalg.LinAlgError("Singular matrix"),
                                    cv2.CALIB_HAND_EYE_TSAI: cv2.error("bad motions"),
                                    cv2.CALIB_HAND_EYE_HORAUD: 50.0, cv2.CALIB_HAND_EYE_ANDREFF: np.nan})
    solution = calibrate_hand_eye(HandEyeData("eye-in-hand", scene.pairs))
    assert "LinAlgError" in solution.skipped["park"] and "error" in solution.skipped["tsai"]
    assert "implausible" in solution.skipped["horaud"] and "non-finite" in solution.skipped["andreff"]
    methods = {r.method for r in solution.results}
    assert not methods & {"park", "tsai", "horaud", "andreff"}
    assert {"daniilidis", "robot_world_shah", "refined"} <= methods
    rot, trans = pose_error(solution.best.T_camera, scene.X)
    assert rot < 1e-4 and trans < 1e-6


def test_no_usable_method_is_one_line(monkeypatch):
    scene = synthetic_hand_eye_scene("eye-to-hand", 6, seed=1)
    _patched_hand_eye(monkeypatch, {flag: np.linalg.LinAlgError("Singular matrix")
                                    for flag in handeye.HAND_EYE_METHODS.values()})
    monkeypatch.setattr(handeye.cv2, "calibrateRobotWorldHandEye", lambda *a, method: (_ for _ in ()).throw(
        cv2.error("no")))
    with pytest.raises(BadInputError, match="no hand-eye method gave a usable answer") as err:
        calibrate_hand_eye(HandEyeData("eye-to-hand", scene.pairs))
    assert "\n" not in str(err.value) and "park: LinAlgError" in str(err.value)


def test_left_out_residual_matches_a_brute_force_refit():
    scene = synthetic_hand_eye_scene("eye-to-hand", 7, seed=2)
    rng = np.random.default_rng(0)
    pairs = tuple(PosePair(p.T_base_gripper, p.T_camera_target @ make_transform(
        cv2.Rodrigues(rng.normal(scale=2e-3, size=3))[0], rng.normal(scale=1e-3, size=3))) for p in scene.pairs)
    data = HandEyeData("eye-to-hand", pairs)
    squared = []
    for i in range(len(pairs)):
        fold = HandEyeData("eye-to-hand", pairs[:i] + pairs[i + 1:])
        fit = handeye.solve_method(fold, "park")
        held = handeye.loop_residuals([data.A()[i]], [data.B()[i]], fit.T_camera, fit.T_target)
        squared.append(held.reprojection_rms_mrad ** 2)
    assert handeye.leave_one_out_rms_mrad(data, "park") == pytest.approx(np.sqrt(np.mean(squared)), rel=1e-9)
    park = next(r for r in calibrate_hand_eye(data).results if r.method == "park")
    # Predicting a pair it was not fitted to is harder than fitting it.
    assert park.residuals.loo_reprojection_rms_mrad > park.residuals.reprojection_rms_mrad
