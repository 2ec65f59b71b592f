"""`hrcdata experiment occlusion-from-pixels`: the learners on datasets extracted from
recordings at several occlusion levels (the passer-by's stop in front of cam_robot)."""

from __future__ import annotations

import csv

import pytest

from hrcdata.cli import main


@pytest.mark.slow
def test_levels_record_extract_and_fit_the_learners(tmp_path, capsys):
    pytest.importorskip("pybullet")
    out = tmp_path / "exp"
    code = main(["experiment", "occlusion-from-pixels", "--stops", "0,0.6", "--batches", "1", "--episodes", "1",
                 "--seconds", "8", "--width", "96", "--height", "72", "--methods", "mmap-birl,map-birl",
                 "--jobs", "1", "--quiet", "--out", str(out)])
    assert code == 0
    rows = list(csv.DictReader((out / "occlusion_from_pixels.csv").open()))
    assert sorted((float(r["stop_share"]), r["method"]) for r in rows) == [
        (0.0, "map-birl"), (0.0, "mmap-birl"), (0.6, "map-birl"), (0.6, "mmap-birl")]
    by_level = {float(r["stop_share"]): r for r in rows}
    # The same episode (paired seed) with and without the stop: the stop hides the human
    # from the camera facing it, and the flag says so; without it nothing is flagged.
    assert float(by_level[0.0]["occluded_share"]) == 0.0 < float(by_level[0.6]["occluded_share"])
    assert by_level[0.6]["stop_s"] == "4.8" and all(int(r["human_steps"]) > 0 for r in rows)
    assert all(float(r["ile"]) >= 0 and 0 <= float(r["lba"]) <= 1 for r in rows)
    summary = list(csv.DictReader((out / "occlusion_from_pixels_summary.csv").open()))
    assert len(summary) == 4 and {"ile_mean", "ile_std", "lba_mean", "occluded_share_mean"} <= set(summary[0])
    assert (out / "occlusion_from_pixels.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| stop share | learner |" in capsys.readouterr().out
    # The same files again: refused without --overwrite, in one line.
    assert main(["experiment", "occlusion-from-pixels", "--stops", "0", "--out", str(out)]) == 2
    assert "already holds" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--stops", "0,1.5"], "distinct shares in [0, 1]"),
    (["--stops", "0,x"], "comma-separated numbers"),
    (["--stops", "0.6", "--seconds", "120"], "passerby_stop_s must be in [0, 60]"),
    (["--methods", "mmap-birl,nope"], "--methods: nope"),
])
def test_bad_levels_and_learners_are_one_line_before_anything_runs(tmp_path, capsys, args, message):
    out = tmp_path / "exp"
    assert main(["experiment", "occlusion-from-pixels", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and not out.exists()
