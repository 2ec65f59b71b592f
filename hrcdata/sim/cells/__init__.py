"""The registry of simulated work cells, and what the recorder needs of a cell.

A cell is registered by name with the import paths of its class and its config
dataclass, so listing cells or making a factory imports neither PyBullet nor the
cell: `CellFactory("sorting", config)` is picklable and builds the cell in whichever
process calls it (the recorder's workers).

    factory = CellFactory("sorting", SortingCellConfig(width=160, height=120))
    with factory(seed=3) as cell: ...

A cell provides the `Cell` protocol: `static_transforms()`, `run(seconds)` (SimTicks),
`close()`, and `camera_names`.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from dataclasses import dataclass
from typing import Any, Iterator, Protocol

from hrcdata.types import SimTick, Transform


class Cell(Protocol):
    """What the recorder needs of a simulated cell."""

    camera_names: tuple[str, ...]

    def static_transforms(self) -> tuple[Transform, ...]: ...
    def run(self, seconds: float) -> Iterator[SimTick]: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class CellEntry:
    """A registered cell: "module:Class" of the cell and of its config, and a summary."""

    cell: str
    config: str
    summary: str
    rig: str | None = None   # "module:function" config -> the RigSpec its recordings carry
    records: str | None = None  # "module:function" config -> further metadata records {name: {key: value}}


CELLS: dict[str, CellEntry] = {
    "sorting": CellEntry("hrcdata.sim.cells.sorting.cell:SortingCell", "hrcdata.sim.cells.sorting.config:SortingCellConfig",
                         "human-robot onion sorting on a conveyor, three RGB-D cameras (thesis 6.2.2)",
                         rig="hrcdata.sim.cells.sorting.config:sorting_rig"),
    "sorting-typed": CellEntry("hrcdata.sim.cells.sorting.typed:TypedSortingCell",
                               "hrcdata.sim.cells.sorting.typed:TypedSortingCellConfig",
                               "the sorting cell with the human's fatigue and thumbs gestures and the Panda's two "
                               "speeds (the sorting-typed domain's rules, thesis ch. 8)",
                               rig="hrcdata.sim.cells.sorting.config:sorting_rig",
                               records="hrcdata.sim.cells.sorting.typed:typed_records"),
    "calibration": CellEntry("hrcdata.sim.cells.calibration.cell:CalibrationCell",
                             "hrcdata.sim.cells.calibration.config:CalibrationCellConfig",
                             "a hand-eye calibration run in the sorting cell's rig: a ChArUco board on the gripper "
                             "(eye-to-hand) or a wrist camera over a board on the belt (eye-in-hand)"),
    "assembly-calibration": CellEntry("hrcdata.sim.cells.calibration.cell:CalibrationCell",
                                      "hrcdata.sim.cells.calibration.config:AssemblyCalibrationCellConfig",
                                      "the hand-eye calibration run in the assembly cell's rig: its three cameras and "
                                      "bench, the board on the gripper (eye-to-hand) or on the bench (eye-in-hand)"),
    "assembly": CellEntry("hrcdata.sim.cells.assembly.cell:AssemblyCell",
                          "hrcdata.sim.cells.assembly.config:AssemblyCellConfig",
                          "human-robot table assembly on a bench: AprilTag-marked parts, the human called in "
                          "for the screwings, three RGB-D cameras (thesis 7.3.2)",
                          rig="hrcdata.sim.cells.assembly.config:assembly_rig",
                          records="hrcdata.sim.cells.assembly.config:recording_records"),
}


def _load(path: str):
    module, attr = path.split(":")
    return getattr(importlib.import_module(module), attr)


def _entry(name: str) -> CellEntry:
    if name not in CELLS:
        raise KeyError(f"unknown cell {name!r}; registered: {', '.join(CELLS)}")
    return CELLS[name]


def cell_class(name: str):
    return _load(_entry(name).cell)


def config_class(name: str):
    return _load(_entry(name).config)


@dataclass(frozen=True)
class CellFactory:
    """Makes the registered cell `name` for one seed (picklable, so worker processes can use it).

    config: an instance of the cell's config dataclass, or None for its defaults.
    """

    name: str = "sorting"
    config: Any = None

    def __post_init__(self):
        _entry(self.name)

    def __call__(self, seed: int) -> Cell:
        config = self.config if self.config is not None else config_class(self.name)()
        return cell_class(self.name)(config, seed=seed)

    @property
    def fps(self) -> float | None:
        return getattr(self.config, "fps", None)

    def describe(self) -> dict[str, str]:
        """The recording metadata that says which cell and settings made it."""
        config = dataclasses.asdict(self.config) if dataclasses.is_dataclass(self.config) else {}
        return {"cell": self.name, "config": json.dumps(config, sort_keys=True, default=str)}

    def rig(self):
        """The `RigSpec` of the cell as configured (None for a cell that names none)."""
        entry = _entry(self.name)
        if entry.rig is None:
            return None
        config = self.config if self.config is not None else config_class(self.name)()
        return _load(entry.rig)(config)

    def records(self) -> dict[str, dict[str, str]]:
        """The cell's own MCAP metadata records besides the rig (the assembly cell's tag
        layout); empty for a cell that writes none."""
        entry = _entry(self.name)
        if entry.records is None:
            return {}
        config = self.config if self.config is not None else config_class(self.name)()
        return _load(entry.records)(config)
