"""The assembly cell: `AssemblyCell` (`cell`), its settings, layout, parts and tags
(`config`), the tagged parts' geometry (`parts`) and the static scene (`bench`). The
task's rules and its scripted expert are in `hrcdata.tasks.assembly`.

Importing this package does not start PyBullet; importing `cell` does.
"""

from hrcdata.sim.cells.assembly.config import CAMERA_NAMES, CAMERA_SPECS, PARTS, AssemblyCellConfig, tag_layout

__all__ = ["CAMERA_NAMES", "CAMERA_SPECS", "PARTS", "AssemblyCellConfig", "tag_layout"]
