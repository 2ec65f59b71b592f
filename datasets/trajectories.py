"""The trajectory dataset format: a folder anyone can open with pandas.

    DATASET/
      dataset.json            format, domain, agents, state factors, actions, counts,
                              observation model file, provenance
      steps.parquet           one row per (episode, t, agent)
      observation_model.npy   optional, [S·A, S·A], row = true (s, a), column = observed;
                              observation_model_<agent>.npy when each agent has its own
                              (dataset.json's "observation_model" names the file, or maps
                              each agent to its file)

Conventions
- A flat state index is a mixed-radix number over the state factors with the FIRST
  factor varying fastest: forest ``x + 4·y``, sorting ``onion + 4·(eef + 4·pred)``.
- The (s, a) index of the observation model is ``s * A + a``.
- ``obs_state`` / ``obs_action`` are -1 where the step is occluded; ``gt_state`` /
  ``gt_action`` are null where the truth is unknown (real recordings).
- ``stamp_ns`` is the stamp (ns since the Unix epoch) of a frame inside the step in
  its recording, -1 where the step comes from no recording (sampled from an MDP).
- Open teams (format version 2): ``team`` is the team id c of the oDec-MDP at the
  row's step, a bitmask of the agents present (bit i = ``agents[i]``); ``absent`` marks
  an agent outside the team at that step: its ``obs_state`` / ``obs_action`` are -1, its
  ``gt_state`` / ``gt_action`` null, and it is not ``occluded`` (nobody was there to be
  seen). A version 1 dataset (no such columns) reads with ``team`` = every agent and
  ``absent`` false; tables built in memory without them get the same.
- Typed teams (format version 3, ``sorting-typed``): ``type`` is the agent's own type at
  the row's step (a name, e.g. ``Fatigued``; null where unknown) and ``gesture`` the
  signal it gave (``ThumbsUp``, ``SpeedUp``, ...; ``none`` where it gave none; null where
  unknown). Only a steps table with these columns is written as version 3; every other
  dataset is still written as version 2, and versions 1 and 2 read as before (no such
  columns: ``TrajectoryDataset.has_types`` is false).

Writing is atomic: files go to a temporary sibling folder that is renamed into place,
so a crash never leaves a half-written dataset that looks whole.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from hrcdata.errors import BadInputError
from hrcdata.datasets.observation_models import validate_observation_model
from hrcdata.datasets.steps_table import STEP_COLUMNS, TEAM_COLUMNS, TYPE_COLUMNS, normalise_steps, validate_steps
from hrcdata.fileio import write_dir_atomically

FORMAT = "hrcdata.trajectories/2"
FORMAT_V1 = "hrcdata.trajectories/1"
FORMAT_TYPED = "hrcdata.trajectories/3"  # version 2 + the type and gesture columns
READABLE_FORMATS = (FORMAT_V1, FORMAT, FORMAT_TYPED)
OBSERVATION_MODEL_FILE = "observation_model.npy"


@dataclass(frozen=True)
class StateFactor:
    """One discrete factor of the state, with the names of its values."""

    name: str
    values: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "values", tuple(str(v) for v in self.values))
        if not self.name or len(self.values) == 0:
            raise ValueError(f"state factor {self.name!r} needs a name and at least one value")
        if len(set(self.values)) != len(self.values):
            raise ValueError(f"state factor {self.name!r} has repeated value names")


@dataclass(frozen=True)
class DatasetMeta:
    """What dataset.json holds (besides the counts, which are derived from the steps)."""

    domain: str
    agents: tuple[str, ...]
    state_factors: tuple[StateFactor, ...]
    action_names: tuple[str, ...]
    provenance: Mapping[str, Any] = field(default_factory=dict)
    mdp_path: str | None = None  # for domain == "custom": the .npz it was built from

    def __post_init__(self):
        object.__setattr__(self, "agents", tuple(self.agents))
        object.__setattr__(self, "state_factors", tuple(self.state_factors))
        object.__setattr__(self, "action_names", tuple(str(a) for a in self.action_names))
        if not self.domain:
            raise ValueError("a dataset needs a domain name ('custom' for a user MDP)")
        if self.domain == "custom" and not self.mdp_path:
            raise ValueError("a 'custom' domain dataset needs mdp_path (the MDP .npz file)")
        if not self.agents or len(set(self.agents)) != len(self.agents):
            raise ValueError(f"agents must be distinct and non-empty, got {self.agents}")
        if not self.state_factors:
            raise ValueError("a dataset needs at least one state factor")
        if not self.action_names or len(set(self.action_names)) != len(self.action_names):
            raise ValueError(f"action names must be distinct and non-empty, got {self.action_names}")

    @property
    def factor_sizes(self) -> tuple[int, ...]:
        return tuple(len(f.values) for f in self.state_factors)

    @property
    def n_states(self) -> int:
        return int(np.prod(self.factor_sizes))

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    def state_index(self, values: Sequence[int]) -> int:
        """Flat index of per-factor value indices (first factor fastest)."""
        index, radix = 0, 1
        for v, size in zip(values, self.factor_sizes, strict=True):
            if not 0 <= v < size:
                raise ValueError(f"factor value {v} outside [0, {size})")
            index += int(v) * radix
            radix *= size
        return index

    def state_values(self, index: int) -> tuple[int, ...]:
        """Per-factor value indices of a flat state index."""
        if not 0 <= index < self.n_states:
            raise ValueError(f"state index {index} outside [0, {self.n_states})")
        out = []
        for size in self.factor_sizes:
            out.append(int(index % size))
            index //= size
        return tuple(out)

    def state_name(self, index: int) -> str:
        """Readable name, e.g. ``(onion=InFront, eef=InFront, pred=Good)``."""
        parts = [f"{f.name}={f.values[v]}" for f, v in zip(self.state_factors, self.state_values(index))]
        return "(" + ", ".join(parts) + ")"

    def to_json(self) -> dict[str, Any]:
        return {
            "domain": self.domain,
            "mdp_path": self.mdp_path,
            "agents": list(self.agents),
            "state_factors": [{"name": f.name, "values": list(f.values)} for f in self.state_factors],
            "action_names": list(self.action_names),
            "provenance": dict(self.provenance),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> "DatasetMeta":
        return cls(
            domain=doc["domain"],
            agents=tuple(doc["agents"]),
            state_factors=tuple(StateFactor(f["name"], tuple(f["values"])) for f in doc["state_factors"]),
            action_names=tuple(doc["action_names"]),
            provenance=doc.get("provenance", {}),
            mdp_path=doc.get("mdp_path"),
        )


@dataclass(frozen=True)
class Trajectory:
    """One agent's episode as integer arrays; -1 marks an occluded / unknown entry."""

    obs_state: np.ndarray
    obs_action: np.ndarray
    gt_state: np.ndarray
    gt_action: np.ndarray
    episode: int = 0
    absent: np.ndarray | None = None  # open teams: the agent outside the team (None: never)
    team: np.ndarray | None = None  # open teams: the team id at each step

    @property
    def occluded(self) -> np.ndarray:
        """Steps the agent was in the team but unseen (an absent step is not occluded)."""
        if self.absent is None:
            return self.obs_state < 0
        return (self.obs_state < 0) & ~self.absent

    def __len__(self) -> int:
        return len(self.obs_state)


