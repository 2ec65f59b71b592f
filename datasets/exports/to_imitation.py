"""imitation's trajectories (BC, GAIL, AIRL, DAgger read them), written by imitation.

imitation 1.0.1 pins gymnasium ~0.29, so it lives in an environment of its own
(``bash tools/setup.sh --extras imitation`` makes ``.venv/imitation``;
``HRCDATA_IMITATION_PYTHON`` names another interpreter). This module imports none of
imitation: it prepares the episodes as a table (``prepare``), runs
``imitation_worker.py`` there, and adds ``hrcdata.json`` (``episodes.export_metadata``):

    OUT/<agent>/     imitation.data.serialize.save of one TrajectoryWithRew per episode
    OUT/hrcdata.json the source's factors, actions, counts, spaces, rewards, observation model

imitation's learners are single-agent: one agent's trajectories each, no joint team.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from hrcdata.datasets.exports import episodes as E
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError

PYTHON_VARIABLE = "HRCDATA_IMITATION_PYTHON"
VENV = (".venv", "imitation")  # inside .venv: ignored, and removed with it
WORKER = Path(__file__).with_name("imitation_worker.py")
SETUP_HINT = (f"make it with `bash tools/setup.sh --extras imitation` ({'/'.join(VENV)} in the checkout) "
              f"or set {PYTHON_VARIABLE} to a Python that has imitation 1.0.1")


def imitation_python() -> Path:
    """The interpreter of imitation's environment, checked to import imitation."""
    given = os.environ.get(PYTHON_VARIABLE)
    if given:
        python, where = Path(given), f"{PYTHON_VARIABLE}={given}"
    else:
        # A checkout (or an editable install): the environment sits beside the packages.
        python = Path(__file__).resolve().parents[2].joinpath(*VENV, "bin", "python")
        where = str(python)
    if not python.exists():
        raise BadInputError(f"--format imitation needs imitation's own environment ({where} does not exist): "
                            f"{SETUP_HINT}")
    failure = _import_failure(str(python))
    if failure:
        raise BadInputError(f"--format imitation: {where} cannot import imitation ({failure}); {SETUP_HINT}")
    return python


@functools.lru_cache(maxsize=None)
def _import_failure(python: str) -> str | None:
    """None where ``python`` imports imitation (asked once per process: it takes seconds)."""
    probe = subprocess.run([python, "-I", "-c", "import imitation"], capture_output=True, text=True)
    return None if probe.returncode == 0 else _last_line(probe.stderr)


def prepare(ds: TrajectoryDataset, agents: tuple[str, ...], rewards: E.Rewards,
            encoding: str) -> tuple[pd.DataFrame, list[E.AgentEpisode]]:
    """The table the worker reads: one row per (agent, episode, t) with the encoded
    observation, the final (not-seen) observation, action, reward and info flags."""
    meta = ds.meta
    final = E.encode_states(meta, np.array([-1]), encoding).reshape(1, -1)[0].tolist()
    frames, episodes = [], []
    for agent in agents:
        for ep in E.agent_episodes(ds, agent, rewards):
            obs = E.encode_states(meta, ep.state, encoding).reshape(len(ep), -1)
            frames.append(pd.DataFrame({
                "agent": agent, "episode": ep.episode, "t": ep.t, "obs": list(obs), "final_obs": [final] * len(ep),
                "act": E.encode_actions(meta, ep.action), "rew": ep.reward, "occluded": ep.occluded,
                "absent": ep.absent, "confidence": ep.confidence, "stamp_ns": ep.stamp_ns}))
            episodes.append(ep)
    return pd.concat(frames, ignore_index=True), episodes


def write_imitation(ds: TrajectoryDataset, out: Path, *, agent: str | None, rewards: E.Rewards, encoding: str,
                    source: str, python: Path | None = None) -> list[dict]:
    """Write into ``out`` (a new, empty folder); returns per agent its folder and counts."""
    if agent == E.TEAM:
        raise BadInputError("--format imitation takes one agent's trajectories (its learners are single-agent); "
                            "export the joint team with --format minari --agent team")
    agents = E.agents_to_export(ds, agent)
    python = python or imitation_python()
    table, episodes = prepare(ds, agents, rewards, encoding)
    prepared = out / ".prepared"
    prepared.mkdir()
    table.to_parquet(prepared / "steps.parquet", index=False)
    # -I: the worker's folder (which holds modules of hrcdata) and PYTHONPATH stay off sys.path.
    run = subprocess.run([str(python), "-I", str(WORKER), str(prepared), str(out)], capture_output=True, text=True,
                         cwd=out)
    if run.returncode != 0:
        raise BadInputError(f"--format imitation: the writer in {python} failed ({_last_line(run.stderr)})")
    for path in sorted(prepared.iterdir()):
        path.unlink()
    prepared.rmdir()
    counts = E.counts_of(episodes)
    doc = E.export_metadata(ds, agents, rewards, fmt="imitation", encoding=encoding, team=False, source=source,
                            counts=counts)
    (out / "hrcdata.json").write_text(json.dumps(doc) + "\n")
    return [{"id": a, **E.counts_of([e for e in episodes if e.agent == a])} for a in agents]


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else "no message"
