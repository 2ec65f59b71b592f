"""Pose files, calibration YAML and `hrcdata calibrate hand-eye`: round trips and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from hrcdata.calibration.files import (Calibration, CameraCalibration, read_calibration, read_pose_file,
                                       write_calibration, write_pose_file)
from hrcdata.calibration.handeye import HandEyeData
from hrcdata.calibration.synthetic import pose_error, synthetic_hand_eye_scene
from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics

INTRINSICS = CameraIntrinsics(320, 240, 270.0, 270.0, 160.5, 118.5, (0.01, -0.02, 0.0, 0.0, 0.001))


def pose_file(tmp_path, setup="eye-to-hand", n=8, seed=0):
    scene = synthetic_hand_eye_scene(setup, n, seed)
    path = tmp_path / f"{setup}.json"
    write_pose_file(path, HandEyeData(setup, scene.pairs))
    return path, scene


def test_pose_file_round_trip(tmp_path):
    path, scene = pose_file(tmp_path)
    data = read_pose_file(path)
    assert data.setup == "eye-to-hand" and len(data.pairs) == len(scene.pairs)
    np.testing.assert_allclose(data.pairs[3].T_camera_target, scene.pairs[3].T_camera_target, atol=1e-12)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not JSON"),
    ('{"pairs": []}', '"setup" and "pairs"'),
    ('{"setup": "eye-on-head", "pairs": []}', "eye-in-hand"),
    ('{"setup": "eye-in-hand", "pairs": [{"T_base_gripper": [[1, 0], [0, 1]]}]}', "T_camera_target"),
    ('{"setup": "eye-in-hand", "pairs": [{"T_base_gripper": [[1, 0], [0, 1]], "T_camera_target": 1}]}', "4x4"),
])
def test_bad_pose_files_are_one_line(tmp_path, content, message):
    path = tmp_path / "poses.json"
    path.write_text(content)
    with pytest.raises(BadInputError, match=message) as err:
        read_pose_file(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_calibration_round_trip_keeps_camera_info(tmp_path):
    scene = synthetic_hand_eye_scene("eye-in-hand", 4, 0)
    calib = Calibration("panda_link0", {
        "wrist": CameraCalibration("eye-in-hand", scene.X, "tsai", {"reprojection_rms_mrad": 0.1}, INTRINSICS, "panda_hand"),
        "fixed": CameraCalibration("eye-to-hand", scene.Y, "park", {}),
    })
    path = write_calibration(tmp_path / "calib.yaml", calib)
    doc = yaml.safe_load(path.read_text())
    assert set(doc["cameras"]["wrist"]) >= {"T_gripper_camera", "method", "residuals", "K", "D", "R", "P", "width", "height"}
    assert "T_base_camera" in doc["cameras"]["fixed"] and "K" not in doc["cameras"]["fixed"]
    back = read_calibration(path)
    assert back.base_frame == "panda_link0"
    wrist = back.camera("wrist", INTRINSICS)
    np.testing.assert_allclose(wrist.transform, scene.X, atol=1e-12)
    assert wrist.intrinsics == INTRINSICS and wrist.gripper_frame == "panda_hand"


def test_calibration_for_another_camera_or_resolution_is_refused(tmp_path):
    scene = synthetic_hand_eye_scene("eye-to-hand", 4, 0)
    calib = Calibration("base", {"cam": CameraCalibration("eye-to-hand", scene.X, "tsai", {}, INTRINSICS)}, "c.yaml")
    with pytest.raises(BadInputError, match="640x480"):
        calib.camera("cam", CameraIntrinsics(640, 480, 540.0, 540.0, 320.0, 240.0))
    with pytest.raises(BadInputError, match="another camera"):
        calib.camera("cam", CameraIntrinsics(320, 240, 200.0, 200.0, 160.0, 120.0))
    with pytest.raises(BadInputError, match="no camera 'cam_x'"):
        calib.camera("cam_x")


def test_cli_writes_the_best_method_and_refuses_to_overwrite(tmp_path, capsys):
    path, scene = pose_file(tmp_path, "eye-to-hand", 10, seed=1)
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(path), "--out", str(out), "--camera", "cam_robot"]) == 0
    printed = capsys.readouterr().out
    assert all(m in printed for m in ("tsai", "park", "horaud", "andreff", "daniilidis", "robot_world_shah", "robot_world_li"))
    entry = read_calibration(out).camera("cam_robot")
    rot, trans = pose_error(entry.transform, scene.X)
    assert rot < 1e-4 and trans < 1e-6
    before = out.read_bytes()
    assert main(["calibrate", "hand-eye", str(path), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    # --update adds a second camera to the same file.
    wrist, _ = pose_file(tmp_path, "eye-in-hand", 10, seed=2)
    assert main(["calibrate", "hand-eye", str(wrist), "--out", str(out), "--camera", "wrist", "--update", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert set(read_calibration(out).cameras) == {"cam_robot", "wrist"}


def test_cli_bad_pose_file_leaves_nothing(tmp_path, capsys):
    scene = synthetic_hand_eye_scene("eye-in-hand", 2, 0)
    path = tmp_path / "two.json"
    path.write_text(json.dumps({"setup": "eye-in-hand", "pairs": [
        {"T_base_gripper": p.T_base_gripper.tolist(), "T_camera_target": p.T_camera_target.tolist()} for p in scene.pairs]}))
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "at least 3" in err
    assert list(tmp_path.iterdir()) == [path]
