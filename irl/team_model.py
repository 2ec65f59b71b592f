"""Team model folders: what ``hrcdata train {dec-airl,central-airl,bc}`` writes and a
closed-loop driver reads.

    MODEL_DIR/
      model.json            format, learner, domain, agents, action names, actor input,
                            hyperparameters, dataset and its fingerprint, pair counts,
                            iterations, fit time, metrics (LBA, execution), history
      policy_robot.csv      the robot's action probabilities
      policy_human.csv      the human's
      checkpoint.pt         the final training state (torch.save of state dicts;
                            torch.load(..., weights_only=True))

A policy CSV has a column ``state`` (the agent's flat local index,
``hrcdata.tasks.sorting.encode_state``) and one column per action name holding
probabilities; centralised models (``actor_input`` ``global``) add a column
``other_state`` (the other agent's flat local index): one row per joint state (a
``global`` policy ignores the interaction factors, so rows differing only there are
equal). This is
the table the thesis loaded into its robot's state machine.

``TeamPolicy.load(MODEL_DIR)`` reads it back without torch: ``probabilities(agent,
state[, other_state])`` and ``action(agent, state[, other_state])`` (the first most
probable action), so a closed-loop driver can query the robot's policy per local
state at every decision.

Open teams (``hrcdata train odec-airl``, ``write_open_team_model``): model.json has
``actor_input`` "local+team", the team id as ``conditioning`` and ``policy_rows`` saying
which rows are written; policy_<agent>.csv (agent_0 …) has columns ``team``, ``state``
and one per action, one row per (team id, local state) the demonstrations visit with the
agent present (7560 local states per team id in firefighting-open, 231 in assembly-open:
the rest are left to the checkpoint's actors). ``OpenTeamPolicy.load(MODEL_DIR)`` reads it
back without torch.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from hrcdata.errors import BadInputError
from hrcdata.fileio import read_json_document
from hrcdata.irl.sorting_team_env import ACTOR_INPUTS
from hrcdata.tasks import sorting as S

MODEL_FORMAT = "hrcdata.team-model/1"
MODEL_FILE = "model.json"
CHECKPOINT_FILE = "checkpoint.pt"
_ROW_SUM_TOL = 1e-6


def policy_file(agent: str) -> str:
    return f"policy_{agent}.csv"


def policy_frame(table: np.ndarray) -> pd.DataFrame:
    """One agent's table ([96, 6] local or [96, 96, 6] global) as the CSV's rows."""
    table = np.asarray(table, dtype=np.float64)
    n = S.N_LOCAL_STATES
    if table.ndim == 2:
        frame = pd.DataFrame({"state": np.arange(n)})
        flat = table
    else:
        grid = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
        frame = pd.DataFrame({"state": grid[:, 0], "other_state": grid[:, 1]})
        flat = table.reshape(n * n, S.N_ACTIONS)
    for a, name in enumerate(S.ACTIONS):
        frame[name] = flat[:, a]
    return frame


def write_policy_tables(folder: Path, tables: np.ndarray) -> dict[str, str]:
    """policy_<agent>.csv for robot and human into ``folder``; returns agent -> file name."""
    files = {}
    for i, agent in enumerate(S.AGENTS):
        files[agent] = policy_file(agent)
        own_first = tables[i] if tables[i].ndim == 2 or i == 0 else tables[i].transpose(1, 0, 2)
        policy_frame(own_first).to_csv(folder / files[agent], index=False, float_format="%.10g")
    return files


def read_policy_table(path: Path, actor_input: str) -> np.ndarray:
    """An agent's table back from its CSV ([96, 6] or [96, 96, 6]); bad files are one line."""
    n, names = S.N_LOCAL_STATES, list(S.ACTIONS)
    keys = ["state"] if actor_input == "local" else ["state", "other_state"]
    try:
        frame = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise BadInputError(f"{path}: unreadable policy table ({type(err).__name__}: {err})") from None
    missing = [c for c in keys + names if c not in frame.columns]
    if missing:
        raise BadInputError(f"{path}: policy table lacks columns {missing} (expected {keys + names})")
    expected = n if actor_input == "local" else n * n
    if len(frame) != expected:
        raise BadInputError(f"{path}: {len(frame)} rows, expected {expected} (one per "
                            f"{'local' if actor_input == 'local' else 'joint'} state)")
    idx = frame[keys].to_numpy()
    probs = frame[names].to_numpy(dtype=np.float64)
    if not np.isfinite(probs).all() or (probs < 0).any() or \
            (np.abs(probs.sum(axis=1) - 1.0) > _ROW_SUM_TOL).any():
        raise BadInputError(f"{path}: probabilities must be finite, non-negative and sum to 1 per row")
    if ((idx < 0) | (idx >= n)).any():
        raise BadInputError(f"{path}: state indices must lie in [0, {n})")
    table = np.full((n,) * len(keys) + (S.N_ACTIONS,), np.nan)
    table[tuple(idx.T)] = probs
    if np.isnan(table).any():
        raise BadInputError(f"{path}: repeated states; every {'local' if len(keys) == 1 else 'joint'} "
                            f"state needs exactly one row")
    return table


