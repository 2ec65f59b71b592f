"""The sorting cell's geometry over long seeded episodes: nothing interpenetrates, ids are
never reused, the Panda keeps to its joint velocity limits, grasps touch the onion.

The overlap oracle is independent of the cell's own placement search (PyBullet's GJK):
two onions overlap iff no plane separates the convex hulls of their meshes, decided
by a linear program on the meshes' vertices (scipy), hulls shrunk by half a
millimetre so that resting contact does not count. A mesh lies inside its hull, so
separated hulls mean separated onions.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from test_sim_support import separable, shrunk

from hrcdata.geometry import quat_to_matrix
from hrcdata.sim.agents import PandaArm
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.tasks.sorting.regions import BELT_TOP, EXIT_X, FEED_X, HOOD_HEIGHT, HOOD_INNER_X, REGIONS

TINY = dict(width=16, height=12)
LONG_S = 300.0


def _episode(seed: int, **config) -> dict:
    """A long task-only episode: per tick the truth, the Panda's joints and (sampled)
    the grasps' finger geometry; the onion bodies' shapes."""
    with SortingCell(SortingCellConfig(**TINY, **config), seed=seed) as cell:
        shapes = {o.index: o.shape.vertices for o in cell.onions}
        radius = {o.index: o.bounding_radius for o in cell.onions}
        truths, joints, grasps = [], [], []
        for k, truth in enumerate(cell.run_task(LONG_S)):
            truths.append(truth)
            joints.append(cell.robot.body.q.copy())
            if k % 5 == 0:
                grasps.append(_grasp_geometry(cell))
        fps = cell.config.fps
    return dict(truths=truths, joints=np.array(joints), shapes=shapes, radius=radius, grasps=grasps, fps=fps)


@pytest.fixture(scope="module")
def long_episode():
    return _episode(11)


@pytest.fixture(scope="module")
def crowded_episode():
    """Every onion blemished and the belt full: both bins fill up, onions land on and
    beside each other."""
    return _episode(12, n_onions=14, blemished_fraction=1.0)


def _world_vertices(shapes, o) -> np.ndarray:
    return shapes[o["body"]] @ quat_to_matrix(o["orientation_xyzw"]).T + np.asarray(o["position"])


@pytest.mark.parametrize("name", ["long_episode", "crowded_episode"])
def test_no_two_onions_ever_overlap(name, request):
    episode = request.getfixturevalue(name)
    truths, shapes, radius = episode["truths"], episode["shapes"], episode["radius"]
    checked, cache = 0, {}
    for k, truth in enumerate(truths):
        objs = truth["objects"]
        for i in range(len(objs)):
            for j in range(i + 1, len(objs)):
                a, b = objs[i], objs[j]
                gap = np.linalg.norm(np.subtract(a["position"], b["position"]))
                if gap > radius[a["body"]] + radius[b["body"]]:
                    continue  # bounding spheres apart
                A, B = _world_vertices(shapes, a), _world_vertices(shapes, b)
                key = (a["body"], b["body"], tuple(np.round(B.mean(0) - A.mean(0), 6)), tuple(np.round(A[0] - A.mean(0), 6)),
                       tuple(np.round(B[0] - B.mean(0), 6)))
                if key not in cache:
                    cache[key] = separable(shrunk(A, 5e-4), shrunk(B, 5e-4))
                    checked += 1
                assert cache[key], (k, a["id"], b["id"], a["status"], b["status"], round(gap, 4))
    if name == "crowded_episode":
        assert checked >= 5  # full bins bring pairs close enough for the hulls to decide


@pytest.mark.parametrize("name", ["long_episode", "crowded_episode"])
def test_onions_rest_on_the_belt_and_inside_the_bins(name, request):
    episode = request.getfixturevalue(name)
    truths, shapes = episode["truths"], episode["shapes"]
    binned = 0
    for truth in truths:
        for o in truth["objects"]:
            v = _world_vertices(shapes, o)
            if o["status"] in ("on_belt", "returned_to_belt"):
                assert abs(v[:, 2].min() - BELT_TOP) < 0.002, o["id"]
                assert v[:, 2].max() < BELT_TOP + HOOD_HEIGHT - 0.008, o["id"]  # passes under the hoods' roof
            elif o["status"].endswith("_bin"):
                lay = REGIONS[o["status"][3:-4]]
                bx, by = lay.bin_centre
                inner = lay.bin_half - 0.005
                assert (np.abs(v[:, 0] - bx) < inner).all() and (np.abs(v[:, 1] - by) < inner).all(), o["id"]
                assert v[:, 2].min() >= lay.bin_floor - 1e-6, o["id"]
                binned += 1
    assert binned > 100


def test_ids_are_never_reused(long_episode):
    """Each id is in the cell for one unbroken stretch: it appears under the feed hood
    (or at the start) and leaves under the exit hood, never to come back; a body that
    comes round again does so under a new id."""
    truths, fps = long_episode["truths"], long_episode["fps"]
    first, last, bodies = {}, {}, {}
    for k, truth in enumerate(truths):
        ids = {o["id"]: o for o in truth["objects"]}
        assert len(ids) == len(truth["objects"])
        for oid, o in ids.items():
            if oid in last and last[oid] != k - 1:
                pytest.fail(f"{oid} came back at tick {k} after leaving at tick {last[oid]}")
            first.setdefault(oid, (k, o))
            last[oid] = k
            bodies.setdefault(o["body"], set()).add(oid)
        for agent in truth["agents"].values():
            assert agent["focus_onion"] is None or agent["focus_onion"] in ids
    n = len(truths)
    for oid, (k, o) in first.items():
        if k > 0:  # fed in: under the feed hood, on the belt
            assert abs(o["position"][0] - FEED_X) < 1e-9 and o["status"] == "on_belt", oid
    for oid, k in last.items():
        if k < n - 1:  # left: under the exit hood
            o = next(o for o in truths[k]["objects"] if o["id"] == oid)
            assert o["position"][0] > EXIT_X - 0.03 * 2 / fps and o["position"][0] > HOOD_INNER_X, oid
    assert sum(len(ids) > 1 for ids in bodies.values()) >= 2  # recycled bodies got new ids
    assert len(first) > len(bodies)


def test_panda_keeps_to_its_joint_velocity_limits(long_episode):
    q, fps = long_episode["joints"], long_episode["fps"]
    velocity = np.abs(np.diff(q, axis=0)) * fps
    limits = np.array(PandaArm.VELOCITY_LIMITS)
    assert (velocity <= limits * (1 + 1e-9)).all(), velocity.max(axis=0)
    assert velocity[:, 6].max() > 0.5 * limits[6]  # the wrist does turn (inspection, grasps)


def _grasp_geometry(cell) -> dict:
    """World geometry of the grasps under way: the Panda's finger hulls and the glove's
    finger capsules, with the onion each holds."""
    import trimesh

    pb = cell.pb
    out = {}
    for sorter in (cell.robot, cell.human):
        if not sorter.held:
            continue
        onion = sorter.focus
        world = onion.shape.vertices @ quat_to_matrix(onion.orientation).T + onion.position
        parts = []
        if sorter is cell.robot:
            arm = sorter.body
            for link in arm.FINGER_LINKS:
                data = pb.getCollisionShapeData(arm.uid, link)[0]
                mesh = np.asarray(trimesh.load(data[4].decode() if isinstance(data[4], bytes) else data[4],
                                               force="mesh").vertices)
                com_pos, com_orn = pb.getLinkState(arm.uid, link, computeForwardKinematics=True)[:2]
                pos, orn = pb.multiplyTransforms(com_pos, com_orn, data[5], data[6])
                parts.append(("hull", mesh @ quat_to_matrix(orn).T + np.asarray(pos)))
        else:
            hand = sorter.body.hand
            for a, b in hand.chains:
                for link in (a, b):
                    data = pb.getCollisionShapeData(hand.uid, link)[0]
                    length, r = data[3][0], data[3][1]
                    com_pos, com_orn = pb.getLinkState(hand.uid, link, computeForwardKinematics=True)[:2]
                    pos, orn = pb.multiplyTransforms(com_pos, com_orn, data[5], data[6])
                    axis = quat_to_matrix(orn)[:, 2]
                    ends = np.asarray(pos) + np.outer(np.linspace(-0.5, 0.5, 9), axis * length)
                    parts.append(("capsule", ends, r, link == b))
        out[sorter.name] = (world, parts)
    return out


def test_grasps_touch_the_onion_without_entering_it(long_episode):
    """The Panda's pads close to within 2.5 mm of the onion and never into it; the
    glove's fingertips wrap it (most within 3 mm) and no phalanx enters it."""
    robot_grasps = human_grasps = 0
    for sample in long_episode["grasps"]:
        if "robot" in sample:
            onion, parts = sample["robot"]
            for _, finger in parts:
                assert separable(shrunk(onion, 2e-4), finger)           # not inside
                assert not separable(shrunk(onion, -0.0025), finger)    # but within 2.5 mm
            robot_grasps += 1
        if "human" in sample:
            onion, parts = sample["human"]
            hull = ConvexHull(onion)
            touching = 0
            for _, ends, r, distal in parts:
                # The largest facet-plane distance bounds the distance to the hull from below.
                plane = (ends @ hull.equations[:, :3].T + hull.equations[:, 3]).max(axis=1)
                assert plane.min() >= r - 5e-4                           # no phalanx enters the onion
                touching += bool(distal and plane.min() <= r + 0.003)
            assert touching >= 3
            human_grasps += 1
    assert robot_grasps >= 10 and human_grasps >= 10


def test_the_overlap_oracle_sees_an_overlap():
    rng = np.random.default_rng(0)
    from hrcdata.sim.onions import onion_vertices_and_faces

    a, _ = onion_vertices_and_faces(rng, 0.035)
    b, _ = onion_vertices_and_faces(rng, 0.035)
    assert not separable(shrunk(a, 5e-4), shrunk(b + [0.05, 0, 0], 5e-4))   # 2 cm deep in each other
    assert separable(shrunk(a, 5e-4), shrunk(b + [0.12, 0, 0], 5e-4))
