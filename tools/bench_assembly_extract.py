"""Benchmark: `hrcdata extract` on assembly recordings (issue 30 s. 3): label accuracy per
factor and action, team-id accuracy, and extraction throughput against bare rendering.

    nice .venv/bin/hrcdata record assembly --episodes 3 --seconds 80 --seed 9500 \\
        --width 320 --height 240 --out /tmp/asm/bench9500
    nice .venv/bin/python tools/bench_assembly_extract.py /tmp/asm/bench9500

Each recording goes through the pipeline `hrcdata extract` runs for the assembly task
(`hrcdata.extraction.Pipeline`: the tag perception of `hrcdata.perception.assembly`, the
rules of `hrcdata.labelers.assembly`); nothing of /groundtruth reaches a label. Each
extracted step is scored against the ground truth of its middle frame (the step rule's
gt columns): per agent TaskName, TaskStatus, Collab, the whole local state and the action
on the steps where the agent is in the team and labelled (the unseen share beside it);
the team id per joint step (the robot's rows: it is in every step) and whether the
human's rows are absent exactly where it is out of the team; and the steps against the
true joint steps (/groundtruth's decision ids).

Throughput: the extraction's wall time per frame against a bare render of the same
frames (`AssemblyCell.render_reference`: every camera once with a bare getCameraImage,
same size), timed in alternating blocks so a shared machine's load hits both; the ratio
is t_render / t_extract (above 1: extraction keeps up with rendering). Prints one JSON line.

`--untracked-reference`: each recording is extracted a second time, right after the
first, with the glove taken from the detector per frame instead of through the tracker
(`AssemblyPerception(glove_tracking=False)`), its scores and throughput under
`untracked_reference`, and the frames with a glove in each.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def score(episodes, task) -> dict:
    out = {}
    for agent in task.agents:
        cols = [e.columns[agent] for e in episodes]
        obs_s = np.concatenate([c["obs_state"] for c in cols])
        obs_a = np.concatenate([c["obs_action"] for c in cols])
        gt_s = np.concatenate([c["gt_state"] for c in cols])
        gt_a = np.concatenate([c["gt_action"] for c in cols])
        absent = np.concatenate([c["absent"] for c in cols])
        present = ~absent & (gt_s >= 0)
        seen = present & (obs_s >= 0)
        entry = {"steps": int(len(obs_s)), "in_team_steps": int(present.sum()),
                 "unseen_share": round(float(1 - seen.sum() / max(1, present.sum())), 4)}
        o = [task.decode_state(int(x)) for x in obs_s[seen]]
        g = [task.decode_state(int(x)) for x in gt_s[seen]]
        for name, _ in task.state_factors:
            entry[name] = round(float(np.mean([getattr(x, attr) == getattr(y, attr) for x, y in zip(o, g)
                                               for attr in [{"task_name": "name", "task_status": "status",
                                                             "collab": "collab"}[name]]])), 4)
        entry["state"] = round(float(np.mean(obs_s[seen] == gt_s[seen])), 4)
        entry["action"] = round(float(np.mean(obs_a[seen] == gt_a[seen])), 4)
        gt_absent = np.concatenate([c["gt_absent"] for c in cols])
        entry["absent_agreement"] = round(float(np.mean(absent[gt_absent >= 0] == (gt_absent[gt_absent >= 0] == 1))), 4)
        out[agent] = entry
    robot = [e.columns["robot"] for e in episodes]
    human = [e.columns["human"] for e in episodes]
    team = np.concatenate([c["team"] for c in robot])
    # The joint steps are shared by both agents' rows (the labeler's decisions): the team's
    # truth at a step is whether the human was in it there.
    gt_team = np.concatenate([np.where(h["gt_absent"] == 1, 1, 3) for h in human])
    out["team_id"] = round(float(np.mean(team == gt_team)), 4)
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", type=Path, help="a folder of assembly recordings (hrcdata record assembly)")
    ap.add_argument("--render-repeats", type=int, default=1, help="bare renders of each episode's frames")
    ap.add_argument("--untracked-reference", action="store_true",
                    help="also extract each recording with the glove per frame, not through the tracker")
    args = ap.parse_args(argv)

    from hrcdata.extraction import extract_episode
    from hrcdata.recording import Recording
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.config import AssemblyCellConfig
    from hrcdata.tasks import task_spec

    task = task_spec("assembly")
    paths = sorted(args.recordings.glob("*.mcap"))
    if not paths:
        sys.exit(f"{args.recordings}: no .mcap recordings")
    load_before = os.getloadavg()
    episodes, t_extract, t_render, frames, true_steps = [], 0.0, 0.0, 0, 0
    reference, t_reference, glove_frames = [], 0.0, {"tracked": 0, "untracked": 0}
    for path in paths:
        with Recording(path) as rec:
            ids = {g.data["robot"]["decision_id"] for g in rec.groundtruth(["agents"])}
            width, height = next(iter(rec.frames())).frames["cam_front"].color.shape[1::-1]
        true_steps += len(ids)
        perception, labeler = _build()
        perception = GloveCounting(perception)
        t0 = time.perf_counter()
        ep = extract_episode(path, perception, labeler)
        t_extract += time.perf_counter() - t0
        episodes.append(ep)
        glove_frames["tracked"] += perception.glove_frames
        if args.untracked_reference:
            from hrcdata.perception.assembly import AssemblyPerception

            untracked = GloveCounting(AssemblyPerception(task, calibration=perception.inner.calibration,
                                                         glove_tracking=False))
            t0 = time.perf_counter()
            reference.append(extract_episode(path, untracked, labeler))
            t_reference += time.perf_counter() - t0
            glove_frames["untracked"] += untracked.glove_frames
        frames += ep.frames
        with AssemblyCell(AssemblyCellConfig(width=width, height=height), seed=0) as cell:
            t0 = time.perf_counter()
            for _ in range(args.render_repeats):
                for _ in range(ep.frames):
                    cell.render_reference()
            t_render += (time.perf_counter() - t0) / args.render_repeats
    result = {"bench": "assembly_extract", "recordings": [p.name for p in paths], "frames": frames,
              "size": f"{width}x{height}", **score(episodes, task),
              "steps_extracted": int(sum(len(e.columns["robot"]["obs_state"]) for e in episodes)),
              "true_joint_steps": true_steps,
              "ms_per_frame": {"extract": round(1e3 * t_extract / frames, 1), "render": round(1e3 * t_render / frames, 1)},
              "throughput_ratio": round(t_render / t_extract, 3),
              "glove_frames": glove_frames["tracked"],
              "load": [round(x, 1) for x in (*load_before[:1], *os.getloadavg()[:1])]}
    if args.untracked_reference:
        result["untracked_reference"] = {
            **score(reference, task), "glove_frames": glove_frames["untracked"],
            "ms_per_frame_extract": round(1e3 * t_reference / frames, 1),
            "throughput_ratio": round(t_render / t_reference, 3)}
    print(json.dumps(result))
    return result


class GloveCounting:
    """A perception as it is, counting the frames in which it saw the glove."""

    def __init__(self, inner):
        self.inner, self.glove_frames = inner, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def scene_frames(self, recording, rig, *args, **kwargs):
        frames = self.inner.scene_frames(recording, rig, *args, **kwargs)
        self.glove_frames += sum(f.glove is not None for f in frames)
        return frames


def _build():
    from hrcdata.extraction import Pipeline
    from hrcdata.rigs.resolve import RigChoice

    return Pipeline(labeler="rules", rig=RigChoice(task="assembly")).build("assembly")


if __name__ == "__main__":
    main()
