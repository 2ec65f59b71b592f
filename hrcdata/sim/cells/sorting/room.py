"""The sorting cell's static scene: a closed room, the conveyor with its end hoods, the
robot's pedestal and the two bins.

The room is closed (four walls and a ceiling, with a door, a cabinet and a shelf for
something to see), so no camera looks into empty background: every pixel has a
surface, and depth where the sensor reaches. The hoods over both belt ends hide where
onions arrive and leave (`hrcdata.tasks.sorting.regions`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrcdata.sim.cells.sorting.config import ROBOT_BASE, ROOM_HEIGHT, ROOM_X, ROOM_Y
from hrcdata.sim.scene import Scene
from hrcdata.tasks.sorting.regions import BELT_TOP, BELT_X, BELT_Y, HOOD_HEIGHT, HOOD_INNER_X, HUMAN_REGIONS, ROBOT_REGIONS

METAL = [0.45, 0.47, 0.50, 1]
HOOD = [0.32, 0.36, 0.42, 1]
WALL = [0.80, 0.80, 0.76, 1]
# Chance a surface has no depth (before DepthSensorModel.surface_dropout): bare metal
# reflects the projector's pattern away, the belt's rubber absorbs some of it.
DROPOUT = {"metal": 0.12, "hood": 0.08, "belt": 0.02, "pedestal": 0.04}
BIN_WALL = 0.005


@dataclass
class Room:
    """Body ids of the static scene, by what they are made of."""

    belt: int = -1
    surfaces: dict[str, list[int]] = field(default_factory=dict)   # material -> uids (see DROPOUT)
    bins: dict[str, tuple[int, ...]] = field(default_factory=dict)  # agent -> uids


def build_room(scene: Scene) -> Room:
    pb, box = scene.pb, scene.box
    room = Room(surfaces={k: [] for k in DROPOUT})
    (x0, x1), (y0, y1), h = ROOM_X, ROOM_Y, ROOM_HEIGHT
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    box([hx, hy, 0.01], [cx, cy, -0.01], [0.55, 0.55, 0.52, 1])                 # floor
    box([hx, hy, 0.01], [cx, cy, h + 0.01], [0.88, 0.88, 0.86, 1])              # ceiling
    for y in (y0 - 0.02, y1 + 0.02):
        box([hx + 0.04, 0.02, h / 2], [cx, y, h / 2], WALL)
    for x in (x0 - 0.02, x1 + 0.02):
        box([0.02, hy, h / 2], [x, cy, h / 2], [0.76, 0.78, 0.80, 1])
    # Things on the walls: a door, a cabinet, a shelf with boxes.
    box([0.45, 0.03, 1.0], [1.6, y1 - 0.01, 1.0], [0.45, 0.30, 0.18, 1])
    box([0.5, 0.25, 0.9], [-1.8, y0 + 0.25, 0.9], [0.55, 0.58, 0.62, 1])
    box([0.6, 0.15, 0.02], [-1.5, y1 - 0.15, 1.5], [0.50, 0.36, 0.22, 1])
    for k, colour in enumerate(([0.7, 0.2, 0.2, 1], [0.2, 0.5, 0.7, 1], [0.8, 0.7, 0.2, 1])):
        box([0.12, 0.1, 0.1], [-1.9 + 0.3 * k, y1 - 0.15, 1.62], colour)
    box([0.25, 0.02, 0.35], [x1 - 0.01, 0.4, 1.4], [0.9, 0.9, 0.9, 1], orientation=pb.getQuaternionFromEuler([0, 0, np.pi / 2]))

    # Conveyor: frame, legs, rollers and the belt surface.
    half_len = (BELT_X[1] - BELT_X[0]) / 2
    room.surfaces["metal"].append(box([half_len + 0.05, 0.22, 0.04], [0, 0, 0.74], METAL))
    for x in (BELT_X[0] + 0.1, BELT_X[1] - 0.1):
        for y in (-0.18, 0.18):
            room.surfaces["metal"].append(box([0.025, 0.025, 0.35], [x, y, 0.35], [0.40, 0.42, 0.45, 1]))
    roller = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.04, length=0.44, rgbaColor=[0.3, 0.3, 0.32, 1])
    for x in BELT_X:
        room.surfaces["metal"].append(
            pb.createMultiBody(0, -1, roller, [x, 0, 0.76], pb.getQuaternionFromEuler([np.pi / 2, 0, 0])))
    room.belt = box([half_len, BELT_Y[1], 0.01], [0, 0, BELT_TOP - 0.01], [0.22, 0.30, 0.24, 1], collision=True)
    room.surfaces["belt"].append(room.belt)
    # Hoods over both ends: a roof, two sides and the outer end, open towards the middle.
    length = BELT_X[1] + 0.05 - HOOD_INNER_X
    for sign in (-1.0, 1.0):
        xc = sign * (HOOD_INNER_X + length / 2)
        top = BELT_TOP + HOOD_HEIGHT
        parts = [box([length / 2, 0.24, 0.008], [xc, 0, top], HOOD),
                 box([0.008, 0.24, HOOD_HEIGHT / 2 + 0.01], [sign * (BELT_X[1] + 0.05), 0, BELT_TOP + HOOD_HEIGHT / 2], HOOD)]
        for y in (-0.235, 0.235):
            parts.append(box([length / 2, 0.008, HOOD_HEIGHT / 2 + 0.02], [xc, y, BELT_TOP + HOOD_HEIGHT / 2 - 0.02], HOOD))
        room.surfaces["hood"].extend(parts)
    # Robot pedestal.
    room.surfaces["pedestal"].append(box([0.16, 0.16, 0.36], [ROBOT_BASE[0], ROBOT_BASE[1], 0.36], [0.30, 0.30, 0.34, 1]))
    # Bins (open boxes) on stands beside each agent.
    for lay, color in ((ROBOT_REGIONS, [0.15, 0.25, 0.55, 1]), (HUMAN_REGIONS, [0.20, 0.45, 0.25, 1])):
        bx, by = lay.bin_centre
        hb = lay.bin_half
        wall_h = (lay.bin_top - lay.bin_floor) / 2
        zc = lay.bin_floor + wall_h
        ids = [box([hb, hb, BIN_WALL], [bx, by, lay.bin_floor - BIN_WALL], color)]
        for dx, dy, half in ((hb, 0, [BIN_WALL, hb, wall_h]), (-hb, 0, [BIN_WALL, hb, wall_h]),
                             (0, hb, [hb, BIN_WALL, wall_h]), (0, -hb, [hb, BIN_WALL, wall_h])):
            ids.append(box(half, [bx + dx, by + dy, zc], color))
        ids.append(box([0.05, 0.05, lay.bin_floor / 2], [bx, by, lay.bin_floor / 2], [0.35, 0.35, 0.35, 1]))
        room.bins[lay.name] = tuple(ids)
    return room
