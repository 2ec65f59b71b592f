"""The hand-eye calibration run in the assembly cell's rig (`hrcdata record calibration
--rig assembly-cell` -> `hrcdata calibrate hand-eye`), held against the assembly cell
itself and the simulator's ground truth; part poses placed through that calibration by
the extraction's perception; and a calibration of other cameras refused in one line.

Recorded, not planned only: one short run (4 poses per camera, 320x240, 2 frames a
second, each pose held 2 frames) is recorded once for the module and calibrated."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.calibration.files import Calibration, CameraCalibration, read_calibration, write_calibration
from hrcdata.calibration.recorded import true_camera_extrinsic
from hrcdata.calibration.synthetic import pose_error
from hrcdata.cli import main
from hrcdata.geometry import invert_transform
from hrcdata.recording.reader import Recording
from hrcdata.sim.cells.assembly.config import CAMERA_NAMES as ASSEMBLY_CAMERAS
from hrcdata.sim.cells.calibration.config import AssemblyCalibrationCellConfig, CalibrationCellConfig
from hrcdata.sim.cells.sorting.config import CAMERA_NAMES as SORTING_CAMERAS

SMALL = ["--width", "320", "--height", "240"]


def test_calibration_cell_builds_the_assembly_cells_cameras_and_mount_errors():
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.config import AssemblyCellConfig
    from hrcdata.sim.cells.calibration.cell import CalibrationCell

    size = dict(width=64, height=48, rig_seed=5)
    with AssemblyCell(AssemblyCellConfig(**size), seed=0) as cell, \
            CalibrationCell(AssemblyCalibrationCellConfig(poses=3, **size), seed=1) as calibration:
        assert calibration.camera_names == cell.camera_names == ASSEMBLY_CAMERAS
        assert np.allclose(calibration.arm.T_world_base, cell.T_world_base())
        for name in ASSEMBLY_CAMERAS:
            a, c = cell.rig.cameras[name], calibration.rig.cameras[name]
            # The true mount, the published one (what /tf_static says) and the lens: one rig.
            assert np.allclose(c.T_world_camera, a.T_world_camera, atol=1e-12)
            assert np.allclose(calibration.rig.published_pose(name), cell.rig.published_pose(name), atol=1e-12)
            assert c.intrinsics == a.intrinsics
            # ... and the mount error is there to be calibrated (1 degree, 4 mm by default).
            rot, trans = pose_error(cell.rig.published_pose(name), a.T_world_camera)
            assert rot == pytest.approx(1.0, rel=1e-3) and trans == pytest.approx(0.004, rel=1e-2)
        static = {(t.parent, t.child): t.matrix for t in cell.static_transforms()}
        for t in calibration.static_transforms():
            assert np.allclose(t.matrix, static[(t.parent, t.child)], atol=1e-12)
        # Every planned pose holds the board above the bench, for a camera of this rig.
        assert {p.camera for p in calibration.plan} == set(ASSEMBLY_CAMERAS)
    # The default stays the sorting rig's.
    assert CalibrationCellConfig().camera_names == SORTING_CAMERAS
    assert AssemblyCalibrationCellConfig(setup="eye-in-hand").camera_names == ("cam_wrist",)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A short eye-to-hand run in the assembly rig (rig seed 0) and its calibration YAML."""
    root = tmp_path_factory.mktemp("assembly_calibration")
    assert main(["record", "calibration", "--rig", "assembly-cell", "--poses", "4", *SMALL, "--fps", "2",
                 "--hold-frames", "2", "--seed", "3", "--out", str(root / "rec"), "--quiet"]) == 0
    recording = root / "rec" / "assembly-calibration_3_000.mcap"
    out = root / "calib.yaml"
    assert main(["calibrate", "hand-eye", str(recording), "--out", str(out), "--quiet"]) == 0
    return recording, out


