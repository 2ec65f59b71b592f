"""Per-item work (an episode, a fit, a recording) in worker processes that stop at once.

    run_pool(record_one, jobs_iter, jobs=2, on_result=keep, on_progress=bar.advance)

- `jobs == 1` runs every item in this process, in order.
- `jobs > 1` runs them in a spawn-context process pool (spawn, not fork: the parent
  may hold threads or a PyBullet client), keeping two items queued per worker, so a
  batch of 10⁵ starts at once and an interrupt has little to cancel.
- Results reach `on_result(item, result)` as they finish; an item whose worker
  process died gets a `WorkerDied`. `fn` may call `report_progress(n)` from anywhere
  (in a worker too): it reaches `on_progress(n)` in the parent.
- `executor=Executor("dask", "tcp://host:8786")` runs the items on a Dask
  distributed cluster instead (`distributed` is an optional extra; its
  `Client.get_executor()` is a `concurrent.futures.Executor`, so both share the
  queueing code); `"local"` starts a LocalCluster of `jobs` single-threaded worker
  processes for the run. Progress then arrives per finished item only (a remote
  worker cannot reach the parent's queue): `live_progress` says which.
- Ctrl-C, SIGTERM (`hrcdata.interrupts`: SystemExit(143)) or an exception in the
  parent cancels what is queued (on a cluster: its futures), SIGTERMs the workers (each unwinds, so atomic writers
  drop their partial files), reaps them (killing any that do not stop within a grace
  period) and re-raises: no worker is left behind. A second Ctrl-C while the workers
  stop is ignored, so cleanup cannot be cut short. Workers ignore SIGINT themselves
  (a terminal sends it to the whole process group).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import queue as queue_module
import signal
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from collections import deque
from itertools import chain
from typing import Any, Callable, Iterable

from hrcdata.errors import BadInputError
from hrcdata.interrupts import exit_on_sigterm

_progress_sink: Callable[[int], None] | None = None  # set in workers, and around in-process runs
_in_worker = False


@dataclass(frozen=True)
class Executor:
    """Where per-item work runs: "process" (a local pool) or "dask" (a cluster at
    `scheduler`, or "local" for a LocalCluster started for the run)."""

    kind: str = "process"
    scheduler: str | None = None

    def __post_init__(self):
        if self.kind not in ("process", "dask"):
            raise BadInputError(f"--executor must be process or dask, got {self.kind!r}")
        if self.kind == "dask" and not self.scheduler:
            raise BadInputError("--executor dask needs --scheduler ADDRESS (tcp://host:8786, or 'local' for a "
                                "LocalCluster on this machine)")
        if self.kind == "process" and self.scheduler:
            raise BadInputError("--scheduler is for --executor dask")


LOCAL = Executor()


def live_progress(executor: Executor | None, jobs: int) -> bool:
    """Whether `report_progress` from the work reaches `on_progress` as it happens."""
    return executor is None or executor.kind == "process"


@dataclass(frozen=True)
class WorkerDied:
    """The result of an item whose worker process died (not an exception of `fn`)."""

    error: str


def report_progress(n: int = 1) -> None:
    """Tell the parent's `on_progress` that `n` more units are done (no-op without one)."""
    if _progress_sink is not None:
        _progress_sink(n)


def available_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_jobs(jobs: int | None, items: int | None = None, flag: str = "--jobs") -> tuple[int, str | None]:
    """The one `--jobs` rule: (processes to use, a note for the user or None).

    None = the available cores (no more than there are items); more than the cores is
    clamped, with a note (processes beyond the cores only slow every one down); 0 or
    less is refused."""
    cores = available_cores()
    if jobs is None:
        return max(1, min(cores, items if items is not None else cores)), None
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise BadInputError(f"{flag} must be an integer >= 1, got {jobs!r}")
    if jobs > cores:
        return cores, f"{flag} {jobs} is more than the {cores} available cores; using {cores}"
    return jobs, None


