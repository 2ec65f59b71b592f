"""What `hrcdata inspect` is given, opened and checked before anything is written.

    with Inspection.open(classify_inputs(paths), FrameOptions(every=2)) as inspection:
        write_rrd("out.rrd", inspection)          # or spawn_viewer(inspection)

Inputs: one recording (anything `hrcdata.recording.Recording` reads), one trajectory
dataset folder, tracks.parquet files (their recording is required). Every mismatch
(tracks of another recording or camera, a dataset whose stamps do not meet the
recording's) is refused here, in one line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import rerun as rr

from hrcdata.errors import BadInputError
from hrcdata.recording import Recording
from hrcdata.datasets.inspection import layout
from hrcdata.datasets.inspection.labels import SelectedSteps, log_steps, select_steps
from hrcdata.datasets.inspection.recording_view import (FrameOptions, RecordingCounts, RecordingView,
                                                        read_agent_truth)
from hrcdata.datasets.inspection.tracks import Tracks, check_tracks_fit, read_tracks
from hrcdata.datasets.inspection.transforms import resolve_base_frame
from hrcdata.datasets.trajectories import TrajectoryDataset

TRACKS_FILE = "tracks.parquet"
DATASET_FILE = "dataset.json"
_RECORDING_SUFFIXES = (".mcap", ".bag", ".zstd", ".db3")
# Stamps of tracks and datasets may lie this far outside the recording's log-time
# range (header stamps run ahead of or behind log times by the rig's latency).
SLACK_NS = 1_000_000_000


@dataclass(frozen=True)
class InspectInputs:
    recording: Path | None = None
    dataset: Path | None = None
    tracks: tuple[Path, ...] = ()

    @property
    def paths(self) -> list[Path]:
        return [p for p in (self.recording, self.dataset, *self.tracks) if p is not None]


def classify_inputs(paths: Iterable[Path], tracks: Iterable[Path] = (), dataset: Path | None = None) -> InspectInputs:
    """Sort the given paths: a folder with dataset.json is a dataset, a .parquet file (or
    a folder holding tracks.parquet) is a tracks file, anything else a recording."""
    recordings, datasets, track_files = [], [dataset] if dataset is not None else [], []
    for path in map(Path, tracks):
        track_files.append(path / TRACKS_FILE if path.is_dir() else path)
    for path in map(Path, paths):
        if not path.exists():
            raise BadInputError(f"{path}: no such file or folder")
        if path.is_dir() and (path / DATASET_FILE).is_file():
            datasets.append(path)
        elif path.is_dir() and (path / TRACKS_FILE).is_file():
            track_files.append(path / TRACKS_FILE)
        elif path.is_file() and path.suffix == ".parquet":
            track_files.append(path)
        else:
            recordings.append(path)
    for kind, found in (("recording", recordings), ("dataset", datasets)):
        if len(found) > 1:
            raise BadInputError(f"inspect shows one {kind} at a time, got {found[0]} and {found[1]}")
    if track_files and not recordings:
        raise BadInputError(f"{track_files[0]}: tracks are drawn over their recording's images; pass the recording "
                            f"too (hrcdata inspect REC.mcap --tracks {track_files[0]})")
    if not recordings and not datasets:
        raise BadInputError("nothing to inspect: pass a recording, a trajectory dataset folder or both")
    return InspectInputs(recordings[0] if recordings else None, datasets[0] if datasets else None, tuple(track_files))


def _open_recording(path: Path, recover: bool = False) -> Recording:
    try:
        return Recording(path, recover=recover)
    except BadInputError as err:
        if path.is_dir() or path.name.endswith(_RECORDING_SUFFIXES):
            raise
        raise BadInputError(f"{err}; inspect takes a recording, a trajectory dataset folder ({DATASET_FILE}) or a "
                            f"{TRACKS_FILE} file") from None


def _merge_tracks(tables: Sequence[Tracks]) -> Tracks | None:
    if not tables:
        return None
    if len(tables) == 1:
        return tables[0]
    import pandas as pd

    frames = {t.frame for t in tables if t.frame is not None}
    if len(frames) > 1:
        raise BadInputError(f"{tables[0].path} and {tables[1].path}: the tracks are in different base frames "
                            f"({', '.join(sorted(frames))})")
    rows = pd.concat([t.rows for t in tables], ignore_index=True)
    if rows.duplicated(["camera", "stamp_ns", "track_id"]).any():
        raise BadInputError(f"{tables[0].path} and {tables[1].path} hold the same detections; pass each tracks file once")
    return Tracks(tables[0].path, rows)


@dataclass
class InspectionSummary:
    """What was logged."""

    recording: RecordingCounts | None = None
    steps: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        parts = []
        if self.recording is not None:
            r = self.recording
            cams = len(r.images)
            parts.append(f"{r.frames_logged} frames of {cams} camera{'s' * (cams != 1)}")
            if r.boxes:
                parts.append(f"{r.boxes} boxes")
            if r.cloud_points:
                parts.append(f"{r.cloud_points / max(1, r.frames_logged * cams):.0f} cloud points per image")
        for agent, n in self.steps.items():
            parts.append(f"{n} labelled steps of {agent}")
        return ", ".join(parts) or "nothing"


class Inspection:
    """The opened, checked inputs and the blueprint; `log(stream)` writes them."""

    def __init__(self, inputs: InspectInputs, options: FrameOptions, recording: Recording | None,
                 dataset: TrajectoryDataset | None, tracks: Tracks | None, base_frame: str | None,
                 selected: SelectedSteps | None):
        self.inputs, self.options = inputs, options
        self.recording, self.dataset, self.tracks = recording, dataset, tracks
        self.base_frame, self.selected = base_frame, selected
        self.notes: list[str] = []
        labels = set(layout.CLASS_COLOURS) | set(tracks.labels if tracks is not None else ())
        self.classes = layout.ClassTable(labels)
        self.view = (RecordingView(recording, base_frame, self.classes, options, tracks, self.notes)
                     if recording is not None else None)
        if self.view is not None and tracks is not None:
            check_tracks_fit(tracks, recording.path, recording.intrinsics, recording.source.time_range,
                             self.view.static_poses, SLACK_NS)

    @classmethod
    def open(cls, inputs: InspectInputs, options: FrameOptions = FrameOptions(), *, base_frame: str | None = None,
             episode: int | None = None, recover: bool = False) -> "Inspection":
        dataset = TrajectoryDataset.read(inputs.dataset) if inputs.dataset is not None else None
        tracks = _merge_tracks([read_tracks(p, inputs.recording) for p in inputs.tracks])
        if inputs.recording is None:
            selected = select_steps(dataset, str(inputs.dataset), episode)
            return cls(inputs, options, None, dataset, None, None, selected)
        recording = _open_recording(inputs.recording, recover)  # recover: frames that do not decode are dropped
        try:
            where = str(inputs.recording)
            first_tf = next(iter(recording.transforms()), None)
            base = resolve_base_frame(base_frame, recording.static_transforms(), first_tf.transforms if first_tf else (),
                                      where, (str(tracks.path), tracks.frame) if tracks and tracks.frame else None)
            selected = None
            if dataset is not None:
                time_range = recording.source.time_range
                if time_range is None:
                    raise BadInputError(f"{where}: the container gives no time range to place {inputs.dataset} on")
                selected = select_steps(dataset, f"{inputs.dataset} (labels for {where})", episode, time_range,
                                        SLACK_NS, truth=_truth_if_needed(recording, dataset, episode))
            return cls(inputs, options, recording, dataset, tracks, base, selected)
        except BaseException:
            recording.close()
            raise

    # -- what the viewer shows
    @property
    def cameras(self) -> tuple[str, ...]:
        return self.recording.camera_names if self.recording is not None else ()

    @property
    def agents(self) -> tuple[str, ...]:
        agents = list(self.dataset.meta.agents) if self.dataset is not None else []
        if self.view is not None:
            agents += [a for a in self.view.agents if a not in agents]
        return tuple(agents)

    @property
    def timeline(self) -> str:
        if self.recording is None and self.selected is not None:
            return self.selected.timeline
        return layout.TIMELINE

    def blueprint(self):
        placed = [T for T in (self.view.static_poses.values() if self.view is not None else ()) if T is not None]
        return layout.blueprint(self.cameras, self.agents, base_frame=self.base_frame, timeline=self.timeline,
                                with_boxes=self.tracks.cameras if self.tracks is not None else (),
                                eye=layout.eye_behind(placed[0]) if placed else None)

    def expected_frames(self) -> int | None:
        """Frames `log` will log (for a progress bar), where the container says."""
        if self.recording is None:
            return None
        reference = self.recording.default_reference()
        stream = next(s for s in self.recording.streams if s.camera == reference)
        count = self.recording.message_count(stream.topics.color)
        if count is None:
            return None
        frames = -(-count // self.options.every)
        return min(frames, self.options.max_frames) if self.options.max_frames else frames

    # -- logging
    def log(self, stream: rr.RecordingStream, on_frame: Callable[[int], None] | None = None) -> InspectionSummary:
        # One timeline: rerun's own log_time and log_tick would add two more.
        stream.set_log_time_enabled(False)
        stream.set_log_tick_enabled(False)
        self.classes.log(stream)
        summary = InspectionSummary(notes=self.notes)
        if self.view is not None:
            self.view.log_static(stream)
            summary.recording = self.view.log(stream, on_frame)
        if self.selected is not None:
            selected = self.selected
            counts = summary.recording
            if counts is not None and counts.stopped_early and counts.last_stamp_ns is not None:
                rows = selected.steps[selected.steps["stamp_ns"] <= counts.last_stamp_ns]
                selected = SelectedSteps(rows.reset_index(drop=True), selected.timeline, selected.episodes)
            summary.steps = log_steps(stream, self.dataset.meta, selected)
        return summary

    def close(self) -> None:
        if self.recording is not None:
            self.recording.close()

    def __enter__(self) -> "Inspection":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _truth_if_needed(recording: Recording, dataset: TrajectoryDataset, episode: int | None) -> dict:
    """The recording's truth, read only where it may be needed to tell episodes apart."""
    if episode is not None or dataset.n_episodes < 2 or dataset.steps["gt_state"].isna().all():
        return {}
    return read_agent_truth(recording)
