"""A trajectory dataset's labelled steps beside their ground truth, per agent.

Each step becomes one text line per agent (`/agents/<agent>/labels`): the labelled
state (factor values by name) and action, the true ones, and what disagrees; its level
says what to look at: INFO the label agrees with the truth (or the truth is unknown),
WARN the step is occluded (no label), ERROR the label is wrong. Scalar lanes beside
it: `agree/<factor>` and `agree/action` (1 where seen == true, 0 where not; nothing
where occluded or the truth is unknown), `occluded` (1/0) and `confidence`.

Steps go on the recording's timeline when their `stamp_ns` are recording stamps, so a
dataset extracted from a recording plays over its video; otherwise on a step sequence
(episodes one after another).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd
import rerun as rr

from hrcdata.errors import BadInputError
from hrcdata.datasets.inspection import layout
from hrcdata.datasets.trajectories import DatasetMeta, TrajectoryDataset


@dataclass(frozen=True)
class SelectedSteps:
    """The steps to show and the timeline they go on."""

    steps: pd.DataFrame  # rows of the steps table, sorted by (agent, episode, t)
    timeline: str        # layout.TIMELINE (stamps) or layout.STEP_TIMELINE
    episodes: tuple[int, ...]


def _span(rows: pd.DataFrame) -> str:
    return f"{int(rows['stamp_ns'].min())}..{int(rows['stamp_ns'].max())} ns"


def select_steps(dataset: TrajectoryDataset, where: str, episode: int | None = None,
                 recording_range: tuple[int, int] | None = None, slack_ns: int = 0,
                 truth: Mapping[tuple[str, int], int] | None = None) -> SelectedSteps:
    """The steps to inspect.

    With a recording (its time range): the episode recorded in it, which is `episode`,
    or the only episode whose stamps lie in the range, or, where several do (a batch of
    recordings shares its start time), the one whose ground truth matches the
    recording's `truth` ((agent, stamp) -> true state index) at every step. Without one:
    `episode`, or all episodes; on the stamp timeline when every stamp is a recording
    stamp and the episodes do not overlap in time."""
    steps = dataset.steps
    episodes = sorted(int(e) for e in steps["episode"].unique())
    if episode is not None and episode not in episodes:
        raise BadInputError(f"{where}: no episode {episode} (episodes: {_listing(episodes)})")
    chosen = [episode] if episode is not None else episodes
    if recording_range is not None:
        lo, hi = recording_range[0] - slack_ns, recording_range[1] + slack_ns
        fits = [e for e in chosen if _within(steps[steps["episode"] == e], lo, hi)]
        if not fits:
            subject = f"episode {episode}" if episode is not None else "no episode"
            raise BadInputError(f"{where}: {subject} has stamps within the recording's time ({recording_range[0]}.."
                                f"{recording_range[1]} ns; the dataset's: {_span(steps[steps['episode'].isin(chosen)])}"
                                f", -1 = not from a recording); is the dataset from another recording?")
        if len(fits) > 1 and truth:
            matching = [e for e in fits if _matches_truth(steps[steps["episode"] == e], truth)]
            fits = matching or fits
        if len(fits) > 1:
            raise BadInputError(f"{where}: episodes {_listing(fits)} all lie within the recording's time; "
                                f"pass --episode with the one recorded in it")
        rows = steps[steps["episode"] == fits[0]]
        return SelectedSteps(_sorted(rows), layout.TIMELINE, (fits[0],))
    rows = steps[steps["episode"].isin(chosen)]
    on_stamps = bool((rows["stamp_ns"] >= 0).all()) and _episodes_apart(rows)
    return SelectedSteps(_sorted(rows), layout.TIMELINE if on_stamps else layout.STEP_TIMELINE, tuple(chosen))


def _listing(values) -> str:
    shown = ", ".join(str(v) for v in list(values)[:8])
    return shown + (f", ... ({len(values)} in all)" if len(values) > 8 else "")


def _within(rows: pd.DataFrame, lo: int, hi: int) -> bool:
    stamps = rows["stamp_ns"].to_numpy()
    return bool(len(stamps)) and bool(((stamps >= lo) & (stamps <= hi)).all())


def _matches_truth(rows: pd.DataFrame, truth: Mapping[tuple[str, int], int]) -> bool:
    known = rows.dropna(subset=["gt_state"])
    return len(known) > 0 and all(truth.get((a, int(s))) == int(g)
                                  for a, s, g in zip(known["agent"], known["stamp_ns"], known["gt_state"]))


def _episodes_apart(rows: pd.DataFrame) -> bool:
    spans = rows.groupby("episode")["stamp_ns"].agg(["min", "max"]).sort_values("min")
    return bool((spans["min"].to_numpy()[1:] > spans["max"].to_numpy()[:-1]).all())


def _sorted(rows: pd.DataFrame) -> pd.DataFrame:
    return rows.sort_values(["agent", "episode", "t"]).reset_index(drop=True)


def step_index(selected: SelectedSteps) -> pd.Series:
    """The time of each step on the selected timeline: its stamp, or its place in the
    step sequence (episodes one after another, in order)."""
    rows = selected.steps
    if selected.timeline == layout.TIMELINE:
        return rows["stamp_ns"].astype(np.int64)
    lengths = rows.groupby("episode")["t"].max().sort_index() + 1
    offsets = lengths.cumsum() - lengths
    return (rows["episode"].map(offsets) + rows["t"]).astype(np.int64)


def _time_column(timeline: str, times: np.ndarray) -> rr.TimeColumn:
    if timeline == layout.TIMELINE:
        return rr.TimeColumn(timeline, timestamp=times.astype("datetime64[ns]"))
    return rr.TimeColumn(timeline, sequence=times)


def describe_step(meta: DatasetMeta, row) -> tuple[str, str]:
    """(text, level) of one step (module docstring)."""
    head = f"episode {int(row.episode)} t {int(row.t)}"
    true_state = None if pd.isna(row.gt_state) else int(row.gt_state)
    true_action = None if pd.isna(row.gt_action) else int(row.gt_action)
    truth = (f"true {meta.state_name(true_state) if true_state is not None else '(state unknown)'} "
             f"{meta.action_names[true_action] if true_action is not None else '(action unknown)'}")
    if row.occluded:
        return f"{head}: occluded (confidence {row.confidence:.2f}); {truth}", "WARN"
    seen = f"seen {meta.state_name(int(row.obs_state))} {meta.action_names[int(row.obs_action)]}"
    wrong = []
    if true_state is not None:
        for factor, s, g in zip(meta.state_factors, meta.state_values(int(row.obs_state)), meta.state_values(true_state)):
            if s != g:
                wrong.append(f"{factor.name} {factor.values[s]} is {factor.values[g]}")
    if true_action is not None and int(row.obs_action) != true_action:
        wrong.append(f"action {meta.action_names[int(row.obs_action)]} is {meta.action_names[true_action]}")
    if wrong:
        return f"{head}: {seen}; {truth}; wrong: {', '.join(wrong)}", "ERROR"
    return f"{head}: {seen}; {truth}", "INFO"


def log_steps(stream: rr.RecordingStream, meta: DatasetMeta, selected: SelectedSteps) -> dict[str, int]:
    """Log every selected step (module docstring) as columns; returns agent -> steps."""
    rows = selected.steps
    times = step_index(selected).to_numpy()
    counts = {}
    for agent in meta.agents:
        mine = (rows["agent"] == agent).to_numpy()
        if not mine.any():
            continue
        agent_rows, agent_times = rows[mine], times[mine]
        paths = layout.AgentPaths.of(agent)
        described = [describe_step(meta, row) for row in agent_rows.itertuples(index=False)]
        stream.send_columns(paths.labels, indexes=[_time_column(selected.timeline, agent_times)],
                            columns=rr.TextLog.columns(text=[t for t, _ in described], level=[lv for _, lv in described]))
        occluded = agent_rows["occluded"].to_numpy(bool)
        _scalars(stream, paths.occluded, selected.timeline, agent_times, occluded)
        _scalars(stream, paths.confidence, selected.timeline, agent_times, agent_rows["confidence"].to_numpy())
        _log_agreement(stream, meta, paths, agent_rows, agent_times, occluded, selected.timeline)
        counts[agent] = int(mine.sum())
    return counts


def _log_agreement(stream, meta: DatasetMeta, paths: layout.AgentPaths, rows: pd.DataFrame, times: np.ndarray,
                   occluded: np.ndarray, timeline: str) -> None:
    known = ~occluded & rows["gt_state"].notna().to_numpy()
    if known.any():
        seen = np.array([meta.state_values(int(s)) for s in rows["obs_state"].to_numpy()[known]])
        true = np.array([meta.state_values(int(s)) for s in rows["gt_state"].to_numpy()[known]])
        for k, factor in enumerate(meta.state_factors):
            _scalars(stream, paths.agreement(factor.name), timeline, times[known], seen[:, k] == true[:, k])
    known_action = ~occluded & rows["gt_action"].notna().to_numpy()
    if known_action.any():
        same = rows["obs_action"].to_numpy()[known_action] == rows["gt_action"].to_numpy()[known_action].astype(np.int64)
        _scalars(stream, paths.agreement("action"), timeline, times[known_action], same)


def _scalars(stream, entity: str, timeline: str, times: np.ndarray, values: np.ndarray) -> None:
    stream.send_columns(entity, indexes=[_time_column(timeline, times)],
                        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))
