"""The one `--out` rule (issue 13): nothing a user already has is lost, every mistake is
refused in one line before any work, and the original stays intact byte for byte."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from hrcdata.cli import main
from hrcdata.irl.demos import synthesize_dataset
from hrcdata.outputs import output_lock


def _tree_digest(path: Path) -> dict[str, str]:
    """name -> sha256 of every file under path (or of path itself)."""
    if path.is_file():
        return {path.name: hashlib.sha256(path.read_bytes()).hexdigest()}
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


@pytest.fixture()
def dataset(tmp_path):
    return synthesize_dataset("forest", 3, 10, occlusion=0.2, noise=0.3, seed=0).write(tmp_path / "ds")


def _train(dataset, out, *extra):
    return main(["train", "map-birl", str(dataset), "--out", str(out), "--quiet", *extra])


def test_train_never_turns_a_file_into_a_model(tmp_path, dataset, capsys):
    victim = tmp_path / "victim.mcap"
    victim.write_bytes(os.urandom(4096))
    before = _tree_digest(victim)
    for extra in ((), ("--overwrite",)):
        assert _train(dataset, victim, *extra) == 2
        assert "is a file, not a folder" in _one_error(capsys)
        assert victim.is_file() and _tree_digest(victim) == before


@pytest.mark.parametrize("where", ["same", "inside"])
def test_train_never_writes_over_or_into_its_input(tmp_path, dataset, capsys, where):
    before = _tree_digest(dataset)
    out = dataset if where == "same" else dataset / "model"
    assert _train(dataset, out, "--overwrite") == 2
    assert ("is the input" if where == "same" else "lies inside the input") in _one_error(capsys)
    assert _tree_digest(dataset) == before and not (dataset / "model").exists()


def test_an_output_that_contains_the_input_is_refused(tmp_path, capsys):
    ds = synthesize_dataset("forest", 2, 8, seed=1).write(tmp_path / "work" / "ds")
    before = _tree_digest(tmp_path / "work")
    assert _train(ds, tmp_path / "work", "--overwrite") == 2
    assert "contains the input" in _one_error(capsys)
    assert _tree_digest(tmp_path / "work") == before


def test_an_existing_model_folder_needs_overwrite(tmp_path, dataset, capsys):
    out = tmp_path / "model"
    out.mkdir()
    (out / "NOTES.txt").write_text("my notes")
    assert _train(dataset, out) == 2
    assert "already exists; pass --overwrite" in _one_error(capsys)
    assert (out / "NOTES.txt").read_text() == "my notes"
    assert _train(dataset, out, "--overwrite") == 0  # the user said so: replaced as a whole
    assert (out / "model.json").exists() and not (out / "NOTES.txt").exists()
    capsys.readouterr()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _train(dataset, empty) == 0  # an empty folder holds nothing to lose


def test_folders_get_the_users_umask(tmp_path, dataset):
    previous = os.umask(0o022)
    try:
        assert _train(dataset, tmp_path / "m") == 0
    finally:
        os.umask(previous)
    assert (tmp_path / "m").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "m" / "model.json").stat().st_mode & 0o777 == 0o644


def test_a_lock_stops_a_second_run_writing_one_output(tmp_path, dataset, capsys):
    out = tmp_path / "m"
    with output_lock(out):
        assert _train(dataset, out) == 2
        assert "being written by another hrcdata run" in _one_error(capsys)
    assert not out.exists()
    assert _train(dataset, out) == 0  # released


def test_unwritable_out_is_refused_before_any_work(tmp_path, dataset, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for argv in (["train", "map-birl", str(dataset), "--out", str(blocker / "m")],
                 ["demo", "--out", str(blocker / "d"), "--quiet"],
                 ["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "1", "--out",
                  str(blocker / "e")]):
        assert main(argv) == 2
        line = _one_error(capsys)
        assert "cannot write there" in line and str(blocker) in line and "Traceback" not in line


def test_demo_refuses_an_existing_folder_and_bad_arguments_at_once(tmp_path, capsys):
    out = tmp_path / "demo"
    (out / "dataset").mkdir(parents=True)
    (out / "dataset" / "mine.txt").write_text("keep me")
    assert main(["demo", "--out", str(out), "--quiet"]) == 2
    assert "already exists" in _one_error(capsys)
    assert (out / "dataset" / "mine.txt").read_text() == "keep me"
    fresh = tmp_path / "fresh"
    assert main(["demo", "--out", str(fresh), "--seconds", "0.5", "--quiet"]) == 2
    error = _one_error(capsys)
    assert "--seconds must be in [1, 600]" in error and "got 0.5" in error
    assert not fresh.exists()  # refused before recording anything


def _record(out, *extra):
    return main(["record", "sorting", "--episodes", "1", "--seconds", "0.2", "--width", "16", "--height", "12",
                 "--jobs", "1", "--quiet", "--out", str(out), *extra])


@pytest.mark.slow
def test_record_refuses_appends_with_a_manifest_or_replaces(tmp_path, capsys):
    pytest.importorskip("hrcdata.sim.cells.sorting.cell")
    out = tmp_path / "rec"
    assert _record(out) == 0
    first = _tree_digest(out)
    capsys.readouterr()
    assert _record(out, "--width", "32") == 2
    assert "already exists; pass --overwrite to replace it or --append to add to it" in _one_error(capsys)
    assert _tree_digest(out) == first
    # --append with the same seed would replace sorting_0_000.mcap: refused, nothing changed.
    assert _record(out, "--append") == 2
    assert "sorting_0_000.mcap exists (written by run 1)" in _one_error(capsys)
    assert _tree_digest(out) == first
    assert _record(out, "--append", "--seed", "5", "--width", "32", "--height", "24") == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert [(r["run"], [f["name"] for f in r["files"]], json.loads(r["config"])["width"]) for r in manifest["runs"]] == [
        (1, ["sorting_0_000.mcap"], 16), (2, ["sorting_5_000.mcap"], 32)]
    for run in manifest["runs"]:
        for f in run["files"]:
            assert hashlib.sha256((out / f["name"]).read_bytes()).hexdigest() == f["sha256"]
    capsys.readouterr()
    # --overwrite: the new batch replaces the folder; no stale recording survives.
    assert _record(out, "--overwrite", "--seed", "9") == 0
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "sorting_9_000.mcap"]
    assert "next: `hrcdata record info" in capsys.readouterr().out


def test_record_refuses_a_batch_the_disk_cannot_hold(tmp_path, capsys, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**10, 10**10 - 10**9, 10**9))
    assert main(["record", "sorting", "--seconds", "100000", "--out", str(tmp_path / "big"), "--quiet"]) == 2
    line = _one_error(capsys)
    assert "this batch needs about" in line and "GB" in line and "1.0 GB free" in line
    assert not (tmp_path / "big").exists()


def test_one_jobs_rule(tmp_path, capsys):
    from hrcdata.parallel import available_cores, resolve_jobs

    cores = available_cores()
    assert resolve_jobs(None, 100) == (cores, None) and resolve_jobs(None, 1) == (1, None)
    jobs, note = resolve_jobs(cores + 62)
    assert jobs == cores and f"--jobs {cores + 62} is more than the {cores} available cores" in note
    for argv in (["record", "sorting", "--jobs", "0", "--out", str(tmp_path / "r")],
                 ["experiment", "occlusion", "--domain", "forest", "--jobs", "0", "--out", str(tmp_path / "e")],
                 ["demo", "--jobs", "-1", "--out", str(tmp_path / "d")]):
        assert main(argv) == 2
        assert "--jobs must be an integer >= 1" in _one_error(capsys)
