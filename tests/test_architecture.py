"""The package graph has no arrow running upward (DESIGN.md, "Layout").

Areas: the core (`hrcdata/` without the CLI) <- detectors, calibration <- perception <-
labelers; datasets (the format) on the core alone; extraction above perception, labelers
and datasets; irl on datasets; the CLI may use everything. Inside the core, the task rules and the
simulator never import the recording package or the CLI. Every import counts, also
those inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"hrcdata": "hrcdata", "detectors": "detectors", "calibration": "calibration", "perception": "perception",
           "labelers": "labelers", "datasets": "datasets", "extraction": "extraction", "irl": "irl"}
AREAS = ("detectors", "calibration", "perception", "labelers", "datasets", "extraction", "irl")
# What each area may import besides the core and itself.
ALLOWED = {
    "core": set(),
    "detectors": set(),
    "calibration": set(),
    "perception": {"detectors", "calibration"},
    "labelers": {"detectors", "calibration", "perception"},
    "datasets": set(),                      # the dataset format only
    "extraction": {"detectors", "calibration", "perception", "labelers", "datasets"},
    "irl": {"datasets"},
}
# Inside the core: a module group -> core groups it must not import.
CORE_FORBIDDEN = {"tasks": {"sim", "recording", "cli"}, "sim": {"recording", "cli"}, "recording": {"cli"},
                  "rigs": {"sim", "recording", "cli"}}
# Areas that must run on a real rig's bag, where no simulator exists: they take a
# TaskSpec and a RigSpec instead of reading the simulator's config for a constant.
NO_SIMULATOR = ("detectors", "calibration", "perception", "labelers", "datasets", "extraction")
# Areas that receive a TaskSpec instead of importing a task's module: a task's own
# labelling package, labelers/<task>/, is written in its vocabulary too, and takes it
# from the TaskSpec (`hrcdata.labelers.<task>.task`).
TASK_FREE = ("detectors", "calibration", "perception", "labelers", "datasets", "extraction")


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


def _task_of(name: str) -> str | None:
    """The task an imported module name belongs to (hrcdata.tasks.<task>...), else None."""
    parts = name.split(".")
    tasks = {d.name for d in (ROOT / "hrcdata" / "tasks").iterdir() if d.is_dir() and (d / "__init__.py").exists()}
    return parts[2] if len(parts) > 2 and parts[:2] == ["hrcdata", "tasks"] and parts[2] in tasks else None


def test_generic_stages_take_a_taskspec_not_a_tasks_module():
    bad = []
    for folder, path in _modules():
        if folder not in TASK_FREE:
            continue
        for name in _imports(path):
            if _task_of(name) is not None:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "take a TaskSpec (hrcdata.tasks.task_spec) instead:\n" + "\n".join(sorted(set(bad)))
