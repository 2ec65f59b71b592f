"""Train the oDec-AIRL and the Dec-AIRL (human always present) model folders of
assembly-open for the assembly cell's closed loop (issue 31 s. 3), then run it:

    nice .venv/bin/python tools/bench_assembly_closed_loop.py --work /tmp/acl --seed 0 --episodes 3

oDec-AIRL: `hrcdata train odec-airl`'s learner on `hrcdata expert assembly-open`'s data;
Dec-AIRL: `assembly_open_experiments.ClosedAssemblyDecAIRL` on the closed expert's
(`--closed`) data, as Table 7.2 trains them (40 iterations, 30 episodes, one seed), each
written with `team_model.write_open_team_model`. Then `hrcdata evaluate closed-loop
WORK/odec --baseline WORK/dec --episodes N --seed S --json` (its JSON into
WORK/closed_loop.json, its lines printed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def train(work: Path, seed: int, iterations: int, episodes: int) -> None:
    import torch

    from hrcdata.irl.assembly_open_data import expert_assembly_dataset
    from hrcdata.irl.assembly_open_experiments import ClosedAssemblyDecAIRL
    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.odec_airl import ODecAIRL
    from hrcdata.irl.open_teams import OpenTeamDemonstrations
    from hrcdata.irl.team_model import write_open_team_model

    torch.set_num_threads(1)
    for name, cls, closed in (("odec", ODecAIRL, False), ("dec", ClosedAssemblyDecAIRL, True)):
        if (work / name / "model.json").is_file():
            print(f"{name}: kept {work / name}", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        demos = OpenTeamDemonstrations.from_dataset(expert_assembly_dataset(episodes, seed=seed, closed=closed))
        learner = cls(AIRLConfig(iterations=iterations, seed=seed)).fit(demos, log_every=iterations)
        write_open_team_model(work / name, learner)
        lba = " ".join(f"{a} {m['lba']:.3f}" for a, m in learner.metrics_.items())
        print(f"{name}: {iterations} iterations, LBA {lba}, {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0, help="training seed (data and learner)")
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--train-episodes", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=3, help="closed-loop episodes (seeds --eval-seed, ...)")
    ap.add_argument("--eval-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    train(args.work, args.seed, args.iterations, args.train_episodes)
    cmd = ["evaluate", "closed-loop", str(args.work / "odec"), "--baseline", str(args.work / "dec"), "--episodes",
           str(args.episodes), "--seed", str(args.eval_seed), "--jobs", str(args.jobs), "--json", "--quiet"]
    print("hrcdata " + " ".join(cmd), file=sys.stderr)
    t0 = time.perf_counter()
    out = subprocess.run([str(Path(sys.executable).parent / "hrcdata"), *cmd], check=True, capture_output=True,
                         text=True).stdout
    (args.work / "closed_loop.json").write_text(out)
    from hrcdata.cli.evaluate import assembly_episode_line, assembly_total_line

    result = json.loads(out)
    for policy in result["policies"].values():
        for row in policy["episodes"]:
            print(assembly_episode_line(row))
    for name, policy in result["policies"].items():
        print(assembly_total_line(name, policy["total"]))
    print(f"human's time saved: {result['human_time_saved']}")
    print(f"closed loop in {time.perf_counter() - t0:.0f} s; JSON in {args.work / 'closed_loop.json'}",
          file=sys.stderr)

if __name__ == "__main__":
    main()