class TrajectoryDataset:
    """A trajectory dataset in memory: metadata, the steps table and the observation model.

    observation_model: one [S·A, S·A] model for every agent, or {agent: model} when the
    agents are seen through different cameras (an extracted team dataset); None = exact
    observations. `observation_model_for(agent)` gives an agent's.

    A steps table without absent rows is a closed team: its `team` is every agent of
    `meta` (set here, so tables taken from datasets with other agents, e.g. one agent's
    each, join into one); `strict_team` (reading a version 2 file) checks it instead."""

    def __init__(self, meta: DatasetMeta, steps: pd.DataFrame,
                 observation_model: np.ndarray | Mapping[str, np.ndarray] | None = None, *,
                 strict_team: bool = False):
        self.meta = meta
        self.steps = normalise_steps(steps, meta, strict_team)
        validate_steps(self.steps, meta)
        self.observation_models: dict[str, np.ndarray] | None = None
        self.shared_observation_model = True
        if isinstance(observation_model, Mapping):
            unknown = set(observation_model) - set(meta.agents)
            if unknown:
                raise BadInputError(f"observation models for agents {sorted(unknown)} not in the dataset "
                                    f"(agents: {', '.join(meta.agents)})")
            self.shared_observation_model = False
            self.observation_models = {
                agent: validate_observation_model(model, meta.n_states, meta.n_actions, where=f"agent {agent!r}")
                for agent, model in observation_model.items()}
        elif observation_model is not None:
            model = validate_observation_model(observation_model, meta.n_states, meta.n_actions)
            self.observation_models = {agent: model for agent in meta.agents}

    @property
    def observation_model(self) -> np.ndarray | None:
        """The model of the first agent (of the only one, in single-agent datasets)."""
        return self.observation_model_for(self.meta.agents[0])

    def observation_model_for(self, agent: str) -> np.ndarray | None:
        if self.observation_models is None:
            return None
        return self.observation_models.get(agent)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_arrays(
        cls,
        meta: DatasetMeta,
        episodes: Iterable[Mapping[str, Any]],
        agent: str | None = None,
        observation_model: np.ndarray | None = None,
    ) -> "TrajectoryDataset":
        """Build from per-episode arrays: obs_state, obs_action (-1 occluded) and optionally
        gt_state, gt_action (-1 unknown), stamp_ns, confidence, and for open teams
        ``absent`` (bool) and ``team`` (the team id; default every agent). Episodes are
        numbered in order unless an episode mapping carries ``episode``."""
        agent = agent if agent is not None else meta.agents[0]
        frames = []
        for k, ep in enumerate(episodes):
            obs_s = np.asarray(ep["obs_state"], dtype=np.int64)
            n = len(obs_s)
            obs_a = np.asarray(ep["obs_action"], dtype=np.int64)
            gt_s = np.asarray(ep.get("gt_state", np.full(n, -1)), dtype=np.int64)
            gt_a = np.asarray(ep.get("gt_action", np.full(n, -1)), dtype=np.int64)
            absent = np.asarray(ep.get("absent", np.zeros(n, dtype=bool)), dtype=bool)
            team = np.asarray(ep.get("team", np.full(n, (1 << len(meta.agents)) - 1)), dtype=np.int64)
            if not (len(obs_a) == len(gt_s) == len(gt_a) == len(absent) == len(team) == n):
                raise ValueError(f"episode {k}: obs_state, obs_action, gt_state, gt_action, absent, team "
                                 f"differ in length")
            frames.append(pd.DataFrame({
                "episode": np.full(n, ep.get("episode", k), dtype=np.int64),
                "t": np.arange(n, dtype=np.int64),
                "agent": agent,
                "obs_state": obs_s,
                "obs_action": obs_a,
                "occluded": (obs_s < 0) & ~absent,
                "gt_state": pd.array(np.where(gt_s < 0, None, gt_s), dtype="Int64"),
                "gt_action": pd.array(np.where(gt_a < 0, None, gt_a), dtype="Int64"),
                # A frame of the step in its recording (ns since the Unix epoch); -1 for a
                # step that comes from no recording (sampled from an MDP).
                "stamp_ns": np.asarray(ep.get("stamp_ns", np.full(n, -1)), dtype=np.int64),
                "confidence": np.asarray(ep.get("confidence", np.where((obs_s < 0) & ~absent, 0.0, 1.0)),
                                         dtype=np.float64),
                "team": team,
                "absent": absent,
            }))
        steps = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(STEP_COLUMNS))
        return cls(meta, steps, observation_model)

    # ------------------------------------------------------------------ access
    @property
    def has_types(self) -> bool:
        """The steps carry the type and gesture columns (format version 3)."""
        return all(c in self.steps.columns for c in TYPE_COLUMNS)

    @property
    def format(self) -> str:
        """The format version ``write`` writes: 3 for a typed steps table, else 2."""
        return FORMAT_TYPED if self.has_types else FORMAT

    @property
    def n_episodes(self) -> int:
        return int(self.steps["episode"].nunique())

    def trajectories(self, agent: str | None = None) -> list[Trajectory]:
        """One Trajectory per episode for an agent (default: the first agent)."""
        agent = agent if agent is not None else self.meta.agents[0]
        if agent not in self.meta.agents:
            raise BadInputError(f"agent {agent!r} is not in this dataset (agents: {', '.join(self.meta.agents)})")
        rows = self.steps[self.steps["agent"] == agent].sort_values(["episode", "t"])
        out = []
        for episode, ep in rows.groupby("episode", sort=True):
            out.append(Trajectory(
                obs_state=ep["obs_state"].to_numpy(np.int64),
                obs_action=ep["obs_action"].to_numpy(np.int64),
                gt_state=ep["gt_state"].fillna(-1).to_numpy(np.int64),
                gt_action=ep["gt_action"].fillna(-1).to_numpy(np.int64),
                episode=int(episode),
                absent=ep["absent"].to_numpy(bool),
                team=ep["team"].to_numpy(np.int64),
            ))
        return out

    def counts(self) -> dict[str, int]:
        return {
            "episodes": self.n_episodes,
            "steps": int(len(self.steps)),
            "occluded_steps": int(self.steps["occluded"].sum()),
            "absent_steps": int(self.steps["absent"].sum()),
            "states": self.meta.n_states,
            "actions": self.meta.n_actions,
        }

    # ------------------------------------------------------------------ I/O
    def write(self, path: str | os.PathLike) -> Path:
        """Write the dataset folder atomically; returns its path."""
        path = Path(path)

        def write_into(tmp: Path):
            self.steps.to_parquet(tmp / "steps.parquet", index=False)
            doc = {"format": self.format, **self.meta.to_json(), "counts": self.counts(),
                   "observation_model": None}
            if self.observation_models is not None:
                if self.shared_observation_model:
                    np.save(tmp / OBSERVATION_MODEL_FILE, self.observation_model)
                    doc["observation_model"] = OBSERVATION_MODEL_FILE
                else:
                    doc["observation_model"] = {}
                    for agent, model in self.observation_models.items():
                        name = f"observation_model_{_safe_name(agent)}.npy"
                        np.save(tmp / name, model)
                        doc["observation_model"][agent] = name
            (tmp / "dataset.json").write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")

        return write_dir_atomically(path, write_into)

    @classmethod
    def read(cls, path: str | os.PathLike) -> "TrajectoryDataset":
        """Read and validate a dataset folder; bad input raises BadInputError (one line)."""
        path = Path(path)
        meta_file, steps_file = path / "dataset.json", path / "steps.parquet"
        if not path.is_dir():
            raise BadInputError(f"{path}: not a dataset folder (expected dataset.json and steps.parquet)")
        for f in (meta_file, steps_file):
            if not f.is_file():
                raise BadInputError(f"{path}: missing {f.name}; is this an hrcdata trajectory dataset?")
        doc = _read_dataset_json(meta_file)
        try:
            meta = DatasetMeta.from_json(doc)
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"{meta_file}: bad metadata ({err})") from None
        try:
            steps = pd.read_parquet(steps_file)
        except Exception as err:  # pyarrow raises several types for corrupt files
            raise BadInputError(f"{steps_file}: unreadable parquet ({type(err).__name__}: {err})") from None
        if doc["format"] != FORMAT_V1:
            needed = TEAM_COLUMNS + (TYPE_COLUMNS if doc["format"] == FORMAT_TYPED else ())
            missing = [c for c in needed if c not in steps.columns]
            if missing:
                raise BadInputError(f"{steps_file}: a {doc['format']} steps table lacks columns {missing}")
        entry = doc.get("observation_model")
        if isinstance(entry, Mapping):
            model = {str(agent): _load_model(path, name) for agent, name in entry.items()}
        else:
            model = _load_model(path, entry) if entry else None
        try:
            return cls(meta, steps, model, strict_team=doc["format"] != FORMAT_V1)
        except BadInputError as err:
            raise BadInputError(f"{path}: {err}") from None


def _read_dataset_json(path: Path) -> dict:
    """dataset.json of a readable format version, or one line naming the file."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise BadInputError(f"{path}: not a readable trajectory dataset ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") not in READABLE_FORMATS:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise BadInputError(f"{path}: format {found!r} is not {' or '.join(map(repr, READABLE_FORMATS))}; "
                            f"is this an hrcdata trajectory dataset?")
    return doc


def _safe_name(agent: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in agent)


def _load_model(folder: Path, name) -> np.ndarray:
    """A model file named in dataset.json: data only (no pickles), and inside the folder."""
    if not isinstance(name, str):
        raise BadInputError(f"{folder / 'dataset.json'}: observation_model must name a file, got {name!r}")
    model_file = (folder / name).resolve()
    if folder.resolve() not in model_file.parents:
        raise BadInputError(f"{folder / 'dataset.json'}: observation model {name!r} points outside the dataset folder")
    try:
        return np.load(model_file, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise BadInputError(f"{model_file}: unreadable observation model ({err})") from None
