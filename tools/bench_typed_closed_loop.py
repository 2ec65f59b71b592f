"""Table 8.1 in the typed sorting cell (issue 32 s. 4): TB-Dec-AIRL, Dec-AIRL without the
belief and the cell's scripted typed robot, each driving the Panda beside the scripted
typed human, at several belt speeds:

    nice .venv/bin/python tools/bench_typed_closed_loop.py --work DIR [--episodes 10] [--seconds 60]
        [--seed 300] [--belt-speeds 0.03 0.06 0.1] [--jobs 2]

Models (trained once into DIR with the CLI, kept if there): `hrcdata expert sorting-typed
--episodes 60 --seed 0`, `hrcdata train belief`, `hrcdata train tb-dec-airl --iterations
50` and the same with `--without-belief` (Table 8.1's settings of `hrcdata experiment
tb-dec-airl`, one seed). Then `hrcdata.irl.typed_closed_loop.evaluate` (what `hrcdata
evaluate closed-loop DIR/tb --baseline DIR/dec` runs, with the belt speed of the cell
set here) on the same seeds for every policy; prints a Markdown table and writes
DIR/typed_closed_loop.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def hrcdata(*args: str) -> None:
    subprocess.run([str(Path(sys.executable).parent / "hrcdata"), *args], check=True)


def train(work: Path) -> None:
    steps = [("ds", ["expert", "sorting-typed", "--episodes", "60", "--seed", "0", "--out", str(work / "ds")]),
             ("belief", ["train", "belief", str(work / "ds"), "--out", str(work / "belief")]),
             ("tb", ["train", "tb-dec-airl", str(work / "ds"), "--belief", str(work / "belief"), "--out",
                     str(work / "tb"), "--iterations", "50", "--quiet"]),
             ("dec", ["train", "tb-dec-airl", str(work / "ds"), "--belief", str(work / "belief"), "--out",
                      str(work / "dec"), "--iterations", "50", "--without-belief", "--quiet"])]
    for name, args in steps:
        if (work / name).exists():
            print(f"{name}: kept {work / name}", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        hrcdata(*args)
        print(f"{name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=300)
    ap.add_argument("--belt-speeds", type=float, nargs="+", default=[0.03, 0.06, 0.1])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    train(args.work)

    from hrcdata.irl.typed_closed_loop import TypedClosedLoopSettings, evaluate
    from hrcdata.sim.cells.sorting.typed import TypedSortingCell, TypedSortingCellConfig

    settings = TypedClosedLoopSettings(episodes=args.episodes, seconds=args.seconds, seed=args.seed)
    results = {}
    print("| belt speed (m/s) | policy | onions sorted per episode | reward | super-collaborative share of "
          "robot decisions | robot signals | invalid | adverse |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    t0 = time.perf_counter()
    for speed in args.belt_speeds:
        out = evaluate(args.work / "tb", settings, TypedSortingCell, TypedSortingCellConfig,
                       baseline_dir=args.work / "dec", jobs=args.jobs, cell={"belt_speed_m_s": speed})
        results[str(speed)] = out
        for name, policy in out["policies"].items():
            t = policy["total"]
            share = "-" if t["robot_super_share"] is None else f"{t['robot_super_share']:.2f}"
            print(f"| {speed} | {name} | {t['sorted_mean']:.2f} ± {t['sorted_std']:.2f} | {t['reward_mean']:.2f} ± "
                  f"{t['reward_std']:.2f} | {share} | {t['robot_signals']} | {t['invalid_actions']} | {t['adverse']} |")
    wall = time.perf_counter() - t0
    load = os.getloadavg()
    (args.work / "typed_closed_loop.json").write_text(json.dumps(
        {"settings": vars(args) | {"work": str(args.work)}, "results": results, "wall_s": wall,
         "load_average": load}, indent=2, default=str))
    print(f"{wall:.0f} s for the closed loops, load average {load[0]:.1f}", file=sys.stderr)


if __name__ == "__main__":
    main()
