"""The robot's senses in the closed loop: what its own camera shows, in place of the
simulator's truth.

The sorting cell's robot reads three things off the world (`SortingCell.robot_senses`):
which onion on the belt to pick at the end of a Detect and whether its blemish shows,
the blemish after it turns the onion in front of the camera (the end of an Inspect),
and whether the human is headed into the belt (its interaction flag, whenever it
contends itself). Without senses the cell reads them off the simulator. `PerceivedSenses`
gets them from perception on one camera (default `cam_robot`, mounted behind the robot:
its eye), frame by frame as the loop runs:

- Every tick one frame of that camera (`SortingCell.snapshot`: the recorded sensor
  models, no motion blur), the detector (with the blemish classifier by default), and
  depth-ROI localisation of every box into the world with the camera's pose as the
  rig publishes it on /tf_static (its mount error included), or from a hand-eye
  calibration (`hrcdata calibrate`): what a robot on a real rig knows.
- Choose (a Detect's end): the onions seen in the robot's half of the belt and reach
  window (the cell's own rule, `SortingActions.reachable`, on the perceived centres),
  most downstream first. The gripper then goes for the simulated onion under that
  point: the nearest onion within `match_radius_m`; a seen onion with none there is a
  phantom, one whose onion the cell does not let the robot take (the human's choice:
  one onion goes to one hand) is passed over; both are counted. The prediction is the
  detector's class of it in that frame (blemished -> Bad, else Good). Nothing seen:
  the robot keeps looking, as it does when nothing is in reach.
- Inspect: every frame of the Inspect, the onion detection nearest the gripper (the
  robot knows where its hand is), within `held_radius_m`, votes with its class; the
  verdict is Bad when at least `inspect_bad_share` of the votes show a blemish (the
  rule labeler's share: turning the onion shows its blemish briefly), the Detect's
  prediction when no frame saw the onion.
- The human contends when its glove is seen in the belt region or closing in on it
  (its distance to the region shrank by at least `approach_m` since the last frame:
  a hand reaching for the belt, or carrying an onion back to it); a glove not seen
  keeps the last verdict for `hold_s`, then counts as not contending.

The cell's questions are the sorting task's (`hrcdata.tasks.task_spec("sorting")`, or
the spec the factory is given): its actions and predictions (`TaskSpec.vocabulary`) and
the human's belt region (`TaskSpec.geometry`); nothing here imports a task's module or
the simulator (the cell comes in as the object asking).

What the robot knows of itself (holding, its hand's region) stays the simulator's:
that is proprioception. `stats` counts each sense against the truth of the same tick
(`STAT_KEYS`): the choices, phantoms and misses, the verdicts the simulator's senses
would have given (a blemish facing the robot's eye), inspections against the onion's
class, and the human's contention tick by tick. `PerceivedSensesFactory` is what the
closed loop (`hrcdata.irl.closed_loop`, `hrcdata evaluate closed-loop --robot-view
perception`) takes: picklable, it makes one `PerceivedSenses` per episode in each worker.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from hrcdata.detectors.base import ONION_LABELS, Detector
from hrcdata.errors import BadInputError
from hrcdata.geometry import depth_mm_u16_to_m
from hrcdata.perception import GLOVE_LABEL, PerceptionConfig, localise_labelled
from hrcdata.tasks import task_spec

ROBOT_EYE_CAMERA = "cam_robot"
STAT_KEYS = ("frames", "detects", "chosen", "phantoms", "not_choosable", "none_seen", "missed", "other_choice", "detect_verdict_wrong",
             "inspections", "inspections_unseen", "inspect_verdict_wrong", "contention_ticks", "contention_wrong",
             "contention_glove_unseen")


@dataclass(frozen=True)
class SensesConfig:
    camera: str = ROBOT_EYE_CAMERA
    match_radius_m: float = 0.05      # perceived centre to the onion body the gripper goes for
    held_radius_m: float = 0.10       # gripper to the perceived centre of the onion it holds
    inspect_bad_share: float = 0.1
    approach_m: float = 0.01          # per frame: ~0.1 m/s at 10 Hz
    hold_s: float = 1.0
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)


def blemish_verdict(votes: list, bad_share: float) -> bool | None:
    """Whether a blemish shows: in at least `bad_share` of the votes (True: blemished),
    None without votes. The rule labeler reads a verdict this way too."""
    return None if not votes else bool(np.mean(votes) >= bad_share)


def belt_region_distance(p, geometry=None, height: float | None = None) -> float:
    """Distance (m) from `p` to the human's belt region (the box `regions.over_belt`
    tests, of the task's `geometry`: the sorting task's by default), 0 inside."""
    g = geometry if geometry is not None else task_spec("sorting").geometry
    height = g.HUMAN_REGIONS.belt_region_height if height is None else height
    lo = np.array([g.BELT_X[0], g.BELT_Y[0], g.BELT_TOP])
    hi = np.array([g.BELT_X[1], g.BELT_Y[1], g.BELT_TOP + height])
    p = np.asarray(p, float)
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))


@dataclass(frozen=True)
class Seen:
    label: str
    score: float
    position: np.ndarray    # world, NaN without depth


class PerceivedSenses:
    """The robot's senses from its camera (module docstring); one per episode."""

    def __init__(self, detector: Detector, config: SensesConfig = SensesConfig(), calibration=None, task="sorting"):
        self.detector, self.config = detector, config
        self.calibration = calibration
        self.task = task_spec(task) if isinstance(task, str) else task
        self.stats: Counter = Counter({k: 0 for k in STAT_KEYS})
        self.seen: list[Seen] = []
        self._contends, self._seen_at, self._last_distance = False, -np.inf, None
        self._votes: list[bool] = []

    # -- the frame of this tick
    def _T_world_camera(self, cell, intrinsics):
        name = self.config.camera
        if self.calibration is None:
            return cell.rig.published_pose(name), intrinsics
        entry = self.calibration.camera(name, intrinsics)
        if entry.setup != "eye-to-hand":
            raise BadInputError(f"the robot's eye {name!r} must be a fixed camera, the calibration has it {entry.setup}")
        return cell.robot.body.T_world_base @ entry.transform, entry.intrinsics or intrinsics

    def watch(self, cell) -> None:
        cfg = self.config
        frame = cell.snapshot(cfg.camera)
        self.stats["frames"] += 1
        depth_m = depth_mm_u16_to_m(frame.depth_mm)
        detections = [d for d in self.detector.detect(frame.color, depth_m) if d.presence >= cfg.perception.min_score]
        T, intrinsics = self._T_world_camera(cell, frame.intrinsics)
        points = localise_labelled(detections, depth_m, intrinsics, T, cfg.perception)
        self.seen = [Seen(d.label, float(d.score), p) for d, p in zip(detections, points)]
        self._update_human(cell)
        robot = cell.robot
        if robot.action_under_way() != self.task.vocabulary.Action.Inspect or not robot.held:
            self._votes = []  # (an Inspect's votes are read at its last tick, before this)
            return
        held = self._nearest_onion(robot.body.tcp_position(), cfg.held_radius_m)
        if held is not None:
            self._votes.append(held.label == "onion_blemished")

    def _onions(self) -> list[Seen]:
        return [s for s in self.seen if s.label in ONION_LABELS and np.isfinite(s.position).all()]

    def _nearest_onion(self, p, radius: float) -> Seen | None:
        near = [(float(np.linalg.norm(s.position - p)), k, s) for k, s in enumerate(self._onions())]
        near = [n for n in near if n[0] < radius]
        return min(near)[2] if near else None

    def _update_human(self, cell) -> None:
        gloves = [s for s in self.seen if s.label == GLOVE_LABEL and np.isfinite(s.position).all()]
        if not gloves:
            self._last_distance = None
            if cell.time_s - self._seen_at > self.config.hold_s:
                self._contends = False
            return
        glove = max(gloves, key=lambda s: s.score)
        distance = belt_region_distance(glove.position, self.task.geometry)
        approaching = self._last_distance is not None and self._last_distance - distance >= self.config.approach_m
        self._contends = distance == 0.0 or approaching
        self._seen_at, self._last_distance = cell.time_s, distance

    # -- the cell's questions
    def choose_onion(self, cell, sorter):
        self.stats["detects"] += 1
        truth = cell._choose_onion(sorter)
        candidates = sorted((s for s in self._onions() if cell.reachable(sorter, s.position)),
                            key=lambda s: -s.position[0])
        for seen in candidates:
            bodies = [(float(np.linalg.norm(o.position - seen.position)), o.index, o) for o in cell.onions
                      if o.present]
            bodies = [b for b in bodies if b[0] < self.config.match_radius_m]
            if not bodies:
                self.stats["phantoms"] += 1
                continue
            onion = min(bodies)[2]
            if not cell.choosable(sorter, onion):  # the human's, or not on the belt after all
                self.stats["not_choosable"] += 1
                continue
            Prediction = self.task.vocabulary.Prediction
            prediction = int(Prediction.Bad if seen.label == "onion_blemished" else Prediction.Good)
            simulated = cell._blemish_visible(onion, sorter.regions.eye)
            self.stats["chosen"] += 1
            self.stats["other_choice"] += int(onion is not truth)
            self.stats["detect_verdict_wrong"] += int((prediction == Prediction.Bad) != simulated)
            return onion, prediction
        self.stats["none_seen"] += 1
        self.stats["missed"] += int(truth is not None)
        return None, None

    def inspect_verdict(self, cell, sorter) -> int:
        self.stats["inspections"] += 1
        votes, self._votes = self._votes, []
        if not votes:
            self.stats["inspections_unseen"] += 1
            return int(sorter.prediction)
        Prediction = self.task.vocabulary.Prediction
        bad = blemish_verdict(votes, self.config.inspect_bad_share)
        self.stats["inspect_verdict_wrong"] += int(bad != bool(sorter.focus.shape.blemished))
        return int(Prediction.Bad if bad else Prediction.Good)

    def human_contends(self, cell) -> bool:
        self.stats["contention_ticks"] += 1
        self.stats["contention_glove_unseen"] += int(self._last_distance is None)
        self.stats["contention_wrong"] += int(self._contends != cell.human.contends())
        return self._contends


