"""`experiment occlusion` stops at once on Ctrl-C or SIGTERM: workers gone, the finished
fits kept (marked incomplete), the exit status a shell expects (issue 13 §2)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

# The run as a terminal starts it: Ctrl-C reaches it. A process started from a
# background job of a shell without job control inherits SIGINT ignored, and Python
# then installs no KeyboardInterrupt handler at all (the run rightly ignores Ctrl-C;
# a clean-clone `.ci/run` started with `&` failed here that way). SIGUSR1 makes the run
# print every thread's stack: what a hang shows (see below).
COMMAND = ("import faulthandler, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
           "faulthandler.register(signal.SIGUSR1, all_threads=True); "
           "from hrcdata.cli import main; sys.exit(main(sys.argv[1:]))")


def _processes_with(marker: str) -> list[int]:
    """PIDs whose environment carries the marker (the run and every worker it spawned)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if marker.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


@pytest.mark.slow
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_stops_the_experiment_and_keeps_what_finished(tmp_path, signum, code):
    if not Path("/proc/self/environ").exists():
        pytest.skip("needs /proc to find the worker processes")
    marker = f"HRCDATA_TEST_MARKER={uuid.uuid4()}"
    env = dict(os.environ, HRCDATA_TEST_MARKER=marker.split("=", 1)[1])
    out = tmp_path / "exp"
    # 10 batches x 14 conditions x 3 learners = 420 fits: far more than run before the signal.
    args = ["experiment", "occlusion", "--domain", "forest", "--batches", "10", "--jobs", "2", "--out", str(out)]
    process = subprocess.Popen([sys.executable, "-c", COMMAND, *args], stderr=subprocess.PIPE, text=True, env=env)
    try:
        lines = []
        deadline = time.monotonic() + 120
        while sum(line.startswith("[") for line in lines) < 6:
            line = process.stderr.readline()
            assert line and time.monotonic() < deadline, f"no progress: {''.join(lines)}"
            lines.append(line)
        workers = [pid for pid in _processes_with(marker) if pid != process.pid]
        assert len(workers) >= 2, "the experiment should run in worker processes"
        sent = time.monotonic()
        process.send_signal(signum)
        try:
            _, err = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # say where it hangs
            process.send_signal(signal.SIGUSR1)
            time.sleep(2.0)
            process.kill()
            _, err = process.communicate(timeout=30)
            pytest.fail(f"still running 60 s after the signal; its threads:\n{err[-6000:]}")
        took = time.monotonic() - sent
    finally:
        process.kill()
    assert process.returncode == code, err
    assert took < 15, f"took {took:.1f} s to stop"
    time.sleep(0.5)
    assert _processes_with(marker) == [], "a worker survived the interrupt"
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and last.startswith("hrcdata: interrupted after ") and "/420 fits" in last
    kept = int(last.split("after ")[1].split("/")[0])
    assert kept >= 6
    rows = list(csv.DictReader(open(out / "occlusion_forest_incomplete.csv")))
    assert len(rows) == kept and all(float(r["ile"]) >= 0 for r in rows)
    # Nothing that looks like a whole result.
    assert not (out / "occlusion_forest.csv").exists() and not list(out.glob("*.png"))