def _one_thread_each() -> None:
    """A pool's workers share the cores: each runs its math libraries on one thread
    (OpenMP / BLAS, torch, OpenCV), or two workers' threads fight over two cores (the
    demo's extraction ran 1.8x its recording's time that way on a loaded machine)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import sys

    import cv2

    cv2.setNumThreads(1)
    if "torch" in sys.modules:  # else torch reads OMP_NUM_THREADS when it is imported
        sys.modules["torch"].set_num_threads(1)


def _init_worker(progress_queue) -> None:
    global _progress_sink, _in_worker
    _in_worker = True
    _one_thread_each()
    _progress_sink = progress_queue.put if progress_queue is not None else None
    exit_on_sigterm()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(fn: Callable, item) -> Any:
    try:
        return fn(item)
    except (KeyboardInterrupt, SystemExit) as stop:
        # A worker must end here: the pool would catch this and hand it the next item.
        if _in_worker:
            os._exit(stop.code if isinstance(stop, SystemExit) and isinstance(stop.code, int) else 130)
        raise


def run_pool(fn: Callable[[Any], Any], items: Iterable, jobs: int, on_result: Callable[[Any, Any], None],
             on_progress: Callable[[int], None] | None = None, grace_s: float = 5.0,
             executor: Executor | None = None) -> None:
    """Run `fn(item)` for every item on `jobs` processes, or on a Dask cluster (module docstring)."""
    global _progress_sink
    items = iter(items)
    if executor is not None and executor.kind == "dask":
        _run_on_dask(fn, items, jobs, on_result, executor)
        return
    if jobs <= 1:
        previous, _progress_sink = _progress_sink, on_progress
        try:
            for item in items:
                on_result(item, fn(item))
        finally:
            _progress_sink = previous
        return
    first = next(items, None)
    if first is None:
        return
    try:  # fail once, clearly, rather than once per item inside the pool
        pickle.dumps((fn, first))
    except Exception as err:
        raise TypeError(f"work must be picklable to run in worker processes (or use one job): {err}") from None
    context = multiprocessing.get_context("spawn")
    progress_queue = context.Queue() if on_progress is not None else None
    pools = _Pools(context, jobs, progress_queue)
    try:
        _drain(pools, fn, first, items, jobs, on_result, progress_queue, on_progress)
    except BaseException:  # Ctrl-C, SIGTERM (SystemExit) or a bug: stop the workers
        terminate_pool(pools.current, grace_s)
        raise
    pools.current.shutdown()
    _flush(progress_queue, on_progress)


def run_in_order(fn: Callable[[Any], Any], tasks: list, jobs: int, name: Callable[[int, Any], str],
                 on_row: Callable[[int, Any], None] | None = None, rows: list | None = None,
                 executor: Executor | None = None) -> list:
    """`fn(task)` for every task on `jobs` processes (`run_pool`, each worker on one thread,
    and this process too when it runs them itself), the results in task order: a batch of
    fits, the experiments' shape. A worker that died is one RuntimeError naming
    `name(index, task)`; `on_row(done, result)` after each result; `rows` (a list of
    len(tasks) Nones) receives each result as it comes, so an interrupted run keeps the
    finished ones."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    rows = [None] * len(tasks) if rows is None else rows
    done = [0]

    def keep(item, result):
        index, _, task = item
        if isinstance(result, WorkerDied):
            raise RuntimeError(f"{name(index, task)}: {result.error}")
        rows[index] = result
        done[0] += 1
        if on_row is not None:
            on_row(done[0], result)

    run_pool(_call_task, [(k, fn, task) for k, task in enumerate(tasks)], jobs, on_result=keep, executor=executor)
    return rows


def _call_task(item):
    _, fn, task = item
    return fn(task)


class _Pools:
    """The process pool, made anew when a dying worker breaks it."""

    def __init__(self, context, jobs: int, progress_queue):
        self._args = dict(max_workers=jobs, mp_context=context, initializer=_init_worker, initargs=(progress_queue,))
        self.current = ProcessPoolExecutor(**self._args)

    def renew(self) -> ProcessPoolExecutor:
        # Not shutdown(wait=True): a broken pool's manager thread can hang joining.
        terminate_pool(self.current, grace_s=2.0)
        self.current = ProcessPoolExecutor(**self._args)
        return self.current


