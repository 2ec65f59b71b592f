"""Recordings -> a trajectory dataset of their task (`hrcdata extract`; the sorting
task's domain is `sorting-team`).

Per recording (one episode):
1. perception turns the camera frames (and /tf for the robot's own hand) into
   `SceneFrame`s: where each agent's hand is and which onions the camera facing it
   sees, in the world frame, each with the agent's verdict on it from the camera on
   the agent's own side (`hrcdata.labelers.scene`, the rig's `verdict_for` cameras);
2. a labeler labels each frame with each agent's local state (the flat index of
   `hrcdata.tasks.sorting`) and action: the rule-based labeler from the scene
   (`labelers.sorting.rules`), or the SA-Net-style network from the facing camera's frames
   with the prediction and interaction from the scene (`labelers.sorting.sanet`), its frame
   posteriors decoded into decisions under the task's grammar (`labelers.sorting.decoding`,
   `--decoder grammar`, the default: each frame carries the decision it belongs to)
   or taken frame by frame (`--decoder frames`); a frame labelled with less than
   `min_confidence` counts as unseen;
3. `labelers.steps.collapse` turns the frame labels into one step per decision (the
   rule is documented there), unseen stretches into occluded steps (-1);
4. where the recording has /groundtruth, each step gets the ground truth of its middle
   frame: the decision state and the action being executed (`gt_state`, `gt_action`).
   Ground truth is read for that only: it never shapes a label.

Rows: one per (episode, t, agent) for `robot` and `human`, each agent's t counting its
own decisions; `stamp_ns` is the stamp of the step's middle frame in its recording.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

from hrcdata.errors import BadInputError
from hrcdata.extraction.episodes import (ExtractConfig, EpisodeSteps, _truth_by_stamp, load_episode, save_episode,
                                         sha256_file, steps_of_labels)
from hrcdata.labelers.scene import SceneFrame
from hrcdata.labelers.steps import FrameLabel
from hrcdata.rigs.resolve import RigChoice, resolve_rig

class Perception(Protocol):
    """Turns a recording into scene frames (one per synchronised frame), read with its rig."""

    name: str

    def scene_frames(self, recording, rig, on_synced=None) -> list[SceneFrame]: ...


class Labeler(Protocol):
    name: str

    def label(self, recording, scene: list[SceneFrame], rig, frames=None) -> dict[str, list[FrameLabel]]: ...


def extract_episode(path, perception: Perception, labeler: Labeler, config: ExtractConfig = ExtractConfig(),
                    sha256: str | None = None, rig: RigChoice = RigChoice(), recover: bool = False,
                    on_perceived=None, typed: bool = False, typed_labeler: str = "nets",
                    typed_weights: str | None = None) -> EpisodeSteps:
    """Steps of one recording (module docstring), read with the rig `rig` picks
    (`hrcdata.rigs.resolve_rig`: a --rig file, the recording's own, the task's default).
    With `recover`, frames whose images do not decode are dropped and listed in the
    episode's note (which the dataset's provenance keeps). `on_perceived` (a perception
    that tracks, e.g. `DetectorPerception`, only) sees the perception pass's
    `PerceivedRecording`: the tracks the steps were labelled from, without a second pass.
    `typed`: the typed labels too (`hrcdata.extraction.typed`; a typed recording only),
    by `typed_labeler` ("nets", with `typed_weights`, None the shipped ones; or "rules")."""
    from hrcdata.recording import Recording

    with Recording(path, recover=recover) as recording:
        resolved = resolve_rig(recording, rig)
        # A labeler that reads camera frames gathers them in perception's pass: one read.
        collector = labeler.frame_collector(resolved.spec) if hasattr(labeler, "frame_collector") else None
        typing = None
        if typed:
            from hrcdata.extraction.typed import TypedLabelling
            typing = TypedLabelling(recording, resolved.spec, path, typed_labeler, typed_weights)
        extra = {} if on_perceived is None else {"on_perceived": on_perceived}
        scene = perception.scene_frames(recording, resolved.spec,
                                        on_synced=typing.chain(collector) if typing else collector, **extra)
        if not scene:
            raise BadInputError(f"{path}: no synchronised frames to extract (an empty episode)")
        labels = labeler.label(recording, scene, resolved.spec, frames=collector)
        if typing:
            typing.read_joints(recording, [f.stamp_ns for f in scene], resolved.spec)
            labels = typing.relabel(labels, scene)
        truth = _truth_by_stamp(recording)
        dropped = list(dict.fromkeys(recording.dropped))
    out = steps_of_labels(path, sha256 or sha256_file(Path(path)), [f.stamp_ns for f in scene], labels, truth,
                          config, task=resolved.spec.task)
    if typing:
        typing.apply(out, [f.stamp_ns for f in scene], truth)
    recovered = f"--recover dropped {len(dropped)}: " + " | ".join(dropped) if dropped else None
    # A labeler standing in for the one asked for says so (e.g. the assembly rules for extract's default sanet).
    substituted = getattr(labeler, "note", None)
    out.rig, out.note = resolved.provenance(), "; ".join(n for n in (resolved.note, recovered, substituted) if n) or None
    return out


# ----------------------------------------------------------------------------- batches
@dataclass(frozen=True)
class PipelineOptions:
    """The files and kinds the perception and the labeler load (None: the shipped ones)."""

    detector: str | None = None          # a kind (`detectors.loading.KINDS`); None: classical, or centernet
                                         # when detector_weights are given
    detector_weights: str | None = None
    calibration: str | None = None       # a calibration YAML (hrcdata calibrate); None: /tf_static
    labeler_weights: str | None = None   # SA-Net weights
    blemish: bool | str = True           # the blemish classifier: True the shipped one, a path, False none
    recover: bool = False                # --recover: drop the frames that do not decode, listed in the provenance
    typed_weights: str | None = None     # the typed labeler's weights (labeler train-typed); None: the shipped ones

    def given(self) -> dict[str, str]:
        """The options that differ from the defaults, as text (the provenance's)."""
        return {k: str(v) for k, v in asdict(self).items()
                if v is not None and not (k == "blemish" and v is True) and not (k == "recover" and v is False)}


@dataclass(frozen=True)
class Pipeline:
    """What to run on each recording, by name (picklable: workers build their own)."""

    perception: str = "detector"   # "detector" (labelers.tracked_scene) or "oracle" (evaluation only)
    labeler: str = "rules"
    config: ExtractConfig = field(default_factory=ExtractConfig)
    options: PipelineOptions = field(default_factory=PipelineOptions)
    rig: RigChoice = field(default_factory=RigChoice)   # which rig each recording is read with
    typed: bool = False                                 # the typed labels too (extract --typed)
    typed_labeler: str = "nets"                         # how: the learned classifiers or the rules

    def build(self, task: str | None = None) -> tuple[Perception, Labeler]:
        """The perception and the labeler of `task` (default the rig choice's), the latter
        (and the oracle, or a perception of the task's own) from the task's labelling
        package (`hrcdata.labelers.task_labelling`)."""
        from hrcdata.labelers import task_labelling
        from hrcdata.tasks import task_spec

        task = task_spec(task or self.rig.task)
        options, labelling = self.options, task_labelling(task)
        if self.perception == "oracle":
            perception = labelling.oracle_perception(task)
        elif hasattr(labelling, "make_perception"):  # a task whose labelling reads a perception of its own
            perception = labelling.make_perception(task, options)
        else:
            from hrcdata.labelers.tracked_scene import make_perception
            perception = make_perception(options.detector_weights, options.calibration, options.detector,
                                         blemish=options.blemish)
        labeler = labelling.make_labeler(self.labeler, task, weights=options.labeler_weights, decoder=self.config.decoder,
                                         min_frames=self.config.min_frames)
        return perception, labeler

    def describe(self) -> dict:
        return {"perception": self.perception, "labeler": self.labeler, "extract": asdict(self.config),
                "options": self.options.given(), "rig_choice": self.rig.describe(),
                **({"typed": True, "typed_labeler": self.typed_labeler} if self.typed else {})}

    def weight_files(self) -> list[Path]:
        """The network weights this pipeline loads (the shipped ones where none are given)."""
        options, files = self.options, []
        if self.perception == "detector":
            from hrcdata.detectors.loading import resolve_kind, weight_files

            weights = options.detector_weights
            files += weight_files(resolve_kind(options.detector, weights), weights, options.blemish)
        from hrcdata.labelers import task_labelling
        files += task_labelling(self.rig.task).labeler_weight_files(self.labeler, options.labeler_weights)
        if self.typed and self.typed_labeler == "nets":
            from hrcdata.labelers.sorting.typed_nets import SHIPPED_WEIGHTS
            files.append(Path(options.typed_weights) if options.typed_weights else SHIPPED_WEIGHTS)
        return files

    def key(self) -> str:
        """What `--resume` matches done recordings by: the settings and the content of
        the weights they load (new shipped weights are a new pipeline)."""
        import json
        weights = {str(p): sha256_file(p) for p in self.weight_files() if p.is_file()}
        if self.rig.rig_file:  # an edited rig file is a new pipeline
            weights[self.rig.rig_file] = sha256_file(Path(self.rig.rig_file))
        described = json.dumps({**self.describe(), "weights": weights}, sort_keys=True)
        return hashlib.sha256(described.encode()).hexdigest()[:16]


def recording_task(path, rig: RigChoice = RigChoice()) -> str:
    """The task a recording is of: its rig's (`resolve_rig`: a --rig file, the recording's
    own record, the task named), so each recording gets its task's labelling."""
    from hrcdata.recording import Recording

    with Recording(path) as recording:
        return resolve_rig(recording, rig).spec.task


@dataclass(frozen=True)
class _Job:
    path: str
    sha256: str
    pipeline: Pipeline


def _run(job: _Job) -> EpisodeSteps | str:
    """One recording; bad input is one line (the batch goes on), a bug raises."""
    from hrcdata.errors import HrcdataError

    try:
        perception, labeler = job.pipeline.build(recording_task(job.path, job.pipeline.rig))
        return extract_episode(job.path, perception, labeler, job.pipeline.config, sha256=job.sha256,
                               rig=job.pipeline.rig, recover=job.pipeline.options.recover, typed=job.pipeline.typed,
                               typed_labeler=job.pipeline.typed_labeler, typed_weights=job.pipeline.options.typed_weights)
    except HrcdataError as err:
        return str(err)


@dataclass
class BatchExtract:
    episodes: list[EpisodeSteps]
    failures: list[tuple[str, str]]   # (recording, one-line error)
    reused: int                       # recordings skipped by --resume (their steps came from the cache)


def extract_batch(recordings, pipeline: Pipeline, *, jobs: int = 1, executor=None, cache_dir: Path | None = None,
                  resume: bool = False, on_done=None) -> BatchExtract:
    """Every recording through `pipeline`, in `jobs` processes (or on a Dask cluster),
    keeping the input order. With `cache_dir`, each recording's steps are kept there
    under its content hash and the pipeline's settings, so `resume` skips the
    recordings already done (a changed file or setting is done again)."""
    from hrcdata.parallel import WorkerDied, run_pool

    paths = [str(p) for p in recordings]
    key = pipeline.key()
    results: dict[int, EpisodeSteps | str] = {}
    reused = 0
    todo = []
    for i, p in enumerate(paths):
        try:
            digest = sha256_file(Path(p))
        except OSError as err:
            results[i] = f"{p}: cannot read ({err.strerror or err}); check the path"
            if on_done:
                on_done(p, results[i])
            continue
        cached = cache_dir / f"{digest}-{key}.npz" if cache_dir is not None else None
        if resume and cached is not None and cached.exists():
            try:
                results[i] = load_episode(cached)
            except (OSError, ValueError, KeyError):  # a damaged cache entry: do the recording again
                todo.append((i, _Job(p, digest, pipeline)))
                continue
            results[i].path = p
            reused += 1
            if on_done:
                on_done(p, None)
        else:
            todo.append((i, _Job(p, digest, pipeline)))

    def keep(item, result):
        i, job = item
        if isinstance(result, WorkerDied):
            result = f"{job.path}: {result.error}"
        results[i] = result
        if cache_dir is not None and isinstance(result, EpisodeSteps):
            cache_dir.mkdir(parents=True, exist_ok=True)
            save_episode(cache_dir / f"{job.sha256}-{key}.npz", result)
        if on_done:
            on_done(job.path, result if isinstance(result, str) else None)

    run_pool(_run_item, todo, jobs, on_result=keep, executor=executor)
    episodes = [results[i] for i in sorted(results) if isinstance(results[i], EpisodeSteps)]
    failures = [(paths[i], results[i]) for i in sorted(results) if isinstance(results[i], str)]
    return BatchExtract(episodes, failures, reused)


def _run_item(item):
    return _run(item[1])
