"""Collision-free placement (hrcdata.sim.placement) against an independent oracle: a
linear program that looks for a plane between the two meshes' vertex sets."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.geometry import quat_to_matrix
from hrcdata.sim.placement import Placer, spiral_offsets
from test_sim_support import separable, shrunk


class Body:
    def __init__(self, pb, shape, uid, position):
        self.shape, self.uid = shape, uid
        self.position = np.asarray(position, float)
        self.orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self.bounding_radius = float(np.linalg.norm(shape.vertices, axis=1).max())
        pb.resetBasePositionAndOrientation(uid, self.position.tolist(), self.orientation.tolist())

    def world(self, position=None):
        p = self.position if position is None else position
        return self.shape.vertices @ quat_to_matrix(self.orientation).T + p


@pytest.fixture()
def scene(tmp_path):
    from hrcdata.sim.bullet import connect_direct
    from hrcdata.sim.onions import create_onion_body, make_onion_shape

    pb = connect_direct()
    rng = np.random.default_rng(3)
    bodies = []
    for i, position in enumerate(([0, 0, 1], [0.3, 0, 1], [0.6, 0, 1])):
        shape = make_onion_shape(str(tmp_path), i, False, rng)
        bodies.append(Body(pb, shape, create_onion_body(pb, shape, pb._client), position))
    yield pb, Placer(pb, pb._client), bodies
    pb.disconnect()


def test_drop_lands_on_top_of_another_onion_without_entering_it(scene):
    pb, placer, (a, b, _) = scene
    rest = placer.drop(b, [0.005, 0.0, 1.3], b.orientation, [a], floor_z=0.5)
    assert rest[:2] == pytest.approx([0.005, 0.0]) and 1.03 < rest[2] < 1.1
    assert separable(shrunk(a.world(), 5e-4), shrunk(b.world(rest), 5e-4))
    grown = b.world(rest) - [0, 0, 0.004]  # 4 mm lower it would be inside
    assert not separable(a.world(), grown)
    assert (b.position == [0.3, 0, 1]).all()  # the query leaves the body where it was
    # Nothing below: it falls to the floor.
    assert placer.drop(b, [0.3, 0.3, 1.3], b.orientation, [a], floor_z=0.7)[2] == pytest.approx(0.7)


def test_clearance_and_free_spot_agree_with_the_oracle(scene):
    pb, placer, (a, b, c) = scene
    for dx in (0.05, 0.07, 0.09, 0.12):
        gap = placer.clearance_at(b, [dx, 0, 1], b.orientation, [a])
        assert (gap > 0) == separable(a.world(), b.world(np.array([dx, 0, 1]))) or abs(gap) < 0.003
    spots = [((x, 0.0, 1.0), b.orientation) for x in (0.02, 0.04, 0.3)]
    found = placer.free_spot(b, spots, [a, c], clearance=0.01)
    assert found is not None and found[0][0] == pytest.approx(0.3)
    assert placer.free_spot(b, spots[:2], [a], clearance=0.01) is None


def test_spiral_offsets_start_at_the_origin_nearest_first():
    offsets = spiral_offsets(0.01, 3)
    assert len(offsets) == 1 + 6 + 12 + 18 and (offsets[0] == 0).all()
    r = np.hypot(*offsets.T)
    assert (np.diff(r) > -1e-12).all()
