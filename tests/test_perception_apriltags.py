"""Part poses from AprilTags: against a rendered known pose, OpenCV's solvePnP as the
cross-check of pycolmap's estimate, the depth refinement, the base frame through a
calibration, and bad input as one line."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, invert_transform
from hrcdata.perception.apriltags import (PartPoseConfig, TagDetections, TagDetector, estimate_part_poses, perceive_parts,
                                          require_parts, rotation_error_deg)
from hrcdata.perception.tag_layout import TagLayout

CAMERA = "cam_front"


@pytest.fixture(scope="module")
def rendered():
    """One default-resolution frame of the assembly cell (seed 12: a support and a leg
    on the base), with the truth of every part in the camera's frame."""
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.config import GOAL_POSES, AssemblyCellConfig, assembly_rig

    config = AssemblyCellConfig(cameras=CAMERA)
    with AssemblyCell(config, seed=12) as cell:
        for name in ("support_2", "leg_2"):
            cell.set_part_pose(name, GOAL_POSES[name], "placed")
        tick = cell.step()
        frame = tick.cameras[CAMERA]
        T_camera_world = invert_transform(frame.T_world_camera)
        truth = {p["id"]: T_camera_world @ np.asarray(p["T_world_part"]) for p in tick.groundtruth["parts"]}
        yield {"frame": frame, "truth": truth, "layout": TagLayout.from_dict(cell.tag_layout(), "the cell's layout"),
               "rig": assembly_rig(config), "T_base_world": invert_transform(cell.T_world_base()),
               "T_world_camera_published": np.asarray(tick.groundtruth["cameras"][CAMERA]["T_world_camera_published"])}


def _errors(T, T_true):
    return 1000 * float(np.linalg.norm(T[:3, 3] - T_true[:3, 3])), rotation_error_deg(T, T_true)


def test_pose_of_every_part_against_the_rendered_pose(rendered):
    frame, layout = rendered["frame"], rendered["layout"]
    detections = TagDetector().detect(frame.color)
    assert len(detections) >= 10
    poses = estimate_part_poses(detections, layout, frame.intrinsics, frame.depth_mm / 1000.0)
    # Every part a tag of which is seen gets a pose (support_2 hides its tags under leg_2 here).
    assert set(poses) == {layout.part_of(i) for i in detections.ids} and len(poses) >= 4
    for part, pose in poses.items():
        position_mm, rotation_deg = _errors(pose.T_camera_part, rendered["truth"][part])
        assert position_mm < 5.0 and rotation_deg < 2.0, (part, position_mm, rotation_deg, pose.tag_ids)
        assert pose.depth_pixels > 0 and pose.reprojection_px < 1.5


