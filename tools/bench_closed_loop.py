"""Closed loop in the sorting cell: learned robots (dec-airl, central-airl, bc) against
the cell's scripted robot, with and without a noisy view of the human.

    nice -n 10 .venv/bin/python tools/bench_closed_loop.py --work /tmp/closed_loop
    nice -n 10 .venv/bin/python tools/bench_closed_loop.py --pairs 1000 --episodes 5 --seconds 120 --noise 0.3

Steps (each skipped when its output is already in --work, so a rerun only evaluates):
1. `hrcdata expert sorting-team --episodes PAIRS/100 --seed TRAIN_SEED --out WORK/expert_PAIRS`;
2. `hrcdata train {dec-airl,central-airl,bc} WORK/expert_PAIRS --out WORK/<learner>_PAIRS --quiet`
   (defaults; model.json gives LBA and fit time);
3. `hrcdata.irl.closed_loop.evaluate` of each model on the episodes SEED, SEED + 1, ...
   (--seconds each), in three conditions: clean (the human's state seen as it is),
   noisy-sensed (--noise: the human's known prediction seen flipped; the robot's
   interaction flag is its own) and noisy-inferred (the flag too comes from the noisy
   view). A local (decentralised) policy with a sensed flag never reads the human's
   state, so its noisy-sensed run is its clean run by construction and is not run
   again. The scripted robot of the cell (the baseline) runs once on the same seeds;
   the expert's policy table driven through the same channel is the reference for
   what the noise alone does.

With `--robot-view perception` the robot sees through its own camera instead
(`hrcdata.perception.robot_senses`: cam_robot, the classical detector with the blemish
classifier, depth-ROI localisation with /tf_static or `--calibration`), in one
condition, "perceived" (no noisy channel on top), for every robot, the scripted one
included; the table then also gives what perception got right against the truth:

    nice -n 10 .venv/bin/python tools/bench_closed_loop.py --work /tmp/cl_bench --pairs 1000 --episodes 3 \
        --seconds 120 --seed 100 --jobs 2 --robot-view perception --calibration CALIB.yaml --no-expert-table

Prints the table (markdown) and one JSON line; the load average is recorded beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from hrcdata.irl import closed_loop as CL
from hrcdata.irl.team_metrics import expert_tables
from hrcdata.irl.team_model import write_policy_model
from hrcdata.perception.robot_senses import PerceivedSensesFactory, stats_text

LEARNERS = ("dec-airl", "central-airl", "bc")
HRCDATA = str(Path(sys.executable).with_name("hrcdata"))


def run(cmd: list[str]) -> None:
    print("$", " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True)


def prepare(work: Path, pairs: int, train_seed: int, expert_table: bool = True) -> dict:
    """The expert dataset and the models; returns name -> {"dir", "lba", "fit_time_s"}."""
    work.mkdir(parents=True, exist_ok=True)
    dataset = work / f"expert_{pairs}"
    if not dataset.exists():
        run([HRCDATA, "expert", "sorting-team", "--episodes", str(max(1, pairs // 100)), "--seed", str(train_seed),
             "--out", str(dataset)])
    models = {}
    for learner in LEARNERS:
        out = work / f"{learner}_{pairs}"
        if not out.exists():
            t0 = time.perf_counter()
            run([HRCDATA, "train", learner, str(dataset), "--out", str(out), "--seed", str(train_seed), "--quiet"])
            print(f"{learner}: trained in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        doc = json.loads((out / "model.json").read_text())
        models[learner] = {"dir": out, "lba": {a: doc["metrics"]["lba"][a]["lba"] for a in ("robot", "human")},
                           "fit_time_s": doc["fit_time_s"], "actor_input": doc["actor_input"]}
    if not expert_table:
        return models
    table = work / "expert_table"
    if not table.exists():
        write_policy_model(table, expert_tables(), "expert-table")
    models["expert table"] = {"dir": table, "lba": {"robot": 1.0, "human": 1.0}, "fit_time_s": 0.0,
                              "actor_input": "local"}
    return models


CONDITIONS = {"clean": (0.0, "sensed"), "noisy-sensed": (None, "sensed"), "noisy-inferred": (None, "inferred")}
PERCEIVED = {"perceived": (0.0, "sensed")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_closed_loop"))
    parser.add_argument("--pairs", type=int, default=1000, help="expert joint pairs to train on")
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--seed", type=int, default=100, help="first closed-loop episode seed")
    parser.add_argument("--noise", type=float, default=0.3)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--robot-view", choices=("simulator", "perception"), default="simulator")
    parser.add_argument("--calibration", default=None, help="with perception: cam_robot's hand-eye calibration")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--no-expert-table", action="store_true", help="leave out the expert's table as a model")
    args = parser.parse_args()

    load0 = os.getloadavg()[0]
    t_start = time.perf_counter()
    models = prepare(args.work, args.pairs, args.train_seed, not args.no_expert_table)
    conditions = PERCEIVED if args.robot_view == "perception" else CONDITIONS
    senses = None
    if args.robot_view == "perception":
        senses = PerceivedSensesFactory(calibration=args.calibration, threads=max(1, (os.cpu_count() or 1) // args.jobs))
        senses.check(args.width, args.height)
    view = dict(senses=senses, width=args.width, height=args.height)
    results: dict[str, dict] = {}
    baseline = CL.evaluate(models["dec-airl"]["dir"], CL.ClosedLoopSettings(args.episodes, args.seconds, args.seed,
                                                                            **view),
                           jobs=args.jobs, robots=("expert",))["expert"]
    results["scripted robot (cell)"] = {c: baseline for c in conditions}
    for name, model in models.items():
        results[name] = {}
        for condition, (noise, interaction) in conditions.items():
            if condition == "noisy-sensed" and model["actor_input"] == "local":
                results[name][condition] = results[name]["clean"]  # the channel cannot reach it (docstring)
                continue
            settings = CL.ClosedLoopSettings(args.episodes, args.seconds, args.seed,
                                             noise=args.noise if noise is None else noise, interaction=interaction,
                                             **view)
            t0 = time.perf_counter()
            results[name][condition] = CL.evaluate(model["dir"], settings, jobs=args.jobs, robots=("learned",))["learned"]
            print(f"{name} {condition}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    def cell(r: dict) -> str:
        t = r["total"]
        per = [f"{row['precision'] if row['precision'] is not None else float('nan'):.2f}/"
               f"{row['recall'] if row['recall'] is not None else float('nan'):.2f}/{row['adverse']}"
               for row in r["episodes"]]
        fmt = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
        return (f"{fmt(t['precision'])} / {fmt(t['recall'])} / {t['adverse_per_episode']:.2f} "
                f"(robot's bin {fmt(t['robot_precision'])} / {fmt(t['robot_recall'])}; invalid "
                f"{t['invalid_actions']}) <br> {' '.join(per)}")

    seen_with = f" ({args.calibration or '/tf_static'}, {args.width}x{args.height})" if args.robot_view == "perception" \
        else ""
    print(f"\nnoise {args.noise}; {args.episodes} episodes of {args.seconds:g} s, seeds {args.seed}..; "
          f"trained on {args.pairs} pairs; robot's view: {args.robot_view}{seen_with}; "
          f"cells: team precision / recall / adverse per episode (robot's own bin); then per episode "
          f"precision/recall/adverse\n")
    perceiving = args.robot_view == "perception"
    print("| robot | LBA robot / human | " + " | ".join(conditions) + (" | perception |" if perceiving else " |"))
    print("| --- | --- | " + " | ".join("---" for _ in conditions) + (" | --- |" if perceiving else " |"))
    for name, by_condition in results.items():
        lba = models[name]["lba"] if name in models else None
        lba_text = "–" if lba is None else f"{lba['robot']:.3f} / {lba['human']:.3f}"
        extra = f" | {stats_text(by_condition['perceived']['total'])}" if perceiving else ""
        print(f"| {name} | {lba_text} | " + " | ".join(cell(by_condition[c]) for c in conditions) + extra + " |")
    summary = {name: {c: r["total"] for c, r in by_condition.items()} for name, by_condition in results.items()}
    print(json.dumps({"bench": "closed_loop", "pairs": args.pairs, "episodes": args.episodes, "seconds": args.seconds,
                      "seed": args.seed, "noise": args.noise, "robot_view": args.robot_view,
                      "calibration": args.calibration, "width": args.width, "height": args.height,
                      "models": {k: {"lba": v["lba"], "fit_time_s": v["fit_time_s"]} for k, v in models.items()},
                      "totals": summary, "wall_s": round(time.perf_counter() - t_start, 1),
                      "load_avg": [round(load0, 2), round(os.getloadavg()[0], 2)]}))


if __name__ == "__main__":
    main()
