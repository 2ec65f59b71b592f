"""The PyBullet sorting cell: API contract, determinism, expert ground truth, realism knobs."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from hrcdata import sorting as S
from hrcdata.sim.camera import DepthSensorModel
from hrcdata.sim.sorting_cell import SortingCell, SortingCellConfig
from hrcdata.types import RenderedCamera, SimTick

TINY = dict(width=16, height=12)


@pytest.fixture(scope="module")
def episode():
    """One 60 s expert episode (tiny images): the ticks and the onion shapes."""
    with SortingCell(SortingCellConfig(**TINY), seed=0) as cell:
        ticks = list(cell.run(60.0))
        blemished = {o.id: o.shape.blemished for o in cell.onions}
    return ticks, blemished


def _state(tick: SimTick, agent: str) -> S.LocalState:
    return S.LocalState.from_names(tick.groundtruth["agents"][agent]["state"])


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize("kwargs,match", [
    (dict(width=0), "width"), (dict(fps=0.0), "fps"), (dict(n_onions=0), "n_onions"),
    (dict(blemished_fraction=1.5), "blemished_fraction"), (dict(belt_speed_m_s=-0.1), "belt_speed"),
    (dict(timing_jitter=0.95), "timing_jitter"), (dict(lighting_variation=2.0), "lighting_variation"),
    (dict(passerby_rate_per_min=-1.0), "passerby_rate"), (dict(passerby_cameras=("cam_x",)), "passerby_cameras"),
    (dict(depth=DepthSensorModel(max_range_m=10.0)), "max_range_m"), (dict(inspection_error_rate=-0.1), "inspection"),
])
def test_config_rejects_impossible_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SortingCellConfig(**kwargs)


def test_config_defaults_and_seed_validation():
    cfg = SortingCellConfig()
    assert (cfg.width, cfg.height, cfg.fps) == (320, 240, 10.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.width = 10
    with pytest.raises(ValueError, match="seed"):
        SortingCell(SortingCellConfig(**TINY), seed=-1)


# ----------------------------------------------------------------------------- contract
def test_tick_contract_and_static_transforms():
    with SortingCell(SortingCellConfig(width=32, height=24), seed=1) as cell:
        assert cell.camera_names == ("cam_robot", "cam_human", "cam_overhead")
        static = {t.child: t for t in cell.static_transforms()}
        assert static["panda_link0"].parent == "world"
        ticks = list(cell.run(0.5))
        reference = cell.render_reference()
        tmpdir = cell._tmpdir
        assert os.path.isdir(tmpdir)
    assert not os.path.exists(tmpdir)  # meshes cleaned up on close
    assert [t.stamp_ns for t in ticks] == [k * 100_000_000 for k in range(5)]
    for tick in ticks:
        assert set(tick.cameras) == set(cell.camera_names)
        for name, cam in tick.cameras.items():
            assert isinstance(cam, RenderedCamera)
            assert cam.color.shape == (24, 32, 3) and cam.color.dtype == np.uint8
            assert cam.depth_mm.shape == (24, 32) and cam.depth_mm.dtype == np.uint16
            assert np.allclose(static[f"{name}_color_optical_frame"].matrix, cam.T_world_camera)
            truth = tick.groundtruth["cameras"][name]
            assert np.allclose(truth["K"], cam.intrinsics.K) and np.allclose(truth["T_world_camera"], cam.T_world_camera)
            assert 0.0 <= truth["occlusion"] <= 1.0
            assert (cam.depth_mm > 0).mean() > 0.3  # mostly valid depth
        assert set(tick.groundtruth) >= {"cameras", "objects", "agents"}
        json.dumps(tick.groundtruth)  # JSON-serialisable
        assert len(tick.joint_names) == len(tick.joint_positions) == len(tick.joint_velocities) == 9
        assert {t.child for t in tick.tf} >= {"panda_hand", "panda_grasptarget"}
        assert all(t.parent == "panda_link0" for t in tick.tf)
        onion = tick.groundtruth["objects"][0]
        assert set(onion) >= {"id", "class", "blemished", "position", "orientation_xyzw", "status"}
        for agent in ("robot", "human"):
            a = tick.groundtruth["agents"][agent]
            assert S.ACTIONS[a["action_index"]] == a["action"]
            assert S.encode_state(*(_names_to_values(a["state"]))) == a["state_index"]
    for name, image in reference.items():
        assert image[0] == 32 and image[1] == 24


def _names_to_values(names):
    return [values.index(names[factor]) for factor, values in S.STATE_FACTORS]


def test_same_seed_same_bytes_different_seed_differs():
    def run(seed):
        with SortingCell(SortingCellConfig(**TINY), seed=seed) as cell:
            return list(cell.run(1.5))

    a, b, c = run(5), run(5), run(6)
    for ta, tb in zip(a, b):
        assert ta.stamp_ns == tb.stamp_ns
        for name in ta.cameras:
            assert ta.cameras[name].color.tobytes() == tb.cameras[name].color.tobytes()
            assert ta.cameras[name].depth_mm.tobytes() == tb.cameras[name].depth_mm.tobytes()
        assert json.dumps(ta.groundtruth, sort_keys=True) == json.dumps(tb.groundtruth, sort_keys=True)
        assert ta.joint_positions == tb.joint_positions
    assert any(ta.cameras["cam_overhead"].color.tobytes() != tc.cameras["cam_overhead"].color.tobytes()
               for ta, tc in zip(a, c))
    assert a[0].groundtruth["objects"] != c[0].groundtruth["objects"]


# ----------------------------------------------------------------------------- expert ground truth
def test_decisions_follow_the_expert_policy(episode):
    ticks, _ = episode
    for agent in ("robot", "human"):
        decisions = [(k, _state(t, agent), t.groundtruth["agents"][agent]["action_index"])
                     for k, t in enumerate(ticks) if t.groundtruth["agents"][agent]["decision"]]
        assert len(decisions) >= 15, agent
        for k, state, action in decisions:
            assert action == S.expert_policy(state, agent), (agent, k, state.names())


def test_state_transitions_between_decisions_are_legal(episode):
    ticks, _ = episode
    for agent in ("robot", "human"):
        decisions = [k for k, t in enumerate(ticks) if t.groundtruth["agents"][agent]["decision"]]
        for k0, k1 in zip(decisions, decisions[1:]):
            s0, s1 = _state(ticks[k0], agent), _state(ticks[k1], agent)
            a0 = ticks[k0].groundtruth["agents"][agent]["action_index"]
            interrupted = ticks[k1].groundtruth["agents"][agent]["interrupted"]
            if interrupted:
                # Only the robot yields, and only in an interaction; cut short, its onion and
                # belief stay, unless the action had already done its effect (e.g. the onion
                # was released and only the gripper's pause was left).
                assert agent == "robot" and s1.interaction == 1
                assert ((s1.onion, s1.prediction) == (s0.onion, s0.prediction)
                        or s1.with_interaction(0) in S.next_states(s0, a0)), (k0, s0.names(), S.ACTIONS[a0], s1.names())
            elif a0 == S.Action.Noop:
                assert s1.with_interaction(0) == s0.with_interaction(0)
            else:
                assert s1.with_interaction(0) in S.next_states(s0, a0), (agent, k0, s0.names(), S.ACTIONS[a0], s1.names())


def test_every_frame_is_consistent_and_the_robot_yields(episode):
    ticks, _ = episode
    actions_seen = set()
    for tick in ticks:
        robot, human = _state(tick, "robot"), _state(tick, "human")
        assert robot.is_consistent() and human.is_consistent()
        assert robot.interaction == human.interaction == int(S.is_interaction(robot, human))
        robot_action = tick.groundtruth["agents"]["robot"]["action"]
        mid_grasp = robot.onion == S.Onion.OnConveyor and robot.eef == S.Eef.OnConveyor
        if robot.interaction and not mid_grasp:
            assert robot_action == "Noop"
        actions_seen |= {robot_action, tick.groundtruth["agents"]["human"]["action"]}
    assert actions_seen == set(S.ACTIONS)
    assert any(_state(t, "robot").interaction for t in ticks)


def test_blemished_onions_go_to_bins_and_good_ones_back(episode):
    ticks, blemished = episode
    binned, returned = set(), set()
    for before, after in zip(ticks, ticks[1:]):
        prev = {o["id"]: o["status"] for o in before.groundtruth["objects"]}
        for o in after.groundtruth["objects"]:
            if prev[o["id"]].startswith("held_by_") and o["status"] != prev[o["id"]]:
                (binned if o["status"].endswith("_bin") else returned).add(o["id"])
                assert o["status"] in ("in_robot_bin", "in_human_bin", "returned_to_belt")
    assert binned and returned
    assert all(blemished[i] for i in binned)
    assert not any(blemished[i] for i in returned)
    # A picked onion is carried by the hand that holds it.
    for tick in ticks:
        for o in tick.groundtruth["objects"]:
            if o["status"].startswith("held_by_"):
                hand = tick.groundtruth["agents"][o["status"][len("held_by_"):]]["hand_position"]
                assert np.linalg.norm(np.subtract(o["position"], hand)) < 0.15


def test_blemish_can_hide_on_the_belt(episode):
    """Some blemished onion looked Good when detected and was found Bad on inspection."""
    ticks, blemished = episode
    found = False
    for agent in ("robot", "human"):
        for k, tick in enumerate(ticks):
            a = tick.groundtruth["agents"][agent]
            if a["decision"] and a["action"] == "Inspect" and blemished[a["focus_onion"]]:
                assert a["state"]["prediction"] == "Good"  # otherwise the expert would have binned it
                found = True
    assert found


# ----------------------------------------------------------------------------- realism
def test_passerby_occludes_and_ground_truth_says_so():
    cfg = SortingCellConfig(width=32, height=24, passerby_rate_per_min=120.0, passerby_cameras=("cam_robot",))
    with SortingCell(cfg, seed=2) as cell:
        ticks = list(cell.run(6.0))
    fractions = np.array([t.groundtruth["cameras"]["cam_robot"]["passerby_pixel_fraction"] for t in ticks])
    occlusion = np.array([t.groundtruth["cameras"]["cam_robot"]["occlusion"] for t in ticks])
    assert fractions.max() > 0.1
    # While the passer-by is in view it hides the human far more than the robot arm does.
    assert occlusion[fractions > 0].max() > np.median(occlusion[fractions == 0]) + 0.3
    with SortingCell(dataclasses.replace(cfg, passerby_rate_per_min=0.0), seed=2) as cell:
        assert all(t.groundtruth["cameras"]["cam_robot"]["passerby_pixel_fraction"] == 0 for t in cell.run(3.0))


def test_lighting_changes_within_and_between_episodes():
    def lights(seed, variation):
        with SortingCell(SortingCellConfig(**TINY, lighting_variation=variation, lighting_drift_period_s=4.0), seed=seed) as cell:
            return [t.groundtruth["lighting"] for t in cell.run(2.0)]

    a, b, fixed = lights(0, 1.0), lights(1, 1.0), lights(0, 0.0)
    assert a[0] != a[-1] and a[0] != b[0]
    assert all(light == fixed[0] for light in fixed)


def test_onion_meshes_differ_and_blemishes_are_separate_links():
    with SortingCell(SortingCellConfig(**TINY, n_onions=6, blemished_fraction=0.5), seed=3) as cell:
        shapes = [o.shape for o in cell.onions]
        assert sum(s.blemished for s in shapes) == 3
        for i, a in enumerate(shapes):
            for b in shapes[i + 1:]:
                assert a.vertices.shape != b.vertices.shape or not np.allclose(a.vertices, b.vertices)
        for o in cell.onions:
            assert cell.pb.getNumJoints(o.uid) == (1 if o.shape.blemished else 0)


def test_hands_track_the_motion_primitives():
    """Panda IK within 1 cm of every commanded pose; the human's two-link arm exact."""
    with SortingCell(SortingCellConfig(**TINY), seed=4) as cell:
        errors = {"robot": [], "human": []}
        for _ in cell.run(30.0):
            for sorter in (cell.robot, cell.human):
                errors[sorter.name].append(np.linalg.norm(sorter.body.tcp_position() - sorter.pose[:3]))
    assert max(errors["robot"]) < 0.01
    assert max(errors["human"]) < 1e-6
