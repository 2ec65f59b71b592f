"""A recording's /tf as a timeline: every transform by child frame, looked up at a stamp."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError


@dataclass
class TfTimeline:
    """Every /tf transform of a recording by child frame, to look transforms up at a
    stamp: each edge as last published at or before it (its first before then), so a
    robot that publishes parts of its tree in separate messages or at other rates is
    read right."""

    edges: dict                       # child -> (stamps [n] int64, [Transform] * n), by stamp
    static: tuple
    where: str

    @classmethod
    def read(cls, recording, static=()) -> "TfTimeline":
        by_child: dict[str, tuple[list, list]] = {}
        for message in recording.transforms():
            for tf in message.transforms:
                stamps, transforms = by_child.setdefault(tf.child, ([], []))
                stamps.append(message.stamp_ns)
                transforms.append(tf)
        if not by_child:
            raise BadInputError(f"{recording.path}: /tf holds no transform")
        edges = {}
        for child, (stamps, transforms) in by_child.items():
            order = np.argsort(stamps, kind="stable")
            edges[child] = (np.asarray(stamps, np.int64)[order], [transforms[i] for i in order])
        return cls(edges, tuple(static), f"{recording.path} /tf")

    def at(self, stamp_ns: int) -> list:
        out = []
        for stamps, transforms in self.edges.values():
            k = max(int(np.searchsorted(stamps, stamp_ns, side="right")) - 1, 0)
            out.append(transforms[k])
        return out

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        from hrcdata.recording.streams import transform_between

        T = transform_between((*self.static, *self.at(stamp_ns)), target, source)
        if T is None:
            raise BadInputError(f"{self.where}: no transform from {source!r} to {target!r} at {stamp_ns} ns; "
                                f"is this the robot's /tf?")
        return T

    def frames(self) -> set[str]:
        """Every frame its transforms name (children and parents)."""
        return {f for _, transforms in self.edges.values() for tf in transforms[:1] for f in (tf.parent, tf.child)}

    def root(self) -> str | None:
        """The frame the dynamic tree hangs from (a parent that is never a child)."""
        latest = [transforms[-1] for _, transforms in self.edges.values()]
        roots = sorted({tf.parent for tf in latest} - set(self.edges))
        return roots[0] if len(roots) == 1 else None
