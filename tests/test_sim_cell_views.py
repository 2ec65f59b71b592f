"""What the sorting cell's cameras see: agents in view, onions and blemishes big enough,
a lighting switch and a passer-by in every episode, a person-shaped passer-by."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hrcdata.geometry import invert_transform, quat_to_matrix
from hrcdata.sim.agents import PandaArm
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.sim.lens import project_points
from hrcdata.tasks.sorting.regions import REGIONS

TINY = dict(width=16, height=12)
FACING = {"cam_robot": "human", "cam_human": "robot"}  # the agent each side camera faces


@pytest.fixture(scope="module")
def rendered():
    """A 20 s rendered episode at 16x12 (fields of view do not depend on the size)."""
    with SortingCell(SortingCellConfig(**TINY), seed=0) as cell:
        ticks = list(cell.run(20.0))
        yield ticks, cell.passerby.walker


def test_overhead_keeps_both_agents_in_frame_and_side_cameras_their_agent(rendered):
    ticks, _ = rendered
    for tick in ticks:
        overhead = tick.groundtruth["cameras"]["cam_overhead"]["bodies"]
        assert overhead["robot"]["keypoints_in_frame"] == 1.0 and overhead["human"]["keypoints_in_frame"] == 1.0
    for camera, agent in FACING.items():
        # (but while the episode's passer-by stands in front of the camera, on its step)
        clear = [t for t in ticks if t.groundtruth["cameras"][camera]["passerby_pixel_fraction"] < 0.3]
        assert len(clear) >= 0.2 * len(ticks), camera
        seen = [t.groundtruth["cameras"][camera]["bodies"][agent] for t in clear]
        assert np.mean([s["visible"] for s in seen]) == 1.0, camera
        assert np.mean([s["keypoints_in_frame"] for s in seen]) >= 0.95, camera
        occlusion = [t.groundtruth["cameras"][camera]["occlusion_by_agent"][agent] for t in clear]
        assert np.median([o for o in occlusion if o is not None]) <= 0.35, camera
    # (At 16x12 the glove and the gripper are a pixel at most: seen now and then.)
    assert any(t.groundtruth["cameras"]["cam_robot"]["bodies"]["glove"]["visible"] for t in ticks)
    assert any(t.groundtruth["cameras"]["cam_human"]["bodies"]["gripper"]["visible"] for t in ticks)


def test_every_episode_has_a_lamp_switch_and_a_passerby_crossing(rendered):
    ticks, _ = rendered
    lamp = [t.groundtruth["lighting"]["lamp_on"] for t in ticks]
    assert any(a != b for a, b in zip(lamp, lamp[1:]))
    brightness = [t.groundtruth["lighting"]["ambient"] for t in ticks]
    assert max(brightness) > 1.2 * min(brightness)
    crossing = [max(t.groundtruth["cameras"][c]["passerby_pixel_fraction"] for c in FACING) for t in ticks]
    assert max(crossing) > 0.02
    # Many seeds and lengths: the guarantee holds for every episode (planned for the span of the
    # first run call), and the knobs turn it off.
    for seed in range(8):
        for seconds in (2.0, 7.0, 30.0):
            with SortingCell(SortingCellConfig(**TINY, passerby_rate_per_min=0.0, lighting_switch_rate_per_min=0.0),
                             seed=seed) as cell:
                next(cell.run_task(seconds))
                times = cell.lighting.switch_times
                assert ((times > 0) & (times < seconds)).sum() >= 1, (seed, seconds)
                sights = [_sight_time(cell.passerby, w) for w in cell.passerby.walks]
                assert any(0 < t < seconds for t in sights), (seed, seconds)
    quiet = SortingCellConfig(**TINY, passerby_rate_per_min=0.0, lighting_switch_rate_per_min=0.0,
                              passerby_crossings_per_episode=0, lighting_switches_per_episode=0)
    with SortingCell(quiet, seed=0) as cell:
        next(cell.run_task(10.0))
        assert not cell.passerby.walks and len(cell.lighting.switch_times) == 0


def _sight_time(passerby, walk) -> float:
    x = passerby.line_of_sight_x(walk["camera"], walk["y"])
    return walk["start"] + abs(x - walk["x0"]) / walk["speed"]


def test_the_passerby_is_a_walking_person(rendered):
    _, walker = rendered
    assert len(walker.uids) == 11  # torso, neck, head, two thighs, shins, upper arms, forearms
    strides = []
    for phase in np.linspace(0, 2 * np.pi, 9):
        walker.place([0.0, -1.1, 0.0], 0.0, phase)
        p = walker.points
        assert 1.55 < p["head_top"][2] < 1.95
        assert min(p["ankle_0"][2], p["ankle_1"][2]) < 0.06  # a foot on the floor
        assert p["hip"][2] < p["neck"][2] < p["head_top"][2] and p["wrist_0"][2] < p["elbow_0"][2] < p["neck"][2]
        strides.append(p["ankle_0"][0] - p["ankle_1"][0])
    assert np.ptp(strides) > 0.5  # the legs swing past each other


def test_recorded_joint_velocities_keep_to_the_limits(rendered):
    ticks, _ = rendered
    limits = np.array(PandaArm.VELOCITY_LIMITS)
    for tick in ticks:
        assert (np.abs(tick.joint_velocities) <= limits * (1 + 1e-9)).all()


def _facing(onion, camera_position) -> float:
    d = quat_to_matrix(onion.orientation) @ np.asarray(onion.shape.blemish_direction)
    to_camera = camera_position - onion.position
    return float(d @ to_camera / np.linalg.norm(to_camera))


def test_onions_and_blemishes_are_big_enough_in_the_cameras_facing_an_agent():
    """At 640x480 an onion in the work area of the agent a side camera faces is >= 20 px
    across, and a blemish facing the camera (on the belt or held up) >= 6 px (their
    meshes projected through K and D, unoccluded); a rendered frame's truth boxes agree.
    (Blemishes that face an agent get binned first, so few face cam_robot on the belt.)"""
    across, blemish = {c: [] for c in FACING}, {c: [] for c in FACING}
    with SortingCell(SortingCellConfig(width=640, height=480), seed=1) as cell:
        patches = {o.index: np.asarray(trimesh.load(o.shape.blemish_path, force="mesh").vertices)
                   for o in cell.onions if o.shape.blemished}
        for _ in cell.run_task(60.0):
            for camera, agent in FACING.items():
                cam = cell.cameras[camera]
                T = invert_transform(cam.T_world_camera)
                lay = REGIONS[agent]
                for onion in cell.onions:
                    x, y = onion.position[:2]
                    if not onion.present or onion.status.endswith("_bin") or abs(x) > 0.9:
                        continue
                    R = quat_to_matrix(onion.orientation)
                    on_belt = onion.status in ("on_belt", "returned_to_belt")
                    if on_belt and lay.pick_x[0] <= x <= lay.pick_x[1] and lay.zone_y[0] <= y <= lay.zone_y[1]:
                        uv = project_points((onion.shape.vertices @ R.T + onion.position) @ T[:3, :3].T + T[:3, 3],
                                            cam.intrinsics.K, cam.intrinsics.distortion)
                        across[camera].append(np.ptp(uv, axis=0).max())
                    if onion.index in patches and _facing(onion, cam.T_world_camera[:3, 3]) > 0.7:
                        uv = project_points((patches[onion.index] @ R.T + onion.position) @ T[:3, :3].T + T[:3, 3],
                                            cam.intrinsics.K, cam.intrinsics.distortion)
                        blemish[camera].append(np.ptp(uv, axis=0).max())
        tick = next(cell.run(0.1))
    for camera in FACING:
        assert len(across[camera]) > 50 and len(blemish[camera]) >= 3, camera
        assert np.percentile(across[camera], 5) >= 20, (camera, np.percentile(across[camera], 5))
        assert min(blemish[camera]) >= 6, (camera, min(blemish[camera]))
        boxes = [o["box"] for o in tick.groundtruth["cameras"][camera]["objects"] if o["visible"]]
        assert np.median([max(b[2] - b[0], b[3] - b[1]) + 1 for b in boxes]) >= 20


def test_onions_arrive_and_leave_out_of_every_view():
    """The hoods hide where onions are fed in and where they leave: no camera sees an
    onion within 10 cm of either, so a tracker never sees one appear or vanish (the
    belt runs fast here to bring many through)."""
    from hrcdata.tasks.sorting.regions import EXIT_X, FEED_X

    cfg = SortingCellConfig(width=128, height=96, belt_speed_m_s=0.1, passerby_crossings_per_episode=0,
                            passerby_rate_per_min=0.0)
    with SortingCell(cfg, seed=0) as cell:
        ticks = list(cell.run(15.0))
    first, last = {}, {}
    for k, tick in enumerate(ticks):
        objects = {o["id"]: o for o in tick.groundtruth["objects"]}
        for oid in objects:
            first.setdefault(oid, k)
            last[oid] = k
        for camera, truth in tick.groundtruth["cameras"].items():
            for seen in truth["objects"]:
                x = objects[seen["id"]]["position"][0]
                if seen["visible"]:
                    assert FEED_X + 0.1 < x < EXIT_X - 0.1, (k, camera, seen["id"], x)
    fed = [oid for oid, k in first.items() if k > 0]
    gone = [oid for oid, k in last.items() if k < len(ticks) - 1]
    assert len(fed) >= 3 and len(gone) >= 3
    for oid in fed:
        assert not any(o["visible"] for cam in ticks[first[oid]].groundtruth["cameras"].values()
                       for o in cam["objects"] if o["id"] == oid)
