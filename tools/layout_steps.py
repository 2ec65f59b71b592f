"""Before/after check for a change of layout: the same recordings, extracted with the
code before and after, must give the same steps line for line.

Recordings are not tracked and their bytes differ between machines (SIMD kernels round
pixels differently), so the check records its own episodes here, once, and keeps them:

    # before the change (on the old code):
    python tools/layout_steps.py record --out runs/layout            # default-cell episodes, fixed seeds
    python tools/layout_steps.py extract --recordings runs/layout/recordings --out runs/layout/before
    # after the change:
    python tools/layout_steps.py extract --recordings runs/layout/recordings --out runs/layout/after \
        [--perceive-args '--workspace none']     # where a default changed on purpose
    python tools/layout_steps.py compare runs/layout/before runs/layout/after

It drives the CLI only (`hrcdata record sorting`, `hrcdata extract`, `hrcdata perceive`),
so it keeps working across a change of the library's layout. `extract` runs every
labeler (sanet, rules) and `perceive` with its defaults; `compare` reads each
steps.parquet / tracks.parquet of both folders and prints one JSON line: identical or
the first rows that differ. Exit 0 when identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

# The CLI of the interpreter running this script (HRCDATA_CLI overrides: another checkout's).
import os
HRCDATA = [os.environ.get("HRCDATA_CLI", str(Path(sys.executable).parent / "hrcdata"))]
# Seeds no development run used for anything else; short default-cell episodes.
SEEDS = (9101, 9102, 9103)
SECONDS = 24
LABELERS = ("sanet", "rules")
# Columns that hold what the pipeline decided; provenance (paths, versions) may change.
STEP_COLUMNS = ["episode", "t", "agent", "obs_state", "obs_action", "occluded", "gt_state", "gt_action",
                "stamp_ns", "confidence"]
TRACK_COLUMNS = ["recording", "stamp_ns", "camera", "track_id", "label", "score", "u0", "v0", "u1", "v1",
                 "x", "y", "z", "frame"]


def _run(args: list[str]) -> None:
    print("+ hrcdata " + " ".join(args[len(HRCDATA):]), file=sys.stderr, flush=True)
    subprocess.run(args, check=True)


def record(out: Path, seeds=SEEDS, seconds=SECONDS) -> None:
    recordings = out / "recordings"
    for seed in seeds:
        target = recordings / f"seed{seed}"
        if target.exists():
            continue
        _run(HRCDATA + ["record", "sorting", "--episodes", "1", "--seconds", str(seconds), "--seed", str(seed),
                        "--out", str(target), "--quiet"])


def mcaps(recordings: Path) -> list[str]:
    return sorted(str(p) for p in recordings.rglob("*.mcap"))


def extract(recordings: Path, out: Path, jobs: int = 2, perceive_args: tuple[str, ...] = ()) -> None:
    files = mcaps(recordings)
    if not files:
        sys.exit(f"layout_steps: no .mcap under {recordings}")
    out.mkdir(parents=True, exist_ok=True)
    for labeler in LABELERS:
        _run(HRCDATA + ["extract", *files, "--labeler", labeler, "--out", str(out / f"extract-{labeler}"),
                        "--overwrite", "--jobs", str(jobs), "--quiet"])
    _run(HRCDATA + ["perceive", *files, "--out", str(out / "perceive"), "--overwrite", "--jobs", str(jobs),
                    "--quiet", *perceive_args])


def _table(path: Path, columns: list[str]):
    import pandas as pd

    frame = pd.read_parquet(path)
    if "recording" in frame.columns:  # paths may be spelled differently; the file name is the episode
        frame["recording"] = frame["recording"].map(lambda p: Path(str(p)).name)
    keep = [c for c in columns if c in frame.columns]
    return frame[keep].reset_index(drop=True)


def compare(before: Path, after: Path) -> bool:
    import pandas as pd

    report, same = {}, True
    for name, columns in [(f"extract-{l}/steps.parquet", STEP_COLUMNS) for l in LABELERS] + \
                         [("perceive/tracks.parquet", TRACK_COLUMNS)]:
        a, b = before / name, after / name
        if not a.exists() or not b.exists():
            report[name] = "missing in " + ("before" if not a.exists() else "after")
            same = False
            continue
        ta, tb = _table(a, columns), _table(b, columns)
        if list(ta.columns) != list(tb.columns) or len(ta) != len(tb):
            report[name] = {"rows": [len(ta), len(tb)], "columns": [list(ta.columns), list(tb.columns)]}
            same = False
            continue
        equal = (ta == tb) | (ta.isna() & tb.isna())
        bad = ~equal.all(axis=1)
        if bad.any():
            rows = list(bad[bad].index[:5])
            report[name] = {"rows": len(ta), "differing_rows": int(bad.sum()),
                            "first": pd.concat([ta.loc[rows], tb.loc[rows]], keys=["before", "after"])
                            .to_dict(orient="index").__repr__()[:2000]}
            same = False
        else:
            report[name] = {"rows": len(ta), "identical": True}
    print(json.dumps({"identical": same, "tables": report}))
    return same


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--seconds", type=int, default=SECONDS)
    e = sub.add_parser("extract")
    e.add_argument("--recordings", type=Path, required=True)
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--jobs", type=int, default=2)
    e.add_argument("--perceive-args", default="", help="extra arguments of `hrcdata perceive`, e.g. "
                   "'--workspace none' where the code before had no workspace by default")
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.cmd == "record":
        record(args.out, seconds=args.seconds)
    elif args.cmd == "extract":
        extract(args.recordings, args.out, args.jobs, tuple(args.perceive_args.split()))
    else:
        return 0 if compare(args.before, args.after) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
