"""A Hugging Face ``datasets.Dataset``, saved to disk (arrow) by ``save_to_disk``.

One row per exported (episode, t, agent), the columns of ``steps.parquet`` typed:
``agent``, each state factor (``obs_<factor>``, ``gt_<factor>``) and the actions
(``obs_action``, ``gt_action``) are ``ClassLabel`` features with the dataset's names,
-1 where not seen or unknown (ClassLabel's own "no label"); ``obs_state`` / ``gt_state``
keep the flat index (-1 the same); ``reward`` is ``episodes.Rewards``' (0 where not
seen). The dataset's description says where it came from; ``OUT/hrcdata.json`` holds
``episodes.export_metadata`` (load_from_disk reads past it):

    python -c "import datasets; print(datasets.load_from_disk('OUT').features)"

The repository's ``datasets/`` folder is ``hrcdata.datasets``; where a checkout's root is
on ``sys.path`` (``python -c`` or ``python -m`` run there) it would shadow the library
named ``datasets``: ``hf_datasets()`` imports the library past it.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from hrcdata.datasets.exports import episodes as E
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError

_OWN_FOLDER = Path(__file__).resolve().parents[1]  # hrcdata.datasets, the folder named datasets


def _shadows(entry: str) -> bool:
    return (Path(entry or ".").resolve() / "datasets") == _OWN_FOLDER


def hf_datasets():
    """The Hugging Face ``datasets`` module, never this repository's folder of that name."""
    loaded = sys.modules.get("datasets")
    if loaded is not None:
        if Path(getattr(loaded, "__file__", "") or "").resolve().parent == _OWN_FOLDER:
            raise BadInputError("`datasets` was imported from this repository's datasets/ folder (its root is on "
                                "sys.path): run from another folder, or import hrcdata.datasets by that name")
        return loaded
    shadowing = [entry for entry in sys.path if _shadows(entry)]
    kept = list(sys.path)
    sys.path[:] = [entry for entry in sys.path if entry not in shadowing]
    try:
        return importlib.import_module("datasets")
    except ImportError:
        raise BadInputError("--format hf needs the optional extra `export`: pip install 'hrcdata[export]' "
                            "(or bash tools/setup.sh --extras export)") from None
    finally:
        sys.path[:] = kept + [entry for entry in sys.path if entry not in kept]


def features_of(ds: TrajectoryDataset, agents: tuple[str, ...]):
    hf = hf_datasets()
    meta = ds.meta
    columns = {"episode": hf.Value("int64"), "t": hf.Value("int64"), "agent": hf.ClassLabel(names=list(agents)),
               "obs_state": hf.Value("int64")}
    for prefix in ("obs", "gt"):
        if prefix == "gt":
            columns["gt_state"] = hf.Value("int64")
        for f in meta.state_factors:
            columns[f"{prefix}_{f.name}"] = hf.ClassLabel(names=list(f.values))
        columns[f"{prefix}_action"] = hf.ClassLabel(names=list(meta.action_names))
        if prefix == "obs":
            columns.update(occluded=hf.Value("bool"), absent=hf.Value("bool"), team=hf.Value("int64"))
    columns.update(reward=hf.Value("float64"), stamp_ns=hf.Value("int64"), confidence=hf.Value("float64"))
    return hf.Features(columns)


def table_of(ds: TrajectoryDataset, agents: tuple[str, ...], rewards: E.Rewards) -> pd.DataFrame:
    meta = ds.meta
    steps = ds.steps[ds.steps["agent"].isin(agents)].sort_values(["episode", "agent", "t"], kind="stable",
                                                                  key=_agent_order(agents))
    table = {"episode": steps["episode"].to_numpy(np.int64), "t": steps["t"].to_numpy(np.int64),
             "agent": steps["agent"].map({a: i for i, a in enumerate(agents)}).to_numpy(np.int64)}
    reward = np.zeros(len(steps))
    for agent in agents:
        mine = (steps["agent"] == agent).to_numpy()
        reward[mine] = rewards.of(agent, steps["obs_state"].to_numpy(np.int64)[mine],
                                  steps["obs_action"].to_numpy(np.int64)[mine], meta)
    for prefix in ("obs", "gt"):
        state = steps[f"{prefix}_state"].fillna(-1).to_numpy(np.int64)
        action = steps[f"{prefix}_action"].fillna(-1).to_numpy(np.int64)
        table[f"{prefix}_state"] = state
        values = E.encode_states(meta, state, "factors")
        for k, f in enumerate(meta.state_factors):
            table[f"{prefix}_{f.name}"] = np.where(state >= 0, values[:, k], -1)
        table[f"{prefix}_action"] = action
        if prefix == "obs":
            table.update(occluded=steps["occluded"].to_numpy(bool), absent=steps["absent"].to_numpy(bool),
                         team=steps["team"].to_numpy(np.int64))
    table.update(reward=reward, stamp_ns=steps["stamp_ns"].to_numpy(np.int64),
                 confidence=steps["confidence"].to_numpy(np.float64))
    return pd.DataFrame(table)


def _agent_order(agents):
    order = {a: i for i, a in enumerate(agents)}
    return lambda column: column.map(order) if column.name == "agent" else column


def write_hf(ds: TrajectoryDataset, out: Path, *, agent: str | None, rewards: E.Rewards, source: str) -> list[dict]:
    """Save the dataset into ``out`` (a new, empty folder); returns its counts."""
    hf = hf_datasets()
    agents = E.agents_to_export(ds, agent)
    names = [f"{p}_{f.name}" for p in ("obs", "gt") for f in ds.meta.state_factors]
    clash = {n for n in names if names.count(n) > 1 or n in ("obs_state", "gt_state", "obs_action", "gt_action")}
    if clash:
        raise BadInputError(f"state factors named {sorted(clash)} clash with the export's columns")
    table = table_of(ds, agents, rewards)
    rows = ds.steps[ds.steps["agent"].isin(agents)]
    counts = {"episodes": int(rows["episode"].nunique()), "steps": int(len(rows)),
              "occluded_steps": int(rows["occluded"].sum()), "absent_steps": int(rows["absent"].sum())}
    doc = E.export_metadata(ds, agents, rewards, fmt="hf", encoding="factors", team=False, source=source,
                            counts=counts)
    features = features_of(ds, agents)
    info = hf.DatasetInfo(features=features, description=(
        f"hrcdata trajectories of {', '.join(agents)} in domain {ds.meta.domain!r}, one row per (episode, t, agent) "
        f"as perceived (occluded and noisy steps included; -1 = not seen or unknown). Rewards: {rewards.source}. "
        f"hrcdata.json beside the data: factors, actions, counts, observation model, provenance."))
    dataset = hf.Dataset.from_pandas(table, features=features, info=info, preserve_index=False)
    progress = hf.is_progress_bar_enabled()
    hf.disable_progress_bars()
    try:
        dataset.save_to_disk(str(out))
    finally:
        if progress:
            hf.enable_progress_bars()
    (out / "hrcdata.json").write_text(json.dumps(doc) + "\n")
    return [{"id": ",".join(agents), **counts}]
