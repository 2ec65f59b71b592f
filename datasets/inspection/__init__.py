"""Inspection in rerun: a recording, its tracks and a trajectory dataset on one timeline.

- `session`: what is inspected (`classify_inputs`, `Inspection.open`), checked before
  anything is written.
- `recording_view`: a recording's cameras (colour, depth, pinhole, pose), point
  clouds, robot, ground truth, and the tracks over them, in one pass.
- `labels`: a dataset's labelled steps beside the ground truth, per agent.
- `tracks`: tracks.parquet read, checked against its recording, drawn.
- `layout`: entity paths, class colours, the blueprint.
- `rrd`: the atomic .rrd writer and the live viewer.
"""

from hrcdata.datasets.inspection.recording_view import FrameOptions
from hrcdata.datasets.inspection.rrd import RRD_VIEWERS, log_inspection
from hrcdata.datasets.inspection.session import InspectInputs, Inspection, InspectionSummary, classify_inputs

__all__ = ["FrameOptions", "InspectInputs", "Inspection", "InspectionSummary", "RRD_VIEWERS", "classify_inputs",
           "log_inspection"]
