"""hrcdata: perception-first data toolkit for human-robot collaboration demonstrations.

Core: types, geometry, recording I/O (MCAP), the PyBullet cells, and the CLI.
Subpackages: hrcdata.detectors, hrcdata.calibration, hrcdata.labelers,
hrcdata.datasets, hrcdata.irl (see DESIGN.md for what lives where).
"""

from importlib.metadata import PackageNotFoundError, version

from hrcdata.errors import BadInputError, HrcdataError

try:
    __version__ = version("hrcdata")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__", "HrcdataError", "BadInputError"]
