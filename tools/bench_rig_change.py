"""Benchmark: a recording of a changed cell is labelled as well as one of the default cell.

    .venv/bin/python tools/bench_rig_change.py --out runs/rigchange [--episodes 8 --seconds 60]
        [--width 320 --height 240] [--seed-default 7100 --seed-changed 7200] [--jobs 2]

Records two batches with `hrcdata record sorting` (seeds no development run used): the
default cell, and a changed one (`CHANGED`: another belt speed, rig seed, blemished
share and passer-by rate), each recording carrying its rig (`hrcdata.rig`). Extracts
both with `hrcdata extract` (SA-Net, the default labeler), and the changed batch a
second time read with the default cell's rig (`--rig hrcdata/rigs/sorting-cell.yaml`:
what the pipeline did before the rig travelled with the recording, the bug's
reference). Per episode and agent: state and action accuracy of the steps not occluded
against the truth of their middle frame; per batch: the mean, the standard deviation
and the range over episodes, and whether the changed cell's mean lies within the
default's spread (mean ± one standard deviation). Prints one JSON line; existing
recordings and datasets under --out are kept (delete them to measure anew).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HRCDATA = os.environ.get("HRCDATA_CLI", str(Path(sys.executable).parent / "hrcdata"))
ROOT = Path(__file__).resolve().parents[1]
CHANGED = ["--belt-speed", "0.045", "--rig-seed", "7", "--blemished-fraction", "0.3", "--passerby-rate", "4"]


def _run(args: list[str]) -> None:
    print("+ hrcdata " + " ".join(args), file=sys.stderr, flush=True)
    subprocess.run([HRCDATA, *args], check=True)


def record(out: Path, seed: int, extra: list[str], a) -> list[str]:
    if not out.exists():
        _run(["record", "sorting", "--episodes", str(a.episodes), "--seconds", str(a.seconds), "--width",
              str(a.width), "--height", str(a.height), "--seed", str(seed), "--jobs", str(a.jobs), "--quiet",
              *extra, "--out", str(out)])
    return sorted(str(p) for p in out.glob("*.mcap"))


def extract(files: list[str], out: Path, extra: list[str], jobs: int) -> Path:
    if not out.exists():
        _run(["extract", *files, "--jobs", str(jobs), "--quiet", *extra, "--out", str(out)])
    return out


def per_episode(dataset: Path) -> dict:
    import pandas as pd

    steps = pd.read_parquet(dataset / "steps.parquet")
    out = {}
    for agent, rows in steps.groupby("agent"):
        seen = rows[(rows["obs_state"] >= 0) & rows["gt_state"].notna()]
        by = seen.groupby("episode")
        out[agent] = {"state": (by.apply(lambda r: float((r["obs_state"] == r["gt_state"]).mean()))).tolist(),
                      "action": (by.apply(lambda r: float((r["obs_action"] == r["gt_action"]).mean()))).tolist(),
                      "steps": by.size().tolist(), "occluded": int((rows["obs_state"] < 0).sum())}
    return out


def summary(values: list[float]) -> dict:
    import numpy as np

    v = np.asarray(values, float)
    return {"mean": round(float(v.mean()), 4), "std": round(float(v.std(ddof=1)) if len(v) > 1 else 0.0, 4),
            "min": round(float(v.min()), 4), "max": round(float(v.max()), 4), "n": int(len(v))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seconds", type=float, default=60)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--seed-default", type=int, default=7100)
    p.add_argument("--seed-changed", type=int, default=7200)
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    default = record(a.out / "default", a.seed_default, [], a)
    changed = record(a.out / "changed", a.seed_changed, CHANGED, a)
    runs = {"default": per_episode(extract(default, a.out / "ds-default", [], a.jobs)),
            "changed": per_episode(extract(changed, a.out / "ds-changed", [], a.jobs)),
            "changed_read_with_default_rig": per_episode(extract(
                changed, a.out / "ds-changed-default-rig", ["--rig", str(ROOT / "hrcdata/rigs/sorting-cell.yaml")],
                a.jobs))}
    result = {"bench": "rig_change", "changed": " ".join(CHANGED), "episodes": a.episodes, "seconds": a.seconds,
              "size": f"{a.width}x{a.height}", "seeds": [a.seed_default, a.seed_changed], "runs": {}}
    for name, agents in runs.items():
        result["runs"][name] = {agent: {m: summary(v[m]) for m in ("state", "action")} | {"steps": sum(v["steps"]),
                                                                                          "occluded": v["occluded"]}
                                for agent, v in agents.items()}
    within = {}
    for agent in runs["default"]:
        for m in ("state", "action"):
            d, c = result["runs"]["default"][agent][m], result["runs"]["changed"][agent][m]
            within[f"{agent}_{m}"] = bool(d["mean"] - d["std"] <= c["mean"] <= d["mean"] + d["std"])
    result["changed_mean_within_default_mean_pm_std"] = within
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
