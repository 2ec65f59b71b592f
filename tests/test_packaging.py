"""The wheel holds every package folder of the repository (pyproject lists them by hand,
because the top-level folders map onto hrcdata.<area>; an editable install would not
notice a sub-package left out)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _package_folders() -> set[str]:
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())
    mapping = doc["tool"]["setuptools"]["package-dir"]
    names = set()
    for package, folder in mapping.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder)
            names.add(".".join([package, *relative.parts]))
    return names


@pytest.mark.slow
def test_wheel_contains_every_package_folder(tmp_path):
    # Built from a copy: setuptools reuses a build/ folder, whose stale files would hide a gap.
    source = tmp_path / "src"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "__pycache__",
                                                                 "*.mcap", "*.rrd"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist")], check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("hrcdata-*.whl")
    with zipfile.ZipFile(wheel) as z:
        in_wheel = {name[: -len("/__init__.py")].replace("/", ".") for name in z.namelist()
                    if name.endswith("/__init__.py")}
        names = set(z.namelist())
    missing = _package_folders() - in_wheel
    assert not missing, f"pyproject.toml's packages leave out {sorted(missing)}"
    # The shipped weights the demo and extraction load by default.
    assert {"hrcdata/detectors/weights/centernet.pt", "hrcdata/labelers/weights/sanet.pt"} <= names