@dataclass(frozen=True)
class TeamPolicy:
    """A learned team policy (module docstring). ``tables`` [2, 96, 6] (local) or
    [2, 96, 96, 6] (global, indexed [robot state, human state] for both agents, as
    ``team_metrics`` takes them)."""

    tables: np.ndarray
    actor_input: str
    learner: str = ""
    agents: tuple[str, ...] = S.AGENTS
    action_names: tuple[str, ...] = S.ACTIONS

    @classmethod
    def load(cls, model_dir: str | Path) -> "TeamPolicy":
        model_dir = Path(model_dir)
        doc_path = model_dir / MODEL_FILE
        doc = read_json_document(doc_path, MODEL_FORMAT, "team model")
        actor_input = doc.get("actor_input")
        if actor_input not in ACTOR_INPUTS:
            raise BadInputError(f"{doc_path}: actor_input must be one of {', '.join(ACTOR_INPUTS)}, "
                                f"got {actor_input!r}")
        try:
            files = [model_dir / doc["policy_files"][agent] for agent in S.AGENTS]
        except (KeyError, TypeError):
            raise BadInputError(f"{doc_path}: policy_files must name a table for each of {', '.join(S.AGENTS)}") from None
        tables = [read_policy_table(f, actor_input) for f in files]
        if actor_input != "local":  # the CSV has the agent's own state first; internally [robot, human]
            tables[1] = tables[1].transpose(1, 0, 2)
        tables = np.stack(tables)
        return cls(tables, actor_input, learner=str(doc.get("learner", "")))

    def _index(self, agent: str):
        if agent not in self.agents:
            raise ValueError(f"agent must be one of {self.agents}, got {agent!r}")
        return self.agents.index(agent)

    def probabilities(self, agent: str, state: int, other_state: int | None = None) -> np.ndarray:
        """π_agent(· | state) [6]; a centralised model also needs ``other_state``."""
        table = self.tables[self._index(agent)]
        if self.actor_input == "local":
            return table[int(state)].copy()
        if other_state is None:
            raise ValueError("a centralised policy conditions on both agents' states: pass other_state")
        robot, human = (state, other_state) if agent == self.agents[0] else (other_state, state)
        return table[int(robot), int(human)].copy()

    def action(self, agent: str, state: int, other_state: int | None = None) -> int:
        """The first most probable action index."""
        return int(np.argmax(self.probabilities(agent, state, other_state)))

    def action_name(self, agent: str, state: int, other_state: int | None = None) -> str:
        return self.action_names[self.action(agent, state, other_state)]


def model_doc(learner: str, actor_input: str) -> dict:
    """The part of model.json that `TeamPolicy.load` reads."""
    return {"format": MODEL_FORMAT, "learner": learner, "domain": "sorting-team", "agents": list(S.AGENTS),
            "action_names": list(S.ACTIONS), "actor_input": actor_input,
            "policy_files": {a: policy_file(a) for a in S.AGENTS}}


