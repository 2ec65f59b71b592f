"""The AprilTag layout of a rig's parts (`TagLayout`): which tag ids a part carries and
where each tag's four corners are in the part's frame (what a rig measures when it sticks
the tags on; a simulated cell writes its own, `hrcdata.sim.cells.assembly.config.tag_layout`,
into its recordings, `tag_layout_from_metadata` reads it back). Its parts must be the task's
(`TaskSpec.object_labels`). `hrcdata.perception.apriltags` detects the tags and poses the
parts with it. A layout that is not one is one line (`BadInputError`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.rigs.spec import TAGS_RECORD

TAG_FAMILIES = ("DICT_APRILTAG_36h11", "DICT_APRILTAG_36h10", "DICT_APRILTAG_25h9", "DICT_APRILTAG_16h5")
LAYOUT_RECORD = TAGS_RECORD   # the MCAP metadata record a recording's tag layout travels in


@dataclass(frozen=True)
class TagLayout:
    """Per part, per tag id, the tag's corners [4, 3] (metres, part frame, aruco order);
    `completion_tag`: the id of the tag that signals a finished step (no part's)."""

    family: str
    parts: Mapping[str, Mapping[int, np.ndarray]]
    completion_tag: int | None = None
    source: str = field(default="tag layout", compare=False)

    def __post_init__(self):
        if self.family not in TAG_FAMILIES:
            raise BadInputError(f"{self.source}: family {self.family!r} is not an AprilTag dictionary "
                                f"OpenCV has ({', '.join(TAG_FAMILIES)})")
        owner: dict[int, str] = {}
        parts = {}
        for part, tags in self.parts.items():
            if not tags:
                raise BadInputError(f"{self.source}: part {part!r} lists no tags")
            parts[str(part)] = {}
            for tag_id, corners in tags.items():
                c = np.asarray(corners, float)
                if c.shape != (4, 3) or not np.isfinite(c).all():
                    raise BadInputError(f"{self.source}: part {part!r} tag {tag_id}: corners must be 4 x 3 numbers (metres)")
                edges = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
                if edges.min() < 1e-3 or edges.max() / edges.min() > 1.01:
                    raise BadInputError(f"{self.source}: part {part!r} tag {tag_id}: its corners are not a square's")
                if int(tag_id) in owner or int(tag_id) == self.completion_tag:
                    raise BadInputError(f"{self.source}: tag {tag_id} is listed twice "
                                        f"({owner.get(int(tag_id), 'completion tag')} and {part})")
                owner[int(tag_id)] = str(part)
                parts[str(part)][int(tag_id)] = c
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "_owner", owner)

    def part_of(self, tag_id: int) -> str | None:
        return self._owner.get(int(tag_id))

    @property
    def part_names(self) -> tuple[str, ...]:
        return tuple(self.parts)

    def check_task(self, task) -> None:
        """The layout's parts must be objects the task (`TaskSpec`) knows."""
        labels = set(getattr(task, "object_labels", ()) or ())
        stray = [p for p in self.parts if p not in labels]
        if stray:
            raise BadInputError(f"{self.source}: parts {', '.join(stray)} are not objects of the {task.name} task "
                                f"(its objects: {', '.join(sorted(labels)) or 'none'})")

    @classmethod
    def from_dict(cls, doc, where: str = "tag layout") -> "TagLayout":
        if not isinstance(doc, dict) or not isinstance(doc.get("parts"), dict):
            raise BadInputError(f"{where}: a tag layout is a mapping with family and parts: {{PART: {{TAG_ID: 4x3 corners}}}}")
        parts = {}
        for part, tags in doc["parts"].items():
            if not isinstance(tags, dict):
                raise BadInputError(f"{where}: part {part!r}: must map tag ids to corners")
            try:
                parts[part] = {int(k): v for k, v in tags.items()}
            except (TypeError, ValueError):
                raise BadInputError(f"{where}: part {part!r}: tag ids must be integers") from None
        completion = doc.get("completion_tag")
        if completion is not None and not isinstance(completion, int):
            raise BadInputError(f"{where}: completion_tag must be a tag id, got {completion!r}")
        return cls(str(doc.get("family", "DICT_APRILTAG_36h11")), parts, completion, source=where)

    def to_dict(self) -> dict:
        return {"family": self.family, "frame": "part",
                "parts": {p: {str(k): np.asarray(c).tolist() for k, c in tags.items()} for p, tags in self.parts.items()},
                "completion_tag": self.completion_tag}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


def load_tag_layout(path: str | Path) -> TagLayout:
    """A tag layout file (YAML or JSON, `TagLayout.to_dict`'s shape)."""
    from hrcdata.fileio import read_yaml_document

    doc = read_yaml_document(path, "no such tag layout file", "not a readable tag layout")
    return TagLayout.from_dict(doc, str(path))


def tag_layout_from_metadata(metadata: Mapping[str, Mapping[str, str]], where: str) -> TagLayout:
    """The tag layout a recording carries (its `LAYOUT_RECORD` metadata record, as
    `hrcdata.recording.Recording.metadata` gives it back); one line when it has none."""
    record = metadata.get(LAYOUT_RECORD)
    if record is None or "layout" not in record:
        raise BadInputError(f"{where}: no {LAYOUT_RECORD} metadata record (the tag layout); "
                            f"pass the layout file of the rig's tags")
    try:
        doc = json.loads(record["layout"])
    except ValueError as err:
        raise BadInputError(f"{where}: the {LAYOUT_RECORD} record is not JSON ({err})") from None
    return TagLayout.from_dict(doc, f"{where} ({LAYOUT_RECORD} record)")
