"""How far the cameras can tell an agent's blemish belief: the prediction factor's ceiling.

    .venv/bin/python tools/prediction_ceiling.py RECORDINGS...

An agent's prediction (its belief that the onion in hand is bad or good) comes, in the
sorting cell's ground truth, from its own eye: at a Detect, whether the blemish faces the
agent's eye; after an Inspect, the onion's truth. The labelers read it off the cameras'
views of that onion (the rig's `verdict_for` cameras). This asks what a labeler
with a PERFECT blemish detector could reach from the cameras alone: from ground truth
only (no perception), at every decision whose true state holds a prediction, the
verdict "bad" if the blemish of the agent's focus onion was visible (the rig's
`blemish_visible`) in the chosen cameras - before its inspection, in a frame from 1 s
before to 0.5 s after the agent chose that onion (what its eye judged at the Detect);
after, in a frame of its Inspect - else "good"; scored against the true prediction, per
agent, for three camera sets: the agent's own side at both moments, every camera at
both, and as the labelers judge (own side at the choice, every camera during an
inspection). Prints one JSON object: per agent and camera set the decisions, the
ceiling's accuracy (and over all decisions, those with an Unknown prediction counted
right, as tools/bench_extract.py's step accuracy counts them), and its misses split into
"bad never shown" (the agent knew a blemish no chosen camera showed) and "good but
shown" (a camera showed a blemish the agent's eye did not see).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from hrcdata.recording import Recording
from hrcdata.tasks.sorting.mdp import AGENTS

BEFORE_NS, AFTER_NS = 1_000_000_000, 500_000_000   # the choice: 1 s before the agent took the onion, 0.5 s after


def _visible(shown, stamps, onion, cams, lo, hi) -> bool:
    return any(onion in shown[t][cam] for t in stamps if lo <= t <= hi for cam in cams)


def episode_counts(path: Path, camera_sets: dict[str, dict[str, tuple[list[str], list[str]]]]) -> dict:
    """{(agent, set name): Counter} of one recording's decisions; a camera set gives per
    agent (cameras judged at the choice, cameras judged during an inspection)."""
    with Recording(path) as rec:
        agents, cameras = {}, {}
        for m in rec.groundtruth(["agents", "cameras"]):
            (agents if m.key == "agents" else cameras)[m.stamp_ns] = m.data
    stamps = sorted(set(agents) & set(cameras))
    shown = {s: {cam: {o["id"] for o in view["objects"] if o.get("blemish_visible")}
                 for cam, view in cameras[s].items()} for s in stamps}
    out = {}
    for agent in AGENTS:
        chosen_at: dict[str, int] = {}
        inspected: dict[str, tuple[int, int]] = {}   # onion -> (its Inspect's start, the next decision)
        previous, open_inspect = None, None
        decisions = []
        for s in stamps:
            a = agents[s][agent]
            onion = a.get("focus_onion")
            if onion is not None and onion != previous:
                chosen_at[onion] = s
            previous = onion
            if not a.get("decision"):
                continue
            if open_inspect is not None:
                inspected[open_inspect[0]] = (open_inspect[1], s)
                open_inspect = None
            if a["action"] == "Inspect" and onion is not None:
                open_inspect = (onion, s)
            prediction = a["state"]["prediction"]
            known = onion is not None and prediction in ("Bad", "Good")
            decisions.append((s, onion if known else None, prediction))
        for name, sets in camera_sets.items():
            at_choice, at_inspection = sets[agent]
            c = Counter()
            for s, onion, prediction in decisions:
                c["all decisions"] += 1
                if onion is None:  # nothing to judge: Unknown, right by any labeler
                    c["all right"] += 1
                    continue
                c["decisions"] += 1
                if onion in inspected and inspected[onion][1] <= s:   # after its inspection
                    seen = _visible(shown, stamps, onion, at_inspection, *inspected[onion])
                else:
                    seen = _visible(shown, stamps, onion, at_choice, chosen_at[onion] - BEFORE_NS,
                                    chosen_at[onion] + AFTER_NS)
                if ("Bad" if seen else "Good") == prediction:
                    c["right"] += 1
                    c["all right"] += 1
                else:
                    c["bad never shown" if prediction == "Bad" else "good but shown"] += 1
            out[(agent, name)] = c
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recordings", nargs="+", type=Path)
    args = parser.parse_args()
    from hrcdata.rigs import default_rig
    from hrcdata.sim.cells.sorting.config import CAMERA_SPECS

    own = default_rig("sorting").verdict()
    every = [spec.name for spec in CAMERA_SPECS]
    camera_sets = {"own side": {a: ([own[a]], [own[a]]) for a in AGENTS},
                   "every camera": {a: (every, every) for a in AGENTS},
                   "as the labelers": {a: ([own[a]], every) for a in AGENTS}}
    total: dict = {}
    for path in args.recordings:
        for key, c in episode_counts(path, camera_sets).items():
            total.setdefault(key, Counter()).update(c)
    result = {"bench": "prediction_ceiling", "recordings": len(args.recordings), "own_side_cameras": own}
    for (agent, name), c in sorted(total.items()):
        n = max(c["decisions"], 1)
        result.setdefault(agent, {})[name] = {
            "decisions": c["decisions"], "accuracy": round(c["right"] / n, 3),
            "all_decisions": c["all decisions"], "accuracy_all": round(c["all right"] / max(c["all decisions"], 1), 3),
            "bad_never_shown": c["bad never shown"], "good_but_shown": c["good but shown"]}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
