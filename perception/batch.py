"""`hrcdata perceive`'s batch: one job per recording, by name (picklable)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hrcdata.detectors.loading import loaded_detector
from hrcdata.perception.config import PerceptionConfig
from hrcdata.perception.pipeline import perceive_recording
from hrcdata.rigs.resolve import RigChoice


@dataclass(frozen=True)
class PerceiveJob:
    """One recording of a `hrcdata perceive` batch, by name (picklable: each worker
    loads its own detector)."""

    path: str
    detector: str = "classical"
    detector_weights: str | None = None
    calibration: str | None = None
    cameras: tuple[str, ...] | None = None
    blemish: bool | str = True      # `load_detector`'s: True the shipped classifier, a path, False none
    rig: RigChoice = RigChoice()    # which rig (its base frame, its workspace unless overridden)
    recover: bool = False           # --recover: drop the frames that do not decode (and what a corrupt MCAP lost)


def perceive_job(job: PerceiveJob):
    """The tracks table of one recording with a `recording` column, the rig's note
    (None, or the line saying a default rig was used), the rig's provenance and what
    `recover` dropped (`Recording.dropped`), or the one-line error that makes it a bad
    recording (the batch goes on); a bug raises."""
    from hrcdata.errors import HrcdataError
    from hrcdata.parallel import report_progress
    from hrcdata.recording import Recording
    from hrcdata.rigs import resolve_rig

    try:
        detector = loaded_detector(job.detector, job.detector_weights, job.blemish)
        with Recording(Path(job.path), recover=job.recover) as recording:
            rig = resolve_rig(recording, job.rig)
            tracks = perceive_recording(recording, detector, job.calibration, job.cameras,
                                        on_frame=lambda _: report_progress(1),
                                        config=PerceptionConfig(workspace=rig.spec.workspace),
                                        base_frame=rig.spec.base_frame)
            dropped = list(dict.fromkeys(recording.dropped))
    except HrcdataError as err:
        message = str(err)
        return message if job.path in message else f"{job.path}: {message}"
    tracks.insert(0, "recording", job.path)
    tracks["recording"] = tracks["recording"].astype(str)
    return tracks, rig.note, rig.provenance(), dropped


def frames_in(path) -> int:
    """Synchronised frames a recording will give (its reference camera's colour
    messages), for a progress bar; 0 when it cannot be opened (the work says why)."""
    from hrcdata.errors import HrcdataError
    from hrcdata.recording import Recording

    try:
        with Recording(path) as rec:
            reference = rec.default_reference()
            topic = next(c.color for c in rec.cameras if c.camera == reference)
            return int(rec.message_count(topic) or 0)
    except (HrcdataError, OSError):
        return 0
