"""Inputs for the inspection tests, made from a recording's ground truth.

- `tracks_from_truth`: a tracks.parquet as `hrcdata perceive` writes it (DESIGN.md
  "Perception outputs"): every true onion in a camera's view, its box the projection
  of a sphere of the onion's size, its point its true centre in the base frame.
- `dataset_from_truth`: a sorting-team trajectory dataset, one step per frame and
  agent, labelled with the truth except for scripted occlusions and errors.

No tests here; tests/test_inspect.py imports it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hrcdata.frames import WORLD_FRAME
from hrcdata.geometry import CameraIntrinsics, invert_transform, transform_points
from hrcdata.recording import Recording
from hrcdata.recording.streams import transform_between

BASE_FRAME = "panda_link0"
ONION_RADIUS_M = 0.038


def truth_by_stamp(recording: Path) -> dict[int, dict]:
    """stamp -> {"objects": ..., "cameras": ..., "agents": ...} of every tick."""
    out: dict[int, dict] = {}
    with Recording(recording) as rec:
        for gt in rec.groundtruth(["objects", "cameras", "agents"]):
            out.setdefault(gt.stamp_ns, {})[gt.key] = gt.data
    return out


def base_from_world(recording: Path) -> np.ndarray:
    with Recording(recording) as rec:
        return transform_between(rec.static_transforms(), BASE_FRAME, WORLD_FRAME)


def tracks_from_truth(recording: Path, camera: str, out: Path, stamps: list[int] | None = None) -> pd.DataFrame:
    """Write and return the tracks of `camera` at `stamps` (default: every frame)."""
    truth = truth_by_stamp(recording)
    T_base_world = base_from_world(recording)
    rng = np.random.default_rng(0)
    rows = []
    for stamp in stamps if stamps is not None else sorted(truth):
        cam = truth[stamp]["cameras"][camera]
        K = CameraIntrinsics.from_K(cam["K"], cam["width"], cam["height"])
        T_camera_world = invert_transform(np.asarray(cam["T_world_camera"]))
        for k, obj in enumerate(truth[stamp]["objects"]):
            centre = transform_points(T_camera_world, np.asarray(obj["position"]))
            if centre[2] < 0.1:
                continue
            u, v = K.project(centre)
            r = K.fx * ONION_RADIUS_M / centre[2]
            if not (r <= u <= K.width - 1 - r and r <= v <= K.height - 1 - r):
                continue
            x, y, z = transform_points(T_base_world, np.asarray(obj["position"]))
            rows.append({"stamp_ns": stamp, "camera": camera, "track_id": k + 1,
                         "label": "onion_blemished" if obj["blemished"] else "onion_good",
                         "score": float(rng.uniform(0.5, 1.0)), "u0": u - r, "v0": v - r, "u1": u + r, "v1": v + r,
                         "x": x, "y": y, "z": z, "frame": BASE_FRAME})
    table = pd.DataFrame(rows).astype({"stamp_ns": np.int64, "track_id": np.int64})
    table.to_parquet(out, index=False)
    return table


def dataset_from_truth(recording: Path, out: Path, *, episode: int = 0, occlude_every: int = 3, wrong_every: int = 4,
                       stamp_shift_ns: int = 0, sampled: bool = False):
    """A sorting-team dataset of one episode: step t of each agent is frame t of the
    recording, labelled with its true (state, action), except every `occlude_every`-th
    step occluded and every `wrong_every`-th (not occluded) with the prediction
    factor flipped. Returns the dataset."""
    from hrcdata.datasets.trajectories import DatasetMeta, TrajectoryDataset
    from hrcdata.irl.domains.sorting_team import state_factors
    from hrcdata.tasks import sorting as S

    truth = truth_by_stamp(recording)
    meta = DatasetMeta(domain="sorting-team", agents=("robot", "human"), state_factors=state_factors(),
                       action_names=S.ACTIONS, provenance={"recordings": [str(recording)]})
    frames = []
    for agent in meta.agents:
        stamps = sorted(truth)
        gt_s = np.array([truth[s]["agents"][agent]["state_index"] for s in stamps])
        gt_a = np.array([truth[s]["agents"][agent]["action_index"] for s in stamps])
        obs_s, obs_a = gt_s.copy(), gt_a.copy()
        t = np.arange(len(stamps))
        for k in t[(t % wrong_every == 1)]:
            values = list(meta.state_values(int(gt_s[k])))
            values[2] = 1 if values[2] != 1 else 2  # prediction: Bad <-> another value
            obs_s[k] = meta.state_index(values)
        occluded = t % occlude_every == 2
        obs_s[occluded], obs_a[occluded] = -1, -1
        frames.append(pd.DataFrame({
            "episode": episode, "t": t, "agent": agent, "obs_state": obs_s, "obs_action": obs_a, "occluded": occluded,
            "gt_state": pd.array(gt_s, dtype="Int64"), "gt_action": pd.array(gt_a, dtype="Int64"),
            "stamp_ns": np.full(len(t), -1) if sampled else np.array(stamps) + stamp_shift_ns,
            "confidence": np.where(occluded, 0.1, 0.9)}))
    dataset = TrajectoryDataset(meta, pd.concat(frames, ignore_index=True))
    dataset.write(out)
    return dataset