def test_solvepnp_agrees_with_pycolmap(rendered):
    # OpenCV's iterative solvePnP on the same corners (distorted pixels with K and D),
    # started from nothing, must find the pose pycolmap's RANSAC + refinement found.
    frame, layout = rendered["frame"], rendered["layout"]
    K = frame.intrinsics
    detections = TagDetector().detect(frame.color)
    poses = estimate_part_poses(detections, layout, K, None, PartPoseConfig(depth=False))
    checked = 0
    for part, pose in poses.items():
        if len(pose.tag_ids) < 2:
            continue
        rows = [list(detections.ids).index(i) for i in pose.tag_ids]
        object_points = np.concatenate([layout.parts[part][i] for i in pose.tag_ids])
        image_points = detections.corners[rows].reshape(-1, 2)
        ok, rvec, tvec = cv2.solvePnP(object_points, image_points, K.K, np.asarray(K.distortion), flags=cv2.SOLVEPNP_SQPNP)
        assert ok
        ok, rvec, tvec = cv2.solvePnP(object_points, image_points, K.K, np.asarray(K.distortion), rvec, tvec,
                                      useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        position_mm, rotation_deg = _errors(T, pose.T_camera_part)
        assert position_mm < 1.0 and rotation_deg < 0.2, (part, position_mm, rotation_deg)
        checked += 1
    assert checked >= 3


def test_depth_refinement_brings_the_distance_in(rendered):
    frame, layout = rendered["frame"], rendered["layout"]
    detections = TagDetector().detect(frame.color)
    with_depth = estimate_part_poses(detections, layout, frame.intrinsics, frame.depth_mm / 1000.0)
    without = estimate_part_poses(detections, layout, frame.intrinsics, None)
    err = {k: [_errors(p[part].T_camera_part, rendered["truth"][part])[0] for part in p]
           for k, p in (("depth", with_depth), ("none", without))}
    assert np.median(err["depth"]) < np.median(err["none"])


def test_base_frame_through_a_calibration(rendered):
    from hrcdata.calibration.files import Calibration, CameraCalibration
    from hrcdata.tasks import task_spec

    frame, truth = rendered["frame"], rendered["truth"]
    T_base_camera = rendered["T_base_world"] @ frame.T_world_camera   # a perfect calibration
    calibration = Calibration("panda_link0", {CAMERA: CameraCalibration("eye-to-hand", T_base_camera, "test",
                                                                        intrinsics=frame.intrinsics)}, source="calib.yaml")
    seen = perceive_parts(frame.color, frame.depth_mm / 1000.0, CAMERA, frame.intrinsics, task=task_spec("assembly"),
                          rig=rendered["rig"], layout=rendered["layout"], calibration=calibration)
    assert seen.base_frame == "panda_link0" and not seen.completion_tag_seen
    for part, T in seen.T_base_part.items():
        error_mm = 1000 * np.linalg.norm(T[:3, 3] - (T_base_camera @ truth[part])[:3, 3])
        assert error_mm < 10.0, (part, error_mm)


def test_no_tag_in_view_gives_no_pose_and_a_one_line_error(rendered):
    frame, layout = rendered["frame"], rendered["layout"]
    blank = np.full_like(frame.color, 120)
    detections = TagDetector().detect(blank)
    assert len(detections) == 0
    poses = estimate_part_poses(detections, layout, frame.intrinsics, frame.depth_mm / 1000.0)
    assert poses == {}
    with pytest.raises(BadInputError) as err:
        require_parts(poses, ["leg_1"], f"{CAMERA} frame 0")
    assert str(err.value) == f"{CAMERA} frame 0: no tag of leg_1 in view; nothing to estimate its pose from"


def test_a_calibration_for_another_camera_is_refused_in_one_line(rendered):
    from hrcdata.calibration.files import Calibration, CameraCalibration
    from hrcdata.tasks import task_spec

    frame = rendered["frame"]
    k = frame.intrinsics
    other = CameraIntrinsics(k.width, k.height, k.fx * 1.3, k.fy * 1.3, k.cx, k.cy)
    calibration = Calibration("panda_link0", {CAMERA: CameraCalibration("eye-to-hand", np.eye(4), "test",
                                                                        intrinsics=other)}, source="other.yaml")
    args = dict(task=task_spec("assembly"), rig=rendered["rig"], layout=rendered["layout"])
    with pytest.raises(BadInputError) as err:
        perceive_parts(frame.color, None, CAMERA, k, calibration=calibration, **args)
    assert "another camera's calibration" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(BadInputError, match="has no camera 'cam_wrist'"):
        perceive_parts(frame.color, None, "cam_wrist", k, T_base_camera=np.eye(4), **args)
    with pytest.raises(BadInputError, match="are not objects of the sorting task"):
        perceive_parts(frame.color, None, CAMERA, k, T_base_camera=np.eye(4), task=task_spec("sorting"),
                       rig=rendered["rig"].__class__(**{**rendered["rig"].__dict__, "task": "sorting"}),
                       layout=rendered["layout"])


def test_bad_layouts_are_one_line():
    square = [[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]]
    with pytest.raises(BadInputError, match="not a square"):
        TagLayout.from_dict({"parts": {"leg_1": {"3": [[0, 0, 0], [0.05, 0, 0], [0.05, 0.09, 0], [0, 0.05, 0]]}}})
    with pytest.raises(BadInputError, match="tag 3 is listed twice"):
        TagLayout.from_dict({"parts": {"leg_1": {"3": square}, "leg_2": {"3": square}}})
    with pytest.raises(BadInputError, match="not an AprilTag dictionary"):
        TagLayout.from_dict({"family": "DICT_4X4_50", "parts": {"leg_1": {"3": square}}})
    layout = TagLayout.from_dict({"parts": {"leg_1": {"3": square}}, "completion_tag": 200})
    assert TagLayout.from_dict(layout.to_dict()).to_dict() == layout.to_dict()
    with pytest.raises(BadInputError, match="an RGB or grey uint8 image"):
        TagDetector().detect(np.zeros((4, 4, 3), np.float32))
    assert len(TagDetections(np.zeros(0), np.zeros((0, 4, 2)))) == 0
