"""The robot's senses in the closed loop (`hrcdata.perception.robot_senses`, the cell's
`robot_senses` hook, `hrcdata evaluate closed-loop --robot-view perception`): checked
against the simulator's truth of the same tick."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcdata.calibration.files import Calibration, CameraCalibration, write_calibration
from hrcdata.cli import main
from hrcdata.detectors.loading import load_detector
from hrcdata.geometry import invert_transform
from hrcdata.irl import closed_loop as CL
from hrcdata.irl.team_metrics import expert_tables
from hrcdata.irl.team_model import write_policy_model
from hrcdata.perception.robot_senses import (ROBOT_EYE_CAMERA, STAT_KEYS, PerceivedSenses, PerceivedSensesFactory,
                                           belt_region_distance, stats_text)
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.tasks.sorting.mdp import Prediction
from hrcdata.tasks.sorting.regions import BELT_TOP, BELT_Y, HUMAN_REGIONS

SIZE = dict(width=320, height=240)
QUIET = dict(passerby_rate_per_min=0.0, passerby_crossings_per_episode=0)


class TruthSenses:
    """The simulator's own senses, written out through the hook."""

    def watch(self, cell):
        pass

    def choose_onion(self, cell, sorter):
        onion = cell._choose_onion(sorter)
        if onion is None:
            return None, None
        return onion, int(Prediction.Bad if cell._blemish_visible(onion, sorter.regions.eye) else Prediction.Good)

    def inspect_verdict(self, cell, sorter):
        return int(Prediction.Bad if sorter.focus.shape.blemished else Prediction.Good)

    def human_contends(self, cell):
        return cell.human.contends()


def test_senses_that_read_the_truth_reproduce_the_cell_tick_for_tick():
    cfg = SortingCellConfig(width=16, height=12)
    with SortingCell(cfg, seed=2) as cell:
        plain = list(cell.run_task(40.0))
    with SortingCell(cfg, seed=2, robot_senses=TruthSenses()) as cell:
        hooked = list(cell.run_task(40.0))
    assert json.dumps(hooked) == json.dumps(plain)
    assert sum(t["agents"]["robot"]["action"] == "Inspect" for t in plain) > 0  # every hook was exercised


def test_belt_region_distance_is_zero_inside_and_euclidean_outside():
    inside = (0.0, 0.0, BELT_TOP + 0.5 * HUMAN_REGIONS.belt_region_height)
    assert belt_region_distance(inside) == 0.0
    above = (0.0, 0.0, BELT_TOP + HUMAN_REGIONS.belt_region_height + 0.2)
    assert belt_region_distance(above) == pytest.approx(0.2)
    beside_and_above = (0.0, BELT_Y[1] + 0.3, BELT_TOP + HUMAN_REGIONS.belt_region_height + 0.4)
    assert belt_region_distance(beside_and_above) == pytest.approx(0.5)


def _true_calibration(cell) -> Calibration:
    """cam_robot's true pose as a calibration: the senses' own error, without the rig's mount error."""
    T_base_camera = invert_transform(cell.robot.body.T_world_base) @ cell.cameras[ROBOT_EYE_CAMERA].T_world_camera
    return Calibration("panda_link0", {ROBOT_EYE_CAMERA: CameraCalibration("eye-to-hand", T_base_camera, "truth")})


@pytest.fixture(scope="module")
def detector():
    return load_detector("classical", None, True)


def test_one_frame_places_the_onions_and_the_glove_where_the_simulator_has_them(detector):
    with SortingCell(SortingCellConfig(**SIZE, **QUIET), seed=5) as cell:
        for _ in cell.run_task(3.0):
            pass
        for calibration, tolerance in ((_true_calibration(cell), 0.03), (None, 0.06)):
            senses = PerceivedSenses(detector, calibration=calibration)
            senses.watch(cell)
            onions = senses._onions()
            assert len(onions) >= 4
            present = [o for o in cell.onions if o.present]
            errors = [min(np.linalg.norm(o.position - seen.position) for o in present) for seen in onions]
            assert np.median(errors) < tolerance, (calibration is not None, np.round(errors, 3))
            gloves = [s for s in senses.seen if s.label == "glove" and np.isfinite(s.position).all()]
            assert gloves and np.linalg.norm(gloves[0].position - cell.human.body.tcp_position()) < 0.05


@pytest.fixture(scope="module")
def expert_model(tmp_path_factory):
    folder = tmp_path_factory.mktemp("senses") / "expert"
    write_policy_model(folder, expert_tables(), "table")
    return folder


def test_the_closed_loop_runs_on_the_robots_own_camera(expert_model):
    settings = CL.ClosedLoopSettings(episodes=1, seconds=15.0, seed=4, senses=PerceivedSensesFactory(), **SIZE)
    result = CL.evaluate(expert_model, settings, robots=("expert",))
    total = result["expert"]["total"]
    assert result["cell"] == SIZE and result["settings"]["robot_view"] == "perception"
    json.dumps(result)  # what --json prints
    assert "frames" in stats_text(total)
    assert total["seen_frames"] == 150  # one frame of cam_robot per tick
    assert total["seen_detects"] == total["seen_chosen"] + total["seen_none_seen"] >= 1
    assert total["seen_chosen"] >= 1
    assert total["seen_inspections_unseen"] <= total["seen_inspections"]
    # Its contention verdicts are counted tick by tick against the human's true one.
    assert 0 < total["seen_contention_ticks"] <= total["seen_frames"]
    assert total["seen_contention_wrong"] < 0.5 * total["seen_contention_ticks"]
    assert set(STAT_KEYS) <= {k[len("seen_"):] for k in total if k.startswith("seen_")}


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


def test_perception_options_without_perception_and_a_wrong_calibration_are_one_line(tmp_path, expert_model, capsys):
    base = ["evaluate", "closed-loop", str(expert_model), "--episodes", "1", "--seconds", "1"]
    assert main([*base, "--detector", "centernet"]) == 2
    assert "--robot-view perception" in _error_line(capsys)
    with SortingCell(SortingCellConfig(width=640, height=480), seed=0) as cell:
        calibration = _true_calibration(cell)
        intrinsics = cell.cameras[ROBOT_EYE_CAMERA].intrinsics
    entry = calibration.cameras[ROBOT_EYE_CAMERA]
    calibration.cameras[ROBOT_EYE_CAMERA] = CameraCalibration(entry.setup, entry.transform, "truth", intrinsics=intrinsics)
    path = write_calibration(tmp_path / "calib640.yaml", calibration)
    assert main([*base, "--robot-view", "perception", "--calibration", str(path)]) == 2
    assert "calibrated at 640x480" in _error_line(capsys)
    assert main([*base, "--robot-view", "perception", "--detector-weights", str(tmp_path / "none.pt")]) == 2
    _error_line(capsys)
