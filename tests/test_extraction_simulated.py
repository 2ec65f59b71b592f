"""Simulated episodes recorded and extracted in one worker (`extraction.simulated`):
the same episodes `hrcdata record` writes for the seed, the same steps `extract`
gives on them, and only the kept recordings left on disk."""

import numpy as np

from hrcdata.extraction import Pipeline, extract_episode
from hrcdata.extraction.simulated import SimulatedBatch, simulate_and_extract
from hrcdata.recording import record_episodes
from hrcdata.recording.batch import sha256_of
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.config import SortingCellConfig


def test_each_episode_is_the_recorded_one_extracted_and_only_the_kept_one_stays(tmp_path):
    factory = CellFactory("sorting", SortingCellConfig(width=64, height=48, cameras="cam_robot,cam_human"))
    pipeline = Pipeline(labeler="rules")
    batch = SimulatedBatch(factory, pipeline, episodes=2, seconds=3.0, seed=11, keep_dir=tmp_path / "keep",
                           scratch_dir=tmp_path / "scratch", keep=(0,))
    episodes = simulate_and_extract(batch, jobs=1)
    assert [e.index for e in episodes] == [0, 1] and not any(e.error for e in episodes)
    assert sorted(p.name for p in (tmp_path / "keep").iterdir()) == ["sorting_11_000.mcap"]
    assert list((tmp_path / "scratch").iterdir()) == []          # read in its worker, then deleted
    assert episodes[0].recording is not None and episodes[1].recording is None

    # The reference: `record` of the same seed, in each episode's transport.
    compressed = record_episodes(tmp_path / "ref-compressed", episodes=1, seconds=3.0, seed=11, cell_factory=factory,
                                 jobs=1, progress=False)
    raw = record_episodes(tmp_path / "ref-raw", episodes=2, seconds=3.0, seed=11, cell_factory=factory, jobs=1,
                          progress=False, image_transport="raw")
    assert sha256_of(episodes[0].recording) == sha256_of(compressed.written[0])   # the same file, byte for byte
    perception, labeler = pipeline.build()
    for ep, reference in ((episodes[0], compressed.written[0]), (episodes[1], raw.written[1])):
        expected = extract_episode(reference, perception, labeler, pipeline.config)
        for agent, cols in expected.columns.items():
            for key in ("obs_state", "obs_action", "gt_state", "gt_action", "stamp_ns"):
                np.testing.assert_array_equal(ep.steps.columns[agent][key], cols[key])
        # and the ground truth through the same step rule is there, for both agents
        assert set(ep.truth.columns) == {"robot", "human"} and ep.truth.has_groundtruth
    assert episodes[1].seconds["record"] > 0 and episodes[1].seconds["extract"] > 0


def test_a_kept_episode_keeps_the_tracks_its_steps_came_from(tmp_path):
    """`keep_tracks`: the kept episode's tracks, written by its worker from the extraction's
    one perception pass, are the tracks a second, separate pass over the kept file gives."""
    import pandas as pd

    from hrcdata.detectors import load_detector
    from hrcdata.perception import PerceptionConfig, perceive_recording
    from hrcdata.recording import Recording
    from hrcdata.rigs import resolve_rig

    factory = CellFactory("sorting", SortingCellConfig(width=160, height=120, cameras="cam_robot,cam_human"))
    batch = SimulatedBatch(factory, Pipeline(labeler="rules"), episodes=2, seconds=2.0, seed=12,
                           keep_dir=tmp_path / "keep", scratch_dir=tmp_path / "scratch", keep=(0,), keep_tracks=True)
    episodes = simulate_and_extract(batch, jobs=1)
    assert episodes[0].tracks == episodes[0].recording.with_suffix(".tracks.parquet") and episodes[1].tracks is None
    written = pd.read_parquet(episodes[0].tracks)
    with Recording(episodes[0].recording) as rec:
        rig = resolve_rig(rec).spec
        again = perceive_recording(rec, load_detector("classical"), cameras=sorted(set(rig.facing().values())),
                                   config=PerceptionConfig(workspace=rig.workspace), base_frame=rig.base_frame)
    assert len(written) > 0
    pd.testing.assert_frame_equal(written.reset_index(drop=True), again.reset_index(drop=True))