@dataclass(frozen=True)
class PerceivedSensesFactory:
    """What the closed loop's episodes call, each in its worker process, for a fresh
    `PerceivedSenses` (picklable: the worker loads the detector once): the detector kind
    and weights (`hrcdata.detectors.loading`), the blemish classifier (`load_detector`'s
    `blemish`), cam_robot's hand-eye calibration (a YAML path; None: /tf_static) and
    torch's threads in the worker (the pool's workers share the cores)."""

    detector: str = "classical"
    detector_weights: str | None = None
    blemish: bool | str = True
    calibration: str | None = None
    threads: int = 1
    task: str = "sorting"     # the registered task whose questions the cell asks

    def check(self, width: int, height: int) -> None:
        """Weights and calibration read once, before any episode: a bad file is one line."""
        from hrcdata.detectors.loading import load_detector

        load_detector(self.detector, self.detector_weights, self.blemish)
        if self.calibration is None:
            return
        entry = self._calibration().camera(ROBOT_EYE_CAMERA)
        if entry.setup != "eye-to-hand":
            raise BadInputError(f"{self.calibration}: the robot's eye {ROBOT_EYE_CAMERA} is a fixed camera; the "
                                f"calibration has it {entry.setup}")
        known = entry.intrinsics
        if known is not None and (known.width, known.height) != (width, height):
            raise BadInputError(f"{self.calibration}: camera {ROBOT_EYE_CAMERA!r} was calibrated at "
                                f"{known.width}x{known.height} but the loop renders {width}x{height}; "
                                "pass --width/--height of the calibration")

    def _calibration(self):
        from hrcdata.calibration.files import read_calibration
        return read_calibration(self.calibration)

    def __call__(self) -> PerceivedSenses:
        import torch

        from hrcdata.detectors.loading import loaded_detector

        torch.set_num_threads(max(1, self.threads))
        detector = loaded_detector(self.detector, self.detector_weights, self.blemish)
        return PerceivedSenses(detector, calibration=None if self.calibration is None else self._calibration(),
                               task=self.task)


def stats_text(t: dict) -> str:
    """What the robot's perception got right against the simulator's truth of the same
    ticks, from a closed-loop result or total with the senses' counts (`seen_<key>`)."""
    def share(k, of):
        return f"{t[k] / t[of]:.3f}" if t[of] else "-"
    return (f"{t['seen_frames']} frames | detects {t['seen_detects']}: chose {t['seen_chosen']} (another onion than "
            f"the simulator's {t['seen_other_choice']}), nothing seen {t['seen_none_seen']} (the simulator saw one "
            f"{t['seen_missed']}), phantoms {t['seen_phantoms']}, the human's {t['seen_not_choosable']}, blemish "
            f"verdict wrong {share('seen_detect_verdict_wrong', 'seen_chosen')} | inspections "
            f"{t['seen_inspections']}: unseen {t['seen_inspections_unseen']}, wrong {t['seen_inspect_verdict_wrong']} "
            f"| human's contention wrong in {share('seen_contention_wrong', 'seen_contention_ticks')} of "
            f"{t['seen_contention_ticks']} ticks (glove unseen {t['seen_contention_glove_unseen']})")
