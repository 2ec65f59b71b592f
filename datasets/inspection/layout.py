"""Where each thing goes in the rerun recording, its colours, and the blueprint.

Entity tree (one timeline, `TIMELINE`: the recording's stamps, ns since the Unix
epoch; `STEP_TIMELINE` for datasets whose steps come from no recording):

    /base                                the robot base frame (3D view), z up
      cameras/<cam>                      Transform3D: T_base_camera
        image                            Pinhole + colour image (OpenCV optical frame)
          depth                          DepthImage, metres (meter=1), NaN = no depth
          tracks                         Boxes2D: detections, class-coloured, labelled
      clouds/<cam>                       Points3D: the depth's point cloud in the base frame
      tracks/<cam>                       Points3D: localised detections
      robot/links, robot/chain, robot/axes   the /tf frames: origins, chain, axes
      groundtruth/onions                 Points3D: true onions, class-coloured
    /agents/<agent>
      truth                              TextLog: the recording's true state and action
      labels                             TextLog: the dataset's labelled step beside the truth
      agree/<factor>, agree/action       Scalars: 1 where seen == true, 0 where not
      occluded, confidence               Scalars per step
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "stamp"
STEP_TIMELINE = "step"
BASE = "/base"
AGENTS = "/agents"
ROBOT_LINKS = f"{BASE}/robot/links"
ROBOT_CHAIN = f"{BASE}/robot/chain"
ROBOT_AXES = f"{BASE}/robot/axes"
ONIONS = f"{BASE}/groundtruth/onions"


def _part(name: str) -> str:
    """One path part from a name read from a file (a camera, an agent, a factor)."""
    return rr.escape_entity_path_part(str(name))


@dataclass(frozen=True)
class CameraPaths:
    """The entities of one camera (module docstring)."""

    root: str
    image: str
    depth: str
    boxes: str
    cloud: str
    located: str

    @classmethod
    def of(cls, camera: str) -> "CameraPaths":
        root = f"{BASE}/cameras/{_part(camera)}"
        return cls(root, f"{root}/image", f"{root}/image/depth", f"{root}/image/tracks",
                   f"{BASE}/clouds/{_part(camera)}", f"{BASE}/tracks/{_part(camera)}")


@dataclass(frozen=True)
class AgentPaths:
    """The entities of one agent (module docstring)."""

    root: str
    truth: str
    labels: str
    occluded: str
    confidence: str

    @classmethod
    def of(cls, agent: str) -> "AgentPaths":
        root = f"{AGENTS}/{_part(agent)}"
        return cls(root, f"{root}/truth", f"{root}/labels", f"{root}/occluded", f"{root}/confidence")

    def agreement(self, factor: str) -> str:
        return f"{self.root}/agree/{_part(factor)}"


# ----------------------------------------------------------------------------- classes
# Colours of the detector's classes (DESIGN.md "Perception outputs"); any other label
# takes the next free colour of PALETTE, so one run colours a label the same in every
# view.
CLASS_COLOURS = {
    "onion_good": (60, 180, 75),
    "onion_blemished": (230, 25, 75),
    "glove": (0, 130, 200),
    "gripper": (245, 130, 48),
}
PALETTE = ((145, 30, 180), (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128),
           (220, 190, 255), (170, 110, 40), (255, 250, 200), (128, 0, 0))


class ClassTable:
    """label -> class id (1, 2, ...) and colour, logged once as an AnnotationContext at
    the root so that boxes and points of one class share a colour and a legend."""

    def __init__(self, labels: Iterable[str]):
        self.labels: tuple[str, ...] = ()
        self.ids: dict[str, int] = {}
        self.colours: dict[str, tuple[int, int, int]] = {}
        for label in sorted(set(str(label) for label in labels)):
            self.id_of(label)
        self.changed = False

    def id_of(self, label: str) -> int:
        """The label's class id; a label not met before gets the next id and colour
        (and `changed` turns True: the context must be logged again)."""
        label = str(label)
        if label not in self.ids:
            others = [c for c in PALETTE if c not in self.colours.values()] or list(PALETTE)
            self.colours[label] = CLASS_COLOURS.get(label) or others[0]
            self.ids[label] = len(self.ids) + 1
            self.labels = (*self.labels, label)
            self.changed = True
        return self.ids[label]

    def log(self, stream: rr.RecordingStream) -> None:
        """The AnnotationContext at the root (static: a later one replaces it)."""
        stream.log("/", self.annotation_context(), static=True)
        self.changed = False

    def annotation_context(self) -> rr.AnnotationContext:
        return rr.AnnotationContext([(self.ids[label], label, self.colours[label]) for label in self.labels])


def groundtruth_label(obj: dict) -> str:
    """The detector's label for a /groundtruth/objects entry: an onion is onion_good or
    onion_blemished (its `blemished` flag), anything else its own class."""
    cls = str(obj.get("class", "object"))
    if cls == "onion" and "blemished" in obj:
        return "onion_blemished" if obj["blemished"] else "onion_good"
    return cls


# ----------------------------------------------------------------------------- blueprint
def eye_behind(T_base_camera) -> rrb.EyeControls3D:
    """The 3D view's eye a little behind a camera, looking where it looks, its up the
    camera's up (optical frames: x right, y down, z forward)."""
    R, t = T_base_camera[:3, :3], T_base_camera[:3, 3]
    return rrb.EyeControls3D(position=t - 0.4 * R[:, 2], look_target=t + 1.0 * R[:, 2], eye_up=-R[:, 1])


def blueprint(cameras: Sequence[str], agents: Sequence[str], *, base_frame: str | None, timeline: str,
              with_boxes: Sequence[str] = (), eye: rrb.EyeControls3D | None = None) -> rrb.Blueprint:
    """Colour views (one per camera, with its boxes), depth views in a tab beside them,
    the 3D view of the base frame (from `eye`), and per agent a text lane and a scalar
    lane."""
    parts = []
    if cameras:
        colour = [rrb.Spatial2DView(origin=CameraPaths.of(c).image, contents=["$origin/**", "- $origin/depth"],
                                    name=f"{c}{' + tracks' if c in with_boxes else ''}") for c in cameras]
        depth = [rrb.Spatial2DView(origin=CameraPaths.of(c).depth, name=f"{c} depth (m)") for c in cameras]
        images = rrb.Tabs(rrb.Grid(*colour, name="colour"), rrb.Grid(*depth, name="depth"), name="cameras")
        # The viewer back-projects a depth image under a pinhole on its own; the logged
        # cloud (coloured, undistorted) already shows it, so the 3D view leaves it out.
        scene = rrb.Spatial3DView(origin=BASE, name=f"base frame{f' ({base_frame})' if base_frame else ''}",
                                  contents=["$origin/**", *(f"- {CameraPaths.of(c).depth}" for c in cameras)],
                                  eye_controls=eye)
        parts.append(rrb.Horizontal(images, scene, column_shares=[3, 2]))
    lanes = [rrb.Vertical(rrb.TextLogView(origin=AgentPaths.of(a).root, name=f"{a}: steps"),
                          rrb.TimeSeriesView(origin=AgentPaths.of(a).root, name=f"{a}: seen == true, occluded"),
                          row_shares=[3, 2]) for a in agents]
    if lanes:
        parts.append(rrb.Horizontal(*lanes, name="agents"))
    root = rrb.Vertical(*parts, row_shares=[3, 2] if len(parts) == 2 else None)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=timeline), collapse_panels=False)