def write_policy_model(out: str | Path, tables: np.ndarray, learner: str, actor_input: str = "local") -> dict:
    """A model folder of given policy tables only (no checkpoint): e.g. the scripted
    expert's table (`team_metrics.expert_tables`) as a reference for a closed-loop run."""
    from hrcdata.fileio import write_dir_atomically

    doc = model_doc(learner, actor_input)

    def write_into(tmp: Path):
        write_policy_tables(tmp, np.asarray(tables, dtype=np.float64))
        (tmp / MODEL_FILE).write_text(json.dumps(doc, indent=2) + "\n")

    write_dir_atomically(Path(out), write_into)
    return doc


def write_team_model(out: str | Path, learner, dataset: str | Path | None = None, execution_episodes: int = 200) -> dict:
    """Write a fitted team learner's model folder atomically; returns model.json's content.
    ``execution`` in the metrics: ``team_metrics.execute`` of the learned robot beside
    the scripted human, the human's state seen exactly (seed 0)."""
    import dataclasses

    import torch

    from hrcdata import __version__
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.irl import team_metrics

    doc = {
        **model_doc(learner.name, learner.actor_input), "checkpoint": CHECKPOINT_FILE,
        "dataset": None if dataset is None else str(dataset), "dataset_fingerprint": learner.demos_.fingerprint(),
        "demonstrations": learner.demos_.counts, "config": dataclasses.asdict(learner.config),
        "device": str(learner.device), "torch_version": torch.__version__, "package_version": __version__,
        "iterations": int(learner.n_iter_), "fit_time_s": round(float(learner.fit_time_), 3),
        "metrics": {"lba": learner.metrics_,
                    "execution": team_metrics.execute(learner.policies_, episodes=execution_episodes)},
        "history": learner.history_,
    }

    def write_into(tmp: Path):
        write_policy_tables(tmp, learner.policies_)
        learner.save_checkpoint(tmp / CHECKPOINT_FILE, learner.fit_time_)
        (tmp / MODEL_FILE).write_text(json.dumps(doc, indent=2) + "\n")

    write_dir_atomically(Path(out), write_into)
    return doc


# ---------------------------------------------------------------------------- open teams
OPEN_POLICY_ROWS = ("the (team id, local state) pairs the expert data visits with the agent present; the local "
                    "state space has 7560 states per team id, the others are not written (checkpoint.pt holds "
                    "the actors, which give every state)")


def open_policy_frame(table: np.ndarray, rows: np.ndarray, action_names) -> pd.DataFrame:
    """One agent's rows of an open-team table [2^N, S, A]: columns team, state, one per action."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 2)
    frame = pd.DataFrame({"team": rows[:, 0], "state": rows[:, 1]})
    probs = table[rows[:, 0], rows[:, 1]]
    for a, name in enumerate(action_names):
        frame[name] = probs[:, a]
    return frame


def write_open_team_model(out: str | Path, learner, dataset: str | Path | None = None) -> dict:
    """Write a fitted open-team learner's (``odec_airl.ODecAIRL``) model folder atomically:
    model.json, policy_<agent>.csv (columns team, state and the action probabilities, for
    the (team, state) pairs the demonstrations visit with the agent present) and
    checkpoint.pt; returns model.json's content."""
    import dataclasses

    import torch

    from hrcdata import __version__
    from hrcdata.fileio import write_dir_atomically

    demos = learner.demos_
    actions = learner.team_.action_names
    agents = list(demos.agents)
    visited = {}
    for i, agent in enumerate(agents):
        present = demos.states[:, i] >= 0
        visited[agent] = np.unique(np.stack([demos.team[present], demos.states[present, i]], axis=1), axis=0)
    doc = {
        "format": MODEL_FORMAT, "learner": learner.name, "domain": learner.domain, "agents": agents,
        "action_names": list(actions), "actor_input": "local+team",
        "conditioning": "the team id c (bitmask of the agents present, bit i = agents[i]), one-hot, "
                        "appended to the actors', critic's and discriminator's inputs",
        "policy_files": {a: policy_file(a) for a in agents}, "policy_rows": OPEN_POLICY_ROWS,
        "policy_row_counts": {a: int(len(v)) for a, v in visited.items()}, "checkpoint": CHECKPOINT_FILE,
        "dataset": None if dataset is None else str(dataset), "dataset_fingerprint": demos.fingerprint(),
        "demonstrations": demos.counts, "config": dataclasses.asdict(learner.config),
        "device": str(learner.device), "torch_version": torch.__version__, "package_version": __version__,
        "iterations": int(learner.n_iter_), "fit_time_s": round(float(learner.fit_time_), 3),
        "metrics": {"lba": learner.metrics_}, "history": learner.history_,
    }

    def write_into(tmp: Path):
        for i, agent in enumerate(agents):
            open_policy_frame(learner.policies_[i], visited[agent], actions).to_csv(
                tmp / policy_file(agent), index=False, float_format="%.10g")
        learner.save_checkpoint(tmp / CHECKPOINT_FILE, learner.fit_time_)
        (tmp / MODEL_FILE).write_text(json.dumps(doc, indent=2) + "\n")

    write_dir_atomically(Path(out), write_into)
    return doc


