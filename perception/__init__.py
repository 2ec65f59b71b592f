"""The perception pipeline: camera frames in, tracked and localised objects out.

Reads only what a real rig records: the camera topics, /tf_static, /tf and optionally
a calibration file (`hrcdata calibrate`), never /groundtruth.

`perceive_recording` runs, per camera and frame: the detector (`hrcdata.detectors`),
depth-ROI localisation of every detection (`perception.localisation`, the thesis's ROI,
with the camera's intrinsics: pixels are undistorted before deprojection) into the
robot base frame, where a `Workspace` is given the detections localised outside it
dropped (a passer-by between a camera and the cell), and one `MultiObjectTracker` per
camera (its fragments linked over the whole recording afterwards,
`detectors.tracklets`); last, the onion tracks the detector finds too weak on average
go (`Detector.min_track_presence`: the classical detector's pieces of arms and
shirts). The camera's pose T_base_camera comes from the calibration file when given
(a fixed camera's T_base_camera, or a wrist camera's T_gripper_camera composed with
the gripper's /tf at the image stamp), else from /tf_static. A calibration made for
another camera or resolution is refused in one line
(`calibration.files.check_same_camera`).

The result is the tracks table of docs/tracks.md, one row per
detection a confirmed track claimed, per camera frame: stamp_ns, camera, track_id,
label, score, u0..v1, x, y, z (NaN without depth: never a guessed point), frame; plus
`detected_label`, the detector's class in that frame. `label` is the track's class by
score-weighted majority vote over the track's whole life (each detection votes for its
class with its score; the class with the largest sum wins), so one track has one
class, while `detected_label` keeps what each frame showed: a blemish is visible only
from some sides, so the per-frame class is what the labelers read for a verdict.

The robot's own senses (its gripper from /joint_states) are in `proprioception`. The
package reads no simulator and no task module: the rig (`hrcdata.rigs.RigSpec`) says
which frames and workspace apply.
"""

from hrcdata.perception.config import (  # noqa: F401
    EXTRA_COLUMNS, GLOVE_LABEL, ONLINE_TRACKING, TRACK_COLUMNS, PerceptionConfig,
)
from hrcdata.perception.pipeline import PerceivedRecording, localise_labelled, majority_labels, perceive_recording  # noqa: F401