class _Fixed:
    """A pool that is never renewed (a cluster reschedules the work of a dead worker itself)."""

    def __init__(self, pool):
        self.current = pool

    def renew(self):
        return self.current


def _flush(progress_queue, on_progress) -> None:
    while progress_queue is not None:  # progress reported just before the last item finished
        try:
            on_progress(progress_queue.get_nowait())
        except queue_module.Empty:
            return


def _drain(pools, fn, first, items, jobs, on_result, progress_queue, on_progress) -> None:
    """Keep 2·jobs items in flight. A worker that dies breaks the whole pool and fails
    every item in flight: those are then run again one at a time in a fresh pool, so
    the item that kills its worker is found (it gets a WorkerDied) and the others
    finish normally."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    futures: dict = {}  # future -> (serial number, item)
    suspects: deque = deque()  # (serial, item) in flight when the pool broke: run alone
    alone = None  # serial of the suspect running alone
    backlog = enumerate(chain([first], items))

    def submit() -> None:
        nonlocal alone
        if alone is not None:
            return
        if suspects:
            serial, item = suspects.popleft()
            alone = serial
            futures[pools.current.submit(_call, fn, item)] = (serial, item)
            return
        while len(futures) < 2 * jobs:
            entry = next(backlog, None)
            if entry is None:
                return
            futures[pools.current.submit(_call, fn, entry[1])] = entry

    submit()
    while futures:
        if progress_queue is not None:
            try:
                on_progress(progress_queue.get(timeout=0.1))
            except queue_module.Empty:
                pass
        else:
            wait(list(futures), timeout=0.2, return_when=FIRST_COMPLETED)
        broken = False
        for future in [f for f in futures if f.done()]:
            serial, item = futures.pop(future)
            try:
                result = future.result()
            except BrokenProcessPool as err:
                if serial != alone:
                    suspects.append((serial, item))
                    broken = True
                    continue
                result = WorkerDied(f"worker failed: {type(err).__name__}: {err}")  # it killed its worker alone
                pools.renew()
            except Exception as err:  # fn's result did not pickle, or a worker-side error outside fn
                result = WorkerDied(f"worker failed: {type(err).__name__}: {err}")
            if serial == alone:
                alone = None
            on_result(item, result)
        if broken:  # every other item in flight fails with the pool: all become suspects
            suspects.extend(futures.values())
            futures.clear()
            pools.renew()
        submit()


def _run_on_dask(fn, items, jobs, on_result, executor: Executor) -> None:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BadInputError("--executor dask needs the 'distributed' package: pip install 'hrcdata[dask]'") from None
    cluster = None
    try:
        if executor.scheduler == "local":
            cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(executor.scheduler, timeout="5s")
    except OSError as err:
        if cluster is not None:
            cluster.close()
        raise BadInputError(f"cannot reach the Dask scheduler {executor.scheduler} ({err}); start one with "
                            f"`dask scheduler` or use --scheduler local") from None
    pool = None
    try:
        pool = client.get_executor(pure=False)
        workers = max(1, len(client.scheduler_info().get("workers", {})) or jobs)
        first = next(items, None)
        if first is not None:
            _drain(_Fixed(pool), fn, first, items, workers, on_result, None, None)
        pool.shutdown(wait=True)
    except BaseException:
        if pool is not None:
            pool.shutdown(wait=False)  # cancels what is queued or running on the cluster
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def terminate_pool(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """Cancel what is queued, SIGTERM every worker, reap them (kill after `grace_s`).
    SIGINT is ignored meanwhile, so a second Ctrl-C cannot leave workers behind."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        processes = list((getattr(pool, "_processes", None) or {}).values())  # CPython keeps them here
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(grace_s)
            if process.is_alive():
                process.kill()
                process.join()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()
