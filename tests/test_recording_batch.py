"""Batches of episodes: seeds, parallel workers, failures, and the real sorting cell."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.recording import Recording, episode_seeds, record_episodes
from hrcdata.recording.episodes import SortingCellFactory
from test_recording_support import CAMERAS, FakeCellFactory


def test_episode_seeds_are_deterministic_distinct_and_prefix_stable():
    seeds = episode_seeds(7, 4)
    assert seeds == episode_seeds(7, 4)
    assert len(set(seeds)) == 4
    assert episode_seeds(7, 2) == seeds[:2]
    assert episode_seeds(8, 4) != seeds


def test_batch_goes_on_past_a_failed_episode(tmp_path):
    failing = episode_seeds(3, 3)[1]
    result = record_episodes(
        tmp_path, episodes=3, seconds=0.4, seed=3, cell_factory=FakeCellFactory(frozenset({failing})), jobs=1, progress=False
    )
    assert [e.ok for e in result.episodes] == [True, False, True]
    (failure,) = result.failures
    assert failure.seed == failing and "simulated crash" in failure.error and "\n" not in failure.error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fake_3_000.mcap", "fake_3_002.mcap"]  # no partial file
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
    monkeypatch.setattr(SortingCellFactory, "__call__", lambda self, seed: fake(seed))
    monkeypatch.setattr("hrcdata.cli.record._sorting_config", lambda **knobs: None)
    code = main(["record", "sorting", "--episodes", "2", "--seconds", "0.2", "--out", str(tmp_path), "--jobs", "1", "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1
    assert f"episode 0 (seed {failing}) failed: RuntimeError: simulated crash" in captured.err
    assert "1 of 2 episodes failed" in captured.err
    assert str(tmp_path / "sorting_0_001.mcap") in captured.out
    assert not (tmp_path / "sorting_0_000.mcap").exists()


# ----------------------------------------------------------------------------- real simulator
@pytest.mark.slow
def test_record_sorting_end_to_end_with_the_simulator(tmp_path, capsys):
    pytest.importorskip("hrcdata.sim.sorting_cell")
    args = ["record", "sorting", "--episodes", "2", "--seconds", "0.3", "--seed", "11", "--width", "32", "--height", "24", "--fps", "10"]
    assert main([*args, "--out", str(tmp_path / "a"), "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    files = sorted((tmp_path / "a").glob("*.mcap"))
    assert [f.name for f in files] == ["sorting_11_000.mcap", "sorting_11_001.mcap"]
    assert all(str(f) in out for f in files)

    from hrcdata.geometry import depth_mm_u16_to_m
    from hrcdata.sim.sorting_cell import SortingCell, SortingCellConfig

    # The file holds exactly what the cell renders for that episode's seed.
    with SortingCell(SortingCellConfig(width=32, height=24, fps=10.0), seed=episode_seeds(11, 2)[0]) as cell:
        ticks = list(cell.run(seconds=0.3))
        camera_names = cell.camera_names
    with Recording(files[0]) as rec:
        frames = list(rec.frames())
        assert set(rec.camera_names) == set(camera_names)
        assert len(frames) == len(ticks) == 3 and rec.unmatched_frames == 0
        for synced, tick in zip(frames, ticks):
            assert synced.stamp_ns == tick.stamp_ns
            for name in camera_names:
                np.testing.assert_array_equal(synced[name].color, tick.cameras[name].color)
                np.testing.assert_array_equal(synced[name].depth_m, depth_mm_u16_to_m(tick.cameras[name].depth_mm))
                assert synced[name].intrinsics == tick.cameras[name].intrinsics
        assert np.isfinite(frames[0][camera_names[0]].depth_m).any()
        assert set(rec.groundtruth_keys()) >= {"cameras", "objects", "agents"}
        assert rec.static_transforms()

    # Same seed, one process: the same bytes.
    assert main([*args, "--out", str(tmp_path / "b"), "--jobs", "1", "--no-progress"]) == 0
    for f in files:
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes()
