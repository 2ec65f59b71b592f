"""The imitation writer: runs in imitation's own environment, never imported by hrcdata.

imitation 1.0.1 pins gymnasium ~0.29, which cannot share an environment with
hrcdata's gymnasium 1.x and PettingZoo, so ``hrcdata export --format imitation``
prepares the episodes (``to_imitation.prepare``) and runs this file there as a script
(``python -I imitation_worker.py PREPARED OUT``). It reads the prepared steps with
pandas and writes, per agent, the episodes as ``imitation.data.types.TrajectoryWithRew``
with ``imitation.data.serialize.save`` into ``OUT/<agent>``. It imports nothing of hrcdata.

PREPARED/steps.parquet: one row per (agent, episode, t): ``obs`` (a list of the
encoded state's values), ``final_obs`` (the not-seen observation after the last step,
the same on every row), ``act``, ``rew``, and the flags kept in each step's info:
``occluded``, ``absent``, ``confidence``, ``stamp_ns``, ``t``.
"""

from __future__ import annotations

import sys
from pathlib import Path


def write(prepared: Path, out: Path) -> dict[str, int]:
    import numpy as np
    import pandas as pd
    from imitation.data import serialize
    from imitation.data.types import TrajectoryWithRew

    steps = pd.read_parquet(prepared / "steps.parquet")
    written = {}
    for agent, rows in steps.groupby("agent", sort=False):
        trajectories = []
        for _, ep in rows.sort_values(["episode", "t"]).groupby("episode", sort=True):
            obs = np.array([*ep["obs"].tolist(), ep["final_obs"].iloc[0]], dtype=np.int64)
            if obs.ndim == 2 and obs.shape[1] == 1:
                obs = obs[:, 0]  # a flat index: Discrete observations are scalars
            infos = [{"occluded": bool(r.occluded), "absent": bool(r.absent), "confidence": float(r.confidence),
                      "stamp_ns": int(r.stamp_ns), "t": int(r.t)} for r in ep.itertuples(index=False)]
            trajectories.append(TrajectoryWithRew(obs=obs, acts=ep["act"].to_numpy(np.int64),
                                                  infos=np.array(infos, dtype=object), terminal=False,
                                                  rews=ep["rew"].to_numpy(np.float32)))
        serialize.save(out / str(agent), trajectories)
        written[str(agent)] = len(trajectories)
    return written


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: python -I imitation_worker.py PREPARED_FOLDER OUT_FOLDER")
    import datasets

    datasets.disable_progress_bars()
    counts = write(Path(sys.argv[1]), Path(sys.argv[2]))
    print(" ".join(f"{agent}={n}" for agent, n in counts.items()))