@dataclass(frozen=True)
class OpenTeamPolicy:
    """An open-team model folder read back without torch (``write_open_team_model``):
    ``rows[agent]`` maps (team id, local state) to the action probabilities written."""

    rows: dict
    agents: tuple[str, ...]
    action_names: tuple[str, ...]
    learner: str = ""

    @classmethod
    def load(cls, model_dir: str | Path) -> "OpenTeamPolicy":
        model_dir = Path(model_dir)
        doc_path = model_dir / MODEL_FILE
        doc = read_json_document(doc_path, MODEL_FORMAT, "team model")
        if doc.get("actor_input") != "local+team":
            raise BadInputError(f"{doc_path}: not an open-team model (actor_input {doc.get('actor_input')!r}); "
                                f"read it with TeamPolicy.load")
        try:
            agents, names = tuple(doc["agents"]), tuple(doc["action_names"])
            files = {a: model_dir / doc["policy_files"][a] for a in agents}
        except (KeyError, TypeError):
            raise BadInputError(f"{doc_path}: agents, action_names and policy_files are needed") from None
        rows = {}
        for agent, path in files.items():
            try:
                frame = pd.read_csv(path)
            except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
                raise BadInputError(f"{path}: unreadable policy table ({type(err).__name__}: {err})") from None
            missing = [c for c in ("team", "state", *names) if c not in frame.columns]
            if missing:
                raise BadInputError(f"{path}: policy table lacks columns {missing}")
            probs = frame[list(names)].to_numpy(np.float64)
            if not np.isfinite(probs).all() or (probs < 0).any() or \
                    (np.abs(probs.sum(axis=1) - 1.0) > _ROW_SUM_TOL).any():
                raise BadInputError(f"{path}: probabilities must be finite, non-negative and sum to 1 per row")
            keys = list(zip(frame["team"].astype(int), frame["state"].astype(int)))
            if len(set(keys)) != len(keys):
                raise BadInputError(f"{path}: repeated (team, state) rows")
            rows[agent] = dict(zip(keys, probs))
        return cls(rows, agents, names, learner=str(doc.get("learner", "")))

    def probabilities(self, agent: str, team: int, state: int) -> np.ndarray:
        if agent not in self.rows:
            raise ValueError(f"agent must be one of {self.agents}, got {agent!r}")
        try:
            return self.rows[agent][(int(team), int(state))].copy()
        except KeyError:
            raise KeyError(f"{agent} in team {team}, state {state}: not among the written rows (the states the "
                           f"expert data visits); the model's checkpoint.pt holds the actors") from None

    def action(self, agent: str, team: int, state: int) -> int:
        """The first most probable action index."""
        return int(np.argmax(self.probabilities(agent, team, state)))
