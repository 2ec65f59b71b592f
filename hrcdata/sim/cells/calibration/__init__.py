"""The hand-eye calibration cell: `config` (light: set-ups, boards, knobs) and `cell`
(the PyBullet run)."""

from hrcdata.sim.cells.calibration.config import BOARDS, SETUPS, WRIST_CAMERA, BoardSpec, CalibrationCellConfig

__all__ = ["BOARDS", "SETUPS", "WRIST_CAMERA", "BoardSpec", "CalibrationCellConfig"]
