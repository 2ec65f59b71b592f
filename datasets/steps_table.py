"""The steps table of a trajectory dataset (`datasets.trajectories`): its columns and
their checks. `normalise_steps` gives a table its canonical columns and dtypes (a
version 1 table, or one built in memory without the team columns, gets the whole team
present); `validate_steps` checks every value against the dataset's meta (indices in
range, the team ids and the absent rows consistent); each problem is one line
(`BadInputError`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from hrcdata.errors import BadInputError

if TYPE_CHECKING:
    from hrcdata.datasets.trajectories import DatasetMeta

STEP_COLUMNS = (
    "episode", "t", "agent", "obs_state", "obs_action", "occluded",
    "gt_state", "gt_action", "stamp_ns", "confidence", "team", "absent",
)
# Columns version 2 added: a version 1 table (and one built in memory without them)
# gets the whole team present.
TEAM_COLUMNS = ("team", "absent")
# Columns version 3 added (typed teams); present only in typed steps tables.
TYPE_COLUMNS = ("type", "gesture")


def normalise_steps(steps: pd.DataFrame, meta: "DatasetMeta", strict_team: bool = False) -> pd.DataFrame:
    missing = [c for c in STEP_COLUMNS if c not in steps.columns and c not in TEAM_COLUMNS]
    if missing:
        raise BadInputError(f"steps table lacks columns {missing}")
    steps = steps.copy()
    if "absent" not in steps.columns:
        steps["absent"] = False
    closed = not strict_team and not steps["absent"].fillna(False).astype(bool).any()
    if "team" not in steps.columns or closed:
        steps["team"] = np.int64((1 << len(meta.agents)) - 1)
    typed = [c for c in TYPE_COLUMNS if c in steps.columns]
    if typed and len(typed) != len(TYPE_COLUMNS):
        raise BadInputError(f"steps table has column {typed[0]!r} without {set(TYPE_COLUMNS) - set(typed)}; a typed "
                            f"table has both {' and '.join(TYPE_COLUMNS)}")
    steps = steps.loc[:, list(STEP_COLUMNS) + typed]
    for col in typed:
        steps[col] = steps[col].astype("string")
    for col in ("episode", "t", "obs_state", "obs_action", "stamp_ns", "team"):
        steps[col] = _whole_numbers(steps[col], col, allow_missing=False).astype(np.int64)
    for col in ("gt_state", "gt_action"):
        steps[col] = _whole_numbers(steps[col], col, allow_missing=True).astype("Int64")
    steps["occluded"] = steps["occluded"].astype(bool)
    if steps["absent"].isna().any():
        raise BadInputError(f"column absent has {int(steps['absent'].isna().sum())} missing values; use true or false")
    steps["absent"] = steps["absent"].astype(bool)
    steps["confidence"] = steps["confidence"].astype(np.float64)
    steps["agent"] = steps["agent"].astype(str)
    return steps.reset_index(drop=True)


def _whole_numbers(column: pd.Series, name: str, allow_missing: bool) -> pd.Series:
    """The column unchanged if it holds whole numbers (nulls only where allowed); a
    float column with 2.7 or NaN would otherwise be truncated or crash the cast."""
    if pd.api.types.is_integer_dtype(column.dtype):
        return column
    if column.isna().any() and not allow_missing:
        raise BadInputError(f"column {name} has {int(column.isna().sum())} missing values; "
                            f"use -1 for an occluded observation")
    values = pd.to_numeric(column.dropna(), errors="coerce")
    bad = values.isna() | ~np.isfinite(values.astype(float)) | (values.astype(float) % 1 != 0)
    if bad.any():
        raise BadInputError(f"column {name} must hold whole numbers, found {column.dropna()[bad].iloc[0]!r}")
    return column


def validate_steps(steps: pd.DataFrame, meta: "DatasetMeta") -> None:
    S, A = meta.n_states, meta.n_actions
    if len(steps) == 0:
        raise BadInputError("dataset has no steps (empty episodes?)")
    unknown_agents = set(steps["agent"]) - set(meta.agents)
    if unknown_agents:
        raise BadInputError(f"steps name agents {sorted(unknown_agents)} not listed in the metadata {list(meta.agents)}")

    def check_range(col: str, n: int, what: str, allow_missing: bool):
        v = steps[col]
        v = v.dropna().to_numpy(np.int64) if allow_missing else v.to_numpy(np.int64)
        lo = -1 if col.startswith("obs_") else 0
        bad = (v < lo) | (v >= n)
        if bad.any():
            raise BadInputError(f"column {col} has {int(bad.sum())} values outside the {n} {what} of domain "
                                f"{meta.domain!r} (first: {int(v[bad][0])})")

    check_range("obs_state", S, "states", False)
    check_range("obs_action", A, "actions", False)
    check_range("gt_state", S, "states", True)
    check_range("gt_action", A, "actions", True)
    _validate_team(steps, meta)
    absent = steps["absent"].to_numpy()
    if (steps["occluded"].to_numpy() != ((steps["obs_state"].to_numpy() < 0) & ~absent)).any():
        raise BadInputError("column occluded disagrees with obs_state (-1 must mean occluded, "
                            "unless the agent is absent)")
    if steps.duplicated(["episode", "t", "agent"]).any():
        raise BadInputError("steps repeat an (episode, t, agent) row")
    # Learners treat consecutive rows as consecutive steps: a gap in t would be read as
    # one transition. An unseen step is a row with obs_state = -1, not a missing row.
    per_episode = steps.groupby(["episode", "agent"])["t"].agg(["min", "max", "count"])
    gaps = per_episode[(per_episode["min"] != 0) | (per_episode["max"] != per_episode["count"] - 1)]
    if len(gaps):
        (episode, agent), row = next(iter(gaps.iterrows()))
        raise BadInputError(f"episode {episode} of agent {agent!r}: t must run 0..{row['count'] - 1} without gaps "
                            f"(found {row['min']}..{row['max']}); mark unseen steps with obs_state = -1")


def _validate_team(steps: pd.DataFrame, meta: "DatasetMeta") -> None:
    """The open-team columns: a team id is a non-empty set of the dataset's agents, an
    agent is absent exactly where its bit is clear, and an absent row carries nothing."""
    team = steps["team"].to_numpy(np.int64)
    n_teams = 1 << len(meta.agents)
    bad = (team < 1) | (team >= n_teams)
    if bad.any():
        raise BadInputError(f"column team has {int(bad.sum())} values that are no team of the agents "
                            f"{list(meta.agents)} (a bitmask in [1, {n_teams}), bit i = agents[i]; first: "
                            f"{int(team[bad][0])})")
    bit = steps["agent"].map({a: i for i, a in enumerate(meta.agents)}).to_numpy(np.int64)
    absent = steps["absent"].to_numpy()
    disagree = ((team >> bit) & 1 == 1) == absent
    if disagree.any():
        row = steps[disagree].iloc[0]
        raise BadInputError(f"column absent disagrees with team (episode {row['episode']}, t {row['t']}, agent "
                            f"{row['agent']!r}: team {row['team']}, absent {bool(row['absent'])}); an agent is "
                            f"absent exactly when its bit of the team id is clear")
    filled = (steps["obs_state"].to_numpy() >= 0) | (steps["obs_action"].to_numpy() >= 0) | \
        steps["gt_state"].notna().to_numpy() | steps["gt_action"].notna().to_numpy()
    if (absent & filled).any():
        raise BadInputError(f"{int((absent & filled).sum())} absent rows carry a state or action; an agent "
                            f"outside the team has obs_state and obs_action -1 and no ground truth")
