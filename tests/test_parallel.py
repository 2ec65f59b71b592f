"""hrcdata.parallel: the local pool and the Dask path give the same results; a dead
worker is reported, not fatal; bad executor settings are one line."""

from __future__ import annotations

import os

import pytest

from hrcdata.errors import BadInputError
from hrcdata.parallel import Executor, WorkerDied, run_pool


def square(x):
    return x * x


def die_on_three(x):
    if x == 3:
        os._exit(9)  # the worker process itself dies
    return x


def threads(_):
    import os

    import cv2
    import torch
    return torch.get_num_threads(), os.environ.get("OMP_NUM_THREADS"), cv2.getNumThreads()


def _collect(fn, items, jobs, executor=None):
    out = {}
    run_pool(fn, items, jobs, on_result=lambda item, result: out.__setitem__(item, result), executor=executor)
    return out


def test_local_pool_matches_in_process():
    assert _collect(square, range(20), 2) == _collect(square, range(20), 1) == {x: x * x for x in range(20)}


def test_a_dead_worker_is_reported_and_the_batch_goes_on():
    out = _collect(die_on_three, range(6), 2)
    assert isinstance(out[3], WorkerDied) and "worker failed" in out[3].error
    assert len(out) == 6


def test_executor_settings_are_checked():
    with pytest.raises(BadInputError, match="--executor dask needs --scheduler"):
        Executor("dask")
    with pytest.raises(BadInputError, match="--scheduler is for --executor dask"):
        Executor("process", "tcp://x:1")


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_results_and_recordings(tmp_path):
    pytest.importorskip("distributed")
    dask = Executor("dask", "local")
    assert _collect(square, range(8), 2, dask) == {x: x * x for x in range(8)}
    pytest.importorskip("hrcdata.sim.cells.sorting.cell")
    from hrcdata.recording.batch import record_episodes
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    factory = CellFactory("sorting", SortingCellConfig(width=16, height=12))
    kw = dict(episodes=2, seconds=0.3, seed=4, cell_factory=factory, jobs=2, progress=False)
    a = record_episodes(tmp_path / "local", **kw)
    b = record_episodes(tmp_path / "dask", executor=dask, **kw)
    assert [p.name for p in a.written] == [p.name for p in b.written]
    for p, q in zip(a.written, b.written):
        assert p.read_bytes() == q.read_bytes()


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line():
    pytest.importorskip("distributed")
    with pytest.raises(BadInputError, match="cannot reach the Dask scheduler tcp://127.0.0.1:9"):
        _collect(square, range(2), 1, Executor("dask", "tcp://127.0.0.1:9"))


@pytest.mark.slow
def test_experiment_on_dask_writes_the_same_results(tmp_path):
    pytest.importorskip("distributed")
    import csv

    from hrcdata.cli import main

    args = ["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "1", "--methods", "map-birl",
            "--no-noise-panel", "--quiet", "--jobs", "2"]
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--executor", "dask", "--scheduler", "local", "--out", str(tmp_path / "dask")]) == 0

    def rows(folder):
        return [{k: v for k, v in r.items() if k != "time_s"}
                for r in csv.DictReader(open(folder / "occlusion_forest.csv"))]

    assert rows(tmp_path / "local") == rows(tmp_path / "dask")


def test_pool_workers_run_their_math_libraries_on_one_thread_each():
    """Two workers on two cores: each on one thread (torch, OpenMP, OpenCV), not two
    threads each fighting over the same cores."""
    assert _collect(threads, [0, 1], 2) == {0: (1, "1", 1), 1: (1, "1", 1)}
