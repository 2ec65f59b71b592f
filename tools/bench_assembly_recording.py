"""Recording throughput of the assembly cell against a bare getCameraImage loop (issue 30's
"recording throughput as a ratio to bare rendering").

    nice .venv/bin/python tools/bench_assembly_recording.py                       # 320x240, 25 s, 3 repeats
    nice .venv/bin/python tools/bench_assembly_recording.py --width 640 --height 480 --seconds 10

The method is `tools/bench_recording.py`'s (its `time_interleaved`, used as it is): each
repeat records one episode per image transport, and after every tick the same cell
renders the reference (`cell.render_reference()`, every camera once with a bare
p.getCameraImage, same size, renderer, matrices and light), so a shared machine's load
hits both sides alike. Here the cell is the assembly cell at its defaults (the expert
team driving it: 25 s reach the robot's first call and the human walking in), every
sensor model on. Prints one JSON line: per transport the overhead t_record / t_render - 1
and the throughput ratio t_render / t_record (median over repeats), ms per tick of each
part, and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_recording import time_interleaved  # noqa: E402  (the method, not a copy of it)

from hrcdata.recording.writer import DEFAULT_JPEG_QUALITY  # noqa: E402
from hrcdata.sim.cells import CellFactory  # noqa: E402
from hrcdata.sim.cells.assembly.config import AssemblyCellConfig  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--seconds", type=float, default=25.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--transports", default="compressed,raw", help="comma-separated: compressed, raw")
    args = parser.parse_args()

    factory = CellFactory("assembly", AssemblyCellConfig(width=args.width, height=args.height, fps=args.fps))
    transports = args.transports.split(",")
    ticks = int(round(args.seconds * args.fps))
    load_before = os.getloadavg()
    timings: dict[str, list] = {t: [] for t in transports}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for t in transports[repeat % len(transports):] + transports[: repeat % len(transports)]:
                path = Path(tmp) / f"{t}.mcap"
                path.unlink(missing_ok=True)
                timing, cameras = time_interleaved(factory, args.seed, ticks, path, t, DEFAULT_JPEG_QUALITY)
                timings[t].append(timing)
    result: dict[str, object] = {"cell": "assembly", "width": args.width, "height": args.height, "fps": args.fps,
                                 "seconds": args.seconds, "cameras": cameras, "repeats": args.repeats}
    for t in transports:
        result[f"overhead_{t}"] = round(statistics.median(x.overhead for x in timings[t]), 4)
        result[f"throughput_ratio_{t}"] = round(statistics.median(1 / (1 + x.overhead) for x in timings[t]), 4)
        result[f"overhead_{t}_repeats"] = [round(x.overhead, 4) for x in timings[t]]
        result[f"step_ms_per_tick_{t}"] = round(1000 * statistics.median(x.step_s for x in timings[t]) / ticks, 1)
        result[f"write_ms_per_tick_{t}"] = round(1000 * statistics.median(x.write_s for x in timings[t]) / ticks, 2)
    every = [x for t in transports for x in timings[t]]
    result["render_ms_per_tick"] = round(1000 * statistics.median(x.render_s for x in every) / ticks, 1)
    result["load_average_before_after"] = [round(load_before[0], 2), round(os.getloadavg()[0], 2)]
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
