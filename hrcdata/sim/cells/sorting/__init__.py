"""The sorting cell: `SortingCell` (`cell`), its settings and fixed layout (`config`),
onions and sorters (`sorter`), and the six actions as motion primitives (`actions`).
The task's rules, regions and protocol are in `hrcdata.tasks.sorting`.

Importing this package does not start PyBullet; importing `cell` does.
"""

from hrcdata.sim.cells.sorting.config import CAMERA_NAMES, CAMERA_SPECS, SortingCellConfig

__all__ = ["CAMERA_NAMES", "CAMERA_SPECS", "SortingCellConfig"]
