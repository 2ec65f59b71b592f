"""The assembly cell's static scene: a closed room, the bench, the screw tray, the call
lamp and the completion tag's post.

The room is closed (walls, a ceiling, a door and a shelf), so every camera pixel has a
surface and depth where the sensor reaches. The lamp is a bulb on a post at the bench's
corner: dark while nobody is called, bright amber while the human is (`set_lamp`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrcdata.sim.cells.assembly.config import (BENCH_CENTRE, BENCH_HALF, BENCH_TOP, COMPLETION_POST, LAMP, LAMP_HEIGHT,
                                               ROOM_HEIGHT, ROOM_X, ROOM_Y, SCREW_TRAY, SCREW_TRAY_HALF)
from hrcdata.sim.scene import Scene

WALL = [0.80, 0.80, 0.76, 1]
BENCH = [0.36, 0.38, 0.40, 1]      # a grey laminate top (the parts are light wood)
LAMP_OFF = [0.25, 0.22, 0.18, 1]
LAMP_ON = [1.0, 0.72, 0.15, 1]
# Chance a surface has no depth (before DepthSensorModel.surface_dropout): the bench's
# metal frame and the tray reflect the projector's pattern away.
DROPOUT = {"metal": 0.12, "bench": 0.02}
TRAY_WALL = 0.004
COMPLETION_POST_HEIGHT = 0.95


@dataclass
class Bench:
    """Body ids of the static scene."""

    top: int = -1
    lamp: int = -1
    surfaces: dict[str, list[int]] = field(default_factory=dict)   # material -> uids (see DROPOUT)
    tray: tuple[int, ...] = ()


def build_bench(scene: Scene) -> Bench:
    box = scene.box
    bench = Bench(surfaces={k: [] for k in DROPOUT})
    (x0, x1), (y0, y1), h = ROOM_X, ROOM_Y, ROOM_HEIGHT
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    box([hx, hy, 0.01], [cx, cy, -0.01], [0.52, 0.53, 0.50, 1])                 # floor
    box([hx, hy, 0.01], [cx, cy, h + 0.01], [0.88, 0.88, 0.86, 1])              # ceiling
    for y in (y0 - 0.02, y1 + 0.02):
        box([hx + 0.04, 0.02, h / 2], [cx, y, h / 2], WALL)
    for x in (x0 - 0.02, x1 + 0.02):
        box([0.02, hy, h / 2], [x, cy, h / 2], [0.76, 0.78, 0.80, 1])
    box([0.45, 0.03, 1.0], [-1.2, y1 - 0.01, 1.0], [0.45, 0.30, 0.18, 1])       # a door
    box([0.6, 0.15, 0.02], [1.4, y0 + 0.15, 1.4], [0.50, 0.36, 0.22, 1])        # a shelf with boxes
    for k, colour in enumerate(([0.7, 0.2, 0.2, 1], [0.2, 0.5, 0.7, 1], [0.8, 0.7, 0.2, 1])):
        box([0.12, 0.1, 0.1], [1.1 + 0.3 * k, y0 + 0.15, 1.52], colour)

    # The bench: a 3 cm top on a metal frame.
    bx, by = BENCH_CENTRE
    hbx, hby = BENCH_HALF
    bench.top = box([hbx, hby, 0.015], [bx, by, BENCH_TOP - 0.015], BENCH, collision=True)
    bench.surfaces["bench"].append(bench.top)
    for sx in (-1, 1):
        for sy in (-1, 1):
            bench.surfaces["metal"].append(box([0.025, 0.025, (BENCH_TOP - 0.03) / 2],
                                               [bx + sx * (hbx - 0.05), by + sy * (hby - 0.05), (BENCH_TOP - 0.03) / 2],
                                               [0.40, 0.42, 0.45, 1]))
    # The screw tray: an open metal box.
    tx, ty = SCREW_TRAY
    thx, thy, thz = SCREW_TRAY_HALF
    tray_colour = [0.30, 0.34, 0.40, 1]
    ids = [box([thx, thy, TRAY_WALL / 2], [tx, ty, BENCH_TOP + TRAY_WALL / 2], tray_colour)]
    for dx, dy, half in ((thx, 0, [TRAY_WALL / 2, thy, thz]), (-thx, 0, [TRAY_WALL / 2, thy, thz]),
                         (0, thy, [thx, TRAY_WALL / 2, thz]), (0, -thy, [thx, TRAY_WALL / 2, thz])):
        ids.append(box(half, [tx + dx, ty + dy, BENCH_TOP + thz], tray_colour))
    bench.tray = tuple(ids)
    bench.surfaces["metal"].extend(ids)
    # The call lamp on its post.
    lx, ly, lz = LAMP
    bench.surfaces["metal"].append(box([0.012, 0.012, LAMP_HEIGHT / 2], [lx, ly, lz + LAMP_HEIGHT / 2], [0.3, 0.3, 0.3, 1]))
    pb = scene.pb
    bulb = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.045, rgbaColor=LAMP_OFF, specularColor=[0.3] * 3)
    bench.lamp = pb.createMultiBody(0, -1, bulb, [lx, ly, lz + LAMP_HEIGHT + 0.04])
    # The completion tag's post beside the bench (the plate is placed by the cell).
    px, py = COMPLETION_POST
    bench.surfaces["metal"].append(box([0.015, 0.015, COMPLETION_POST_HEIGHT / 2], [px, py, COMPLETION_POST_HEIGHT / 2],
                                       [0.3, 0.3, 0.3, 1]))
    return bench


def set_lamp(scene: Scene, bench: Bench, on: bool) -> None:
    scene.pb.changeVisualShape(bench.lamp, -1, rgbaColor=LAMP_ON if on else LAMP_OFF)


def completion_plate_pose(shown: bool) -> tuple[list, list]:
    """(position, quaternion) of the completion tag's plate: face up on its post when
    shown, turned face down (hidden from every camera) otherwise."""
    px, py = COMPLETION_POST
    z = COMPLETION_POST_HEIGHT + 0.004
    q = [0.0, 0.0, 0.0, 1.0] if shown else [1.0, 0.0, 0.0, 0.0]
    return [px, py, z], q


def tray_slots(n: int) -> np.ndarray:
    """[n, 3] where the screws lie in the tray (centres, lying along y... standing up)."""
    tx, ty = SCREW_TRAY
    thx, thy, _ = SCREW_TRAY_HALF
    cols = int(np.ceil(n / 2))
    xs = tx + (np.arange(cols) - (cols - 1) / 2) * (2 * thx - 0.02) / max(cols - 1, 1)
    out = []
    for k in range(n):
        out.append([xs[k % cols], ty + (-0.012 if k < cols else 0.012), BENCH_TOP + TRAY_WALL + 0.015])
    return np.asarray(out)