def test_a_short_assembly_calibration_run_calibrates_its_cameras_near_the_truth(calibrated):
    recording, yaml_path = calibrated
    calibration = read_calibration(yaml_path)
    with Recording(recording) as rec:
        intrinsics = rec.intrinsics
        static = {t.child: t.matrix for t in rec.static_transforms()}
    assert set(calibration.cameras) == set(ASSEMBLY_CAMERAS)
    T_base_world = invert_transform(static["panda_link0"])
    for name in ASSEMBLY_CAMERAS:
        entry = calibration.camera(name, intrinsics[name])
        assert entry.setup == "eye-to-hand"
        key, truth = true_camera_extrinsic(recording, name)
        assert key == "T_base_camera"
        rot, trans = pose_error(entry.transform, truth)
        published_rot, _ = pose_error(T_base_world @ static[f"{name}_color_optical_frame"], truth)
        # 4 poses at 320x240: loose bounds (15 poses at 640x480: BENCHMARKS.md), but the
        # rotation, which moves a part 1 m away most, well inside the published mount's 1 degree.
        assert rot < 0.7 and rot < 0.75 * published_rot, (name, rot, trans)
        assert trans < 0.015, (name, rot, trans)


@pytest.fixture(scope="module")
def assembly_recording(tmp_path_factory):
    """Three frames of the assembly cell at the calibration's size and rig seed."""
    out = tmp_path_factory.mktemp("assembly_rec")
    assert main(["record", "assembly", "--episodes", "1", "--seconds", "0.3", *SMALL, "--seed", "5", "--out",
                 str(out), "--quiet"]) == 0
    return out / "assembly_5_000.mcap"


def _part_errors_mm(recording, calibration) -> np.ndarray:
    """Base-frame position errors of every part the extraction's perception places, through
    `calibration` (None: /tf_static), against the recording's ground truth."""
    from hrcdata.perception.assembly import AssemblyPerception
    from hrcdata.rigs.resolve import resolve_rig
    from hrcdata.tasks import task_spec

    with Recording(recording) as rec:
        T_base_world = invert_transform(next(t.matrix for t in rec.static_transforms() if t.child == "panda_link0"))
        truth = {g.stamp_ns: {p["id"]: np.asarray(p["T_world_part"]) for p in g.data}
                 for g in rec.groundtruth(["parts"])}
        frames = AssemblyPerception(task_spec("assembly"), calibration=calibration).scene_frames(
            rec, resolve_rig(rec).spec)
    errors = [1000 * np.linalg.norm(position - (T_base_world @ truth[f.stamp_ns][part])[:3, 3])
              for f in frames for part, position in f.parts.items()]
    return np.asarray(errors)


def test_extraction_places_the_parts_through_the_calibration(calibrated, assembly_recording, tmp_path):
    _, yaml_path = calibrated
    through_calibration = _part_errors_mm(assembly_recording, str(yaml_path))
    through_tf_static = _part_errors_mm(assembly_recording, None)
    assert len(through_calibration) == len(through_tf_static) >= 6
    # The published mounts' 1 degree puts the parts ~2 cm off; the calibration takes most of it out.
    assert np.median(through_calibration) < 0.7 * np.median(through_tf_static), \
        (np.median(through_calibration), np.median(through_tf_static))
    assert np.median(through_calibration) < 15.0
    # `extract --calibration` takes it (and says so in the dataset's provenance).
    from hrcdata.datasets.trajectories import TrajectoryDataset

    out = tmp_path / "ds"
    assert main(["extract", str(assembly_recording), "--calibration", str(yaml_path), "--out", str(out), "--quiet"]) == 0
    assert TrajectoryDataset.read(out).meta.provenance["options"]["calibration"] == str(yaml_path)


def test_a_calibration_of_other_cameras_is_refused_in_one_line(assembly_recording, tmp_path, capsys):
    # The sorting rig's cameras (cam_overhead is in both rigs; cam_front is not in that file).
    wrong = tmp_path / "sorting.yaml"
    write_calibration(wrong, Calibration("panda_link0", {name: CameraCalibration("eye-to-hand", np.eye(4), "refined", {})
                                                         for name in SORTING_CAMERAS}))
    out = tmp_path / "ds"
    capsys.readouterr()
    assert main(["extract", str(assembly_recording), "--calibration", str(wrong), "--out", str(out), "--quiet"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hrcdata: error:")]
    # The recording's one line (which file, which camera, what to do), then the batch's verdict.
    assert len(errors) == 2 and "Traceback" not in "".join(errors)
    assert str(assembly_recording) in errors[0] and str(wrong) in errors[0]
    assert "no camera 'cam_front'" in errors[0] and "pass the right calibration file" in errors[0]
    assert "nothing written" in errors[1]
    assert not out.exists()
