"""What perception is tuned by, and the columns of what it writes.

`TRACK_COLUMNS` are the tracks table of docs/tracks.md; `EXTRA_COLUMNS` what perception
keeps beside them for the labelers (each row's per-frame class). `PerceptionConfig`:
the detection threshold, the tracker, the stitching of track fragments and the depth
ROI of onions and gloves, with the workspace objects can be in (the rig's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hrcdata.detectors.tracking import CHI2_95_4DOF, TrackerConfig
from hrcdata.detectors.tracklets import StitchConfig
from hrcdata.perception.localisation import DepthROIConfig
from hrcdata.rigs.spec import Workspace

TRACK_COLUMNS = ("stamp_ns", "camera", "track_id", "label", "score", "u0", "v0", "u1", "v1", "x", "y", "z", "frame")
EXTRA_COLUMNS = ("detected_label",)
GLOVE_LABEL = "glove"


@dataclass(frozen=True)
class PerceptionConfig:
    """Detection threshold, tracker and depth-ROI settings of the pipeline."""

    min_score: float = 0.3            # detections the detector is less sure of (`Detection.presence`:
                                      # not the blemish classifier's class confidence) are dropped
                                      # before tracking
    # A whole recording is at hand, so identity is settled in two stages: the online
    # tracker keeps a track only through what its filter can follow (no wide re-
    # acquisition round, a lost track dies after 1 s), and the fragments it leaves are
    # linked afterwards knowing the motion on both sides of each gap
    # (`detectors.tracklets`; None leaves the tracker's ids). A confirmed track's first
    # detections, made while it was tentative, are reported too (`report_tentative`).
    # Chosen on the development episodes (seed 300; BENCHMARKS.md, "Tracking in two
    # stages"): IDF1 with the classical detector 0.859 -> 0.892.
    tracker: TrackerConfig = field(default_factory=lambda: TrackerConfig(lost_gate_chi2=CHI2_95_4DOF, max_age_s=1.0))
    stitch: StitchConfig | None = field(default_factory=StitchConfig)
    report_tentative: bool = True
    # An onion held in a gripper or hand has fingers in its ROI: its dominant depth layer
    # is the onion (sorting cell, truth boxes: the robot's held onion went from NaN in
    # most frames to localised, its onion factor from 0.35 to 0.94 with the rules).
    roi: DepthROIConfig = field(default_factory=lambda: DepthROIConfig(majority_share=0.6))
    # A glove is no sphere and its box holds fingers and cuff at other depths: the ROI
    # median without the spread check put it 2.3 cm from the hand's true centre in the
    # sorting cell (the thesis ROI's spread check refused 56 % of gloves; 2.8 cm on the rest).
    glove_roi: DepthROIConfig = field(default_factory=lambda: DepthROIConfig(method="median", max_spread_m=None))

    # Where objects can be (`Workspace`); None: anywhere.
    workspace: Workspace | None = None

    def __post_init__(self):
        if not 0.0 <= self.min_score <= 1.0:
            raise ValueError(f"min_score must be in [0, 1], got {self.min_score}")


# What perception did before the two-stage tracking: the online tracker's ids as they
# are, a track's tentative frames unreported (a reference for benchmarks).
ONLINE_TRACKING = PerceptionConfig(tracker=TrackerConfig(), stitch=None, report_tentative=False)
