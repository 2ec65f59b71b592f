"""The package graph has no arrow running upward (DESIGN.md, "Layout").

Areas: the core (`hrcdata/` without the CLI) <- detectors, calibration <- labelers <-
datasets <- irl; the CLI may use everything. Inside the core, the task rules and the
simulator never import the recording package or the CLI. Every import counts, also
those inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"hrcdata": "hrcdata", "detectors": "detectors", "calibration": "calibration", "labelers": "labelers",
           "datasets": "datasets", "irl": "irl"}
AREAS = ("detectors", "calibration", "labelers", "datasets", "irl")
# What each area may import besides the core and itself.
ALLOWED = {
    "core": set(),
    "detectors": set(),
    "calibration": set(),
    "labelers": {"detectors", "calibration"},
    "datasets": {"detectors", "calibration", "labelers"},
    "irl": {"datasets"},
}
# Inside the core: a module group -> core groups it must not import.
CORE_FORBIDDEN = {"tasks": {"sim", "recording", "cli"}, "sim": {"recording", "cli"}, "recording": {"cli"},
                  "rigs": {"sim", "recording", "cli"}}
# Areas that must run on a real rig's bag, where no simulator exists: they take a
# TaskSpec and a RigSpec instead of reading the simulator's config for a constant.
NO_SIMULATOR = ("detectors", "calibration", "labelers", "datasets")


def _modules():
    for folder in FOLDERS.values():
        for path in (ROOT / folder).rglob("*.py"):
            yield folder, path


def _area(module: str) -> str | None:
    """Area of an imported module name (None for third-party)."""
    parts = module.split(".")
    if parts[0] != "hrcdata":
        return None
    if len(parts) > 1 and parts[1] in AREAS:
        return parts[1]
    if len(parts) > 1 and parts[1] == "cli":
        return "cli"
    return "core"


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{alias.name}" for alias in node.names)


def test_no_import_runs_upward():
    bad = []
    for folder, path in _modules():
        rel = path.relative_to(ROOT / folder)
        if folder == "hrcdata":
            if rel.parts[0] == "cli":
                continue
            area, group = "core", rel.parts[0] if len(rel.parts) > 1 else rel.stem
        else:
            area, group = folder, None
        for name in _imports(path):
            target = _area(name)
            if target is None or target == area or target == "core" and area != "core":
                continue
            if target == "cli" or (target != "core" and target not in ALLOWED[area]):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
        if group in CORE_FORBIDDEN:
            for name in _imports(path):
                parts = name.split(".")
                if parts[0] == "hrcdata" and len(parts) > 1 and parts[1] in CORE_FORBIDDEN[group]:
                    bad.append(f"{path.relative_to(ROOT)} ({group}) imports {name}")
    assert not bad, "imports running upward:\n" + "\n".join(sorted(set(bad)))


def test_the_pipeline_never_imports_the_simulator():
    bad = [f"{path.relative_to(ROOT)} imports {name}" for folder, path in _modules() if folder in NO_SIMULATOR
           for name in _imports(path) if name == "hrcdata.sim" or name.startswith("hrcdata.sim.")]
    assert not bad, "the pipeline must run without the simulator:\n" + "\n".join(sorted(set(bad)))
