"""Batches of episodes: seeds, parallel workers, failures, and the real sorting cell."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.recording import Recording, episode_seeds, record_episodes
from hrcdata.interrupts import EXIT_SIGTERM
from hrcdata.recording.batch import DEFAULT_START_NS, MAX_EPISODES, episode_seed
from hrcdata.sim.cells import CellFactory
from test_recording_support import CAMERAS, FakeCellFactory


def test_episode_seeds_are_deterministic_distinct_and_prefix_stable():
    seeds = episode_seeds(7, 4)
    assert seeds == episode_seeds(7, 4)
    assert len(set(seeds)) == 4
    assert episode_seeds(7, 2) == seeds[:2]
    assert episode_seeds(8, 4) != seeds


def test_episode_seed_is_that_of_the_spawned_sequence_without_spawning():
    spawned = np.random.SeedSequence(7).spawn(3000)
    assert episode_seed(7, 2999) == int(spawned[2999].generate_state(1)[0])


class _Started(BaseException):
    """Raised by the first cell made: the batch has started its first episode."""


def _stop_at_first_cell(seed):
    raise _Started(seed)


def test_the_largest_batch_starts_its_first_episode_at_once(tmp_path, monkeypatch):
    # Seeds were derived for the whole batch up front: 1e8 episodes never started.
    # Count the seeds derived before the first cell is made (no wall-clock bound).
    import hrcdata.recording.batch as episodes_module

    derived = []
    real_episode_seed = episodes_module.episode_seed
    monkeypatch.setattr(episodes_module, "episode_seed", lambda s, k: derived.append(k) or real_episode_seed(s, k))
    with pytest.raises(_Started):
        record_episodes(tmp_path, episodes=MAX_EPISODES, seconds=1.0, cell_factory=_stop_at_first_cell, jobs=1, progress=False)
    assert len(derived) < 10, f"{len(derived)} episode seeds derived before the first episode started"


def test_batch_goes_on_past_a_failed_episode(tmp_path):
    failing = episode_seeds(3, 3)[1]
    result = record_episodes(
        tmp_path, episodes=3, seconds=0.4, seed=3, cell_factory=FakeCellFactory(frozenset({failing})), jobs=1, progress=False
    )
    assert [e.ok for e in result.episodes] == [True, False, True]
    (failure,) = result.failures
    assert failure.seed == failing and "simulated crash" in failure.error and "\n" not in failure.error
    # no partial file; the manifest lists the two written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fake_3_000.mcap", "fake_3_002.mcap", "manifest.json"]
    (run,) = json.loads((tmp_path / "manifest.json").read_text())["runs"]
    assert [f["name"] for f in run["files"]] == ["fake_3_000.mcap", "fake_3_002.mcap"] and run["complete"]
    with Recording(result.written[0]) as rec:
        assert set(rec.camera_names) == set(CAMERAS) and sum(1 for _ in rec.frames()) == 4


def test_parallel_workers_write_the_same_bytes_as_one_process(tmp_path):
    serial = record_episodes(tmp_path / "serial", episodes=2, seconds=0.3, seed=5, cell_factory=FakeCellFactory(), jobs=1, progress=False)
    parallel = record_episodes(tmp_path / "parallel", episodes=2, seconds=0.3, seed=5, cell_factory=FakeCellFactory(), jobs=2, progress=True)
    assert not serial.failures and not parallel.failures
    for a, b in zip(serial.written, parallel.written):
        assert a.name == b.name and a.read_bytes() == b.read_bytes()
    assert serial.written[0].read_bytes() != serial.written[1].read_bytes()  # different episode seeds


def test_cli_reports_failed_episodes_and_exits_non_zero(tmp_path, capsys, monkeypatch):
    failing = episode_seeds(0, 2)[0]
    fake = FakeCellFactory(frozenset({failing}))
    monkeypatch.setattr(CellFactory, "__call__", lambda self, seed: fake(seed))
    code = main(["record", "sorting", "--episodes", "2", "--seconds", "0.2", "--out", str(tmp_path), "--jobs", "1", "--quiet"])
    captured = capsys.readouterr()
    assert code == 1
    assert f"episode 0 (seed {failing}) failed: RuntimeError: simulated crash" in captured.err
    assert "1 of 2 episodes failed" in captured.err
    assert str(tmp_path / "sorting_0_001.mcap") in captured.out
    assert not (tmp_path / "sorting_0_000.mcap").exists()


# ----------------------------------------------------------------------------- real simulator
@pytest.mark.slow
def test_record_sorting_end_to_end_with_the_simulator(tmp_path, capsys):
    pytest.importorskip("hrcdata.sim.cells.sorting.cell")
    args = ["record", "sorting", "--episodes", "2", "--seconds", "0.3", "--seed", "11", "--width", "32", "--height", "24", "--fps", "10"]
    assert main([*args, "--out", str(tmp_path / "a"), "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    files = sorted((tmp_path / "a").glob("*.mcap"))
    assert [f.name for f in files] == ["sorting_11_000.mcap", "sorting_11_001.mcap"]
    assert all(str(f) in out for f in files)

    from hrcdata.geometry import depth_mm_u16_to_m
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig

    # The file holds what the cell renders for that episode's seed: depth exactly (PNG is
    # lossless), colour within JPEG's error (the default, compressed transport) or
    # exactly (--image-transport raw).
    with SortingCell(SortingCellConfig(width=32, height=24, fps=10.0), seed=episode_seeds(11, 2)[0]) as cell:
        ticks = list(cell.run(seconds=0.3))
        camera_names = cell.camera_names
    assert main([*args, "--out", str(tmp_path / "raw"), "--jobs", "1", "--quiet", "--image-transport", "raw"]) == 0
    for path, transport in ((files[0], "compressed"), (tmp_path / "raw" / files[0].name, "raw")):
        with Recording(path) as rec:
            frames = list(rec.frames())
            assert set(rec.camera_names) == set(camera_names)
            assert len(frames) == len(ticks) == 3 and rec.unmatched_frames == 0
            for synced, tick in zip(frames, ticks):
                assert synced.stamp_ns == DEFAULT_START_NS + tick.stamp_ns  # the recording starts at a wall-clock epoch
                for name in camera_names:
                    color, given = synced[name].color, tick.cameras[name].color
                    if transport == "raw":
                        np.testing.assert_array_equal(color, given)
                    else:  # JPEG q90 of 32x24 noisy frames: about 4 (R and B swapped: 7 or more)
                        assert np.abs(color.astype(int) - given).mean() < 6.0, name
                    np.testing.assert_array_equal(synced[name].depth_m, depth_mm_u16_to_m(tick.cameras[name].depth_mm))
                    assert synced[name].intrinsics == tick.cameras[name].intrinsics
            assert np.isfinite(frames[0][camera_names[0]].depth_m).any()
            assert set(rec.groundtruth_keys()) >= {"cameras", "objects", "agents"}
            assert rec.static_transforms()

    # Same seed, one process: the same bytes.
    assert main([*args, "--out", str(tmp_path / "b"), "--jobs", "1", "--quiet"]) == 0
    for f in files:
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_sigterm_leaves_no_partial_file(tmp_path, jobs):
    pytest.importorskip("hrcdata.sim.cells.sorting.cell")
    out = tmp_path / "out"
    command = "import sys; from hrcdata.cli import main; sys.exit(main(sys.argv[1:]))"
    args = ["record", "sorting", "--episodes", str(jobs), "--jobs", str(jobs), "--seconds", "600", "--width", "32", "--height", "24",
            "--out", str(out), "--quiet"]
    process = subprocess.Popen([sys.executable, "-c", command, *args], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(out.glob(".*.partial"))) < jobs:  # every worker is writing
            assert process.poll() is None and time.monotonic() < deadline, "no partial file appeared"
            time.sleep(0.05)
        time.sleep(0.3)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == EXIT_SIGTERM, err
    assert "Traceback" not in err and "terminated" in err
    assert list(out.iterdir()) == []  # neither a .partial nor an .mcap
