"""The PyBullet sorting cell: API contract, determinism, expert ground truth, realism knobs."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from hrcdata.tasks import sorting as S
from hrcdata.sim.depth import DepthSensorModel
from scipy.spatial.transform import Rotation

from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.tasks.sorting.regions import BELT_TOP, BELT_X, BELT_Y
from hrcdata.tasks.sorting.regions import HUMAN_REGIONS as HUMAN_LAYOUT
from hrcdata.tasks.sorting.regions import ROBOT_REGIONS as ROBOT_LAYOUT
from hrcdata.types import RenderedCamera

TINY = dict(width=16, height=12)


def _blemished(truths: list[dict]) -> dict[str, bool]:
    """Onion id -> blemished, of every onion seen in the episode (an onion that comes
    round again is a new id)."""
    return {o["id"]: o["blemished"] for truth in truths for o in truth["objects"]}


@pytest.fixture(scope="module")
def episode():
    """One 120 s expert episode's task ground truth (no rendering) and the onions' blemishes."""
    with SortingCell(SortingCellConfig(**TINY), seed=0) as cell:
        truths = list(cell.run_task(120.0))
    return truths, _blemished(truths)


def _state(truth: dict, agent: str, key: str = "state") -> S.LocalState:
    return S.LocalState.from_names(truth["agents"][agent][key])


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
    assert (cfg.width, cfg.height, cfg.fps) == (640, 480, 10.0)  # a D435 colour mode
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
            truth = tick.groundtruth["cameras"][name]
            # /tf_static holds the nominal mount, the truth the pose the image comes from.
            assert np.allclose(static[f"{name}_color_optical_frame"].matrix, truth["T_world_camera_published"])
            assert np.allclose(truth["K"], cam.intrinsics.K) and np.allclose(truth["T_world_camera"], cam.T_world_camera)
            assert truth["D"] == list(cam.intrinsics.distortion) and any(truth["D"])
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
# Facts checked here come from the simulator's object ground truth and from geometry,
# not from re-running the expert policy on the published states.
SEEDS = (0, 1, 2, 3)
LONG_S = 120.0


@pytest.fixture(scope="module")
def episodes(episode):
    """Long task-only episodes on a few seeds: {seed: (truths, blemished)}."""
    out = {0: episode}
    for seed in SEEDS[1:]:
        with SortingCell(SortingCellConfig(**TINY), seed=seed) as cell:
            truths = list(cell.run_task(LONG_S))
            out[seed] = (truths, _blemished(truths))
    return out


def _hand_over_belt(hand, layout, y_range=BELT_Y) -> bool:
    return (BELT_X[0] <= hand[0] <= BELT_X[1] and y_range[0] <= hand[1] <= y_range[1]
            and hand[2] < BELT_TOP + layout.belt_region_height)


def _handlings(truths: list[dict]) -> list[dict]:
    """Each stretch of frames in which an agent had one onion in focus, with what it did
    and what became of the onion right after (None: the episode ended first; "left": it
    left the belt under the exit hood)."""
    out = []
    for agent in S.AGENTS:
        start = None
        for k, truth in enumerate(truths + [None]):
            focus = truth["agents"][agent]["focus_onion"] if truth else None
            prev = truths[k - 1]["agents"][agent]["focus_onion"] if k > 0 else None
            if prev is not None and focus != prev:
                status = {o["id"]: o["status"] for o in truth["objects"]}.get(prev, "left") if truth else None
                actions = {truths[j]["agents"][agent]["action"] for j in range(start, k)}
                out.append(dict(agent=agent, onion=prev, start=start, actions=actions, outcome=status))
            if focus is not None and focus != prev:
                start = k
    return out


def _blemish_facing(truth: dict, onion_id: str, eye) -> float | None:
    """Cosine between the blemish's direction and the direction to `eye` (None: unblemished)."""
    o = next(o for o in truth["objects"] if o["id"] == onion_id)
    if o["blemish_direction"] is None:
        return None
    d = Rotation.from_quat(o["orientation_xyzw"]).apply(o["blemish_direction"])
    to_eye = np.subtract(eye, o["position"])
    return float(d @ to_eye / np.linalg.norm(to_eye))


def test_every_frame_is_a_valid_mdp_step(episodes):
    """(state, action) per frame is a valid pair; state is held between decisions."""
    for truths, _ in episodes.values():
        for k, truth in enumerate(truths):
            flags = set()
            for agent in S.AGENTS:
                a = truth["agents"][agent]
                state, observed = _state(truth, agent), _state(truth, agent, "observed_state")
                assert state.index == a["state_index"] and observed.index == a["observed_state_index"]
                assert S.is_valid_action(state, a["action_index"]), (k, agent, state.names(), a["action"])
                assert state.is_consistent() and observed.is_consistent(), (k, agent)
                flags.add(observed.interaction)
                if a["decision"]:
                    assert state == observed  # a decision is taken on what is observed now
                elif k > 0:
                    assert a["state_index"] == truths[k - 1]["agents"][agent]["state_index"], (k, agent)
                    assert a["action_index"] == truths[k - 1]["agents"][agent]["action_index"], (k, agent)
            assert len(flags) == 1  # one interaction flag for both agents in the observed state


def test_state_transitions_between_decisions_are_legal(episode):
    truths, _ = episode
    for agent in S.AGENTS:
        decisions = [k for k, t in enumerate(truths) if t["agents"][agent]["decision"]]
        assert len(decisions) >= 25, agent
        for k0, k1 in zip(decisions, decisions[1:]):
            s0, s1 = _state(truths[k0], agent), _state(truths[k1], agent)
            a0 = truths[k0]["agents"][agent]["action_index"]
            if truths[k1]["agents"][agent]["interrupted"]:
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


def test_the_robot_yields_in_interactions(episode):
    truths, _ = episode
    actions_seen = set()
    for truth in truths:
        robot = _state(truth, "robot", "observed_state")
        robot_action = truth["agents"]["robot"]["action"]
        mid_grasp = robot.onion == S.Onion.OnConveyor and robot.eef == S.Eef.OnConveyor
        if robot.interaction and not mid_grasp and robot_action == "Pick":
            # Only a Pick whose onion is already off the belt goes on.
            focus = truth["agents"]["robot"]["focus_onion"]
            assert {o["id"]: o["status"] for o in truth["objects"]}[focus] == "held_by_robot"
        elif robot.interaction and not mid_grasp:
            assert robot_action == "Noop"
        actions_seen |= {robot_action, truth["agents"]["human"]["action"]}
    assert actions_seen == set(S.ACTIONS)
    assert any(_state(t, "robot").interaction for t in truths)


def test_robot_does_not_idle_while_it_could_sort(episodes):
    """No long robot Noop while an onion it could reach passes; both agents sort onions.

    (Before: "both agents have no onion in focus" was an interaction, so a human that
    found nothing reachable kept the robot in Noop for 35 s, seed 1.)
    """
    longest_s = 4.0
    for seed, (truths, _) in episodes.items():
        run = 0
        for k, truth in enumerate(truths):
            human_focus = truth["agents"]["human"]["focus_onion"]
            reachable = [o for o in truth["objects"] if o["status"] == "on_belt" and o["id"] != human_focus
                         and ROBOT_LAYOUT.zone_y[0] <= o["position"][1] <= ROBOT_LAYOUT.zone_y[1]
                         and ROBOT_LAYOUT.pick_x[0] <= o["position"][0] <= ROBOT_LAYOUT.pick_x[1]]
            run = run + 1 if truth["agents"]["robot"]["action"] == "Noop" and reachable else 0
            assert run <= longest_s * 10, (seed, k)
        for agent in S.AGENTS:
            sorted_ = [h for h in _handlings(truths) if h["agent"] == agent
                       and h["outcome"] in ("returned_to_belt", f"in_{agent}_bin")]
            assert len(sorted_) >= 3, (seed, agent, len(sorted_))


def test_sorting_outcomes_match_the_onions(episodes):
    """Bins hold only blemished onions; a blemish seen at detection goes straight to the
    bin, a hidden one is found on inspection; good onions go back to the belt."""
    counts = dict(straight=0, inspected_bad=0, good=0)
    for truths, blemished in episodes.values():
        for h in _handlings(truths):
            if h["outcome"] in (None, "on_belt", "left"):
                continue  # the episode ended, or the belt carried it out of reach
            binned = h["outcome"].endswith("_bin")
            assert binned == blemished[h["onion"]], h
            eye = (ROBOT_LAYOUT if h["agent"] == "robot" else HUMAN_LAYOUT).eye
            facing = _blemish_facing(truths[h["start"]], h["onion"], eye)
            if facing is None:
                assert "Inspect" in h["actions"] and h["outcome"] == "returned_to_belt", h
                counts["good"] += 1
            elif facing > 0.5:  # plainly in view when it was detected
                assert "Inspect" not in h["actions"] and binned, h
                counts["straight"] += 1
            elif facing < 0.1:  # facing away: only inspection can reveal it
                assert "Inspect" in h["actions"] and binned, h
                counts["inspected_bad"] += 1
    assert min(counts.values()) >= 2, counts


def _one_onion_actions(blemished: bool, y: float, blemish_up: bool) -> dict[str, list[str]]:
    """Each agent's action sequence (repeats collapsed) with one onion placed by hand."""
    cfg = SortingCellConfig(**TINY, n_onions=1, blemished_fraction=float(blemished), timing_jitter=0.0,
                            passerby_rate_per_min=0.0)
    with SortingCell(cfg, seed=0) as cell:
        onion = cell.onions[0]
        if blemished:
            up = np.array([0.0, 0.0, 1.0 if blemish_up else -1.0])
            rotation, _ = Rotation.align_vectors([up], [onion.shape.blemish_direction])
            onion.orientation = rotation.as_quat()
        onion.position[:] = (-0.15, y, 0.0)
        onion.position[2] = BELT_TOP + onion.rest_height()
        cell._apply_onion(onion)
        truths = list(cell.run_task(15.0))
    out = {}
    for agent in S.AGENTS:
        seq = [t["agents"][agent]["action"] for t in truths]
        out[agent] = [a for k, a in enumerate(seq) if k == 0 or a != seq[k - 1]]
    return out


@pytest.mark.parametrize("blemished,y,blemish_up,robot,human", [
    # Blemish on the underside, in the robot's half: only inspection shows it.
    (True, -0.10, False, ["Detect", "Pick", "Inspect", "PlaceInBin", "Detect"], ["Detect"]),
    # Blemish on top: seen at detection, binned without inspection.
    (True, -0.10, True, ["Detect", "Pick", "PlaceInBin", "Detect"], ["Detect"]),
    # A good onion in the human's half: the human inspects it and puts it back.
    (False, 0.10, False, ["Detect"], ["Detect", "Pick", "Inspect", "PlaceOnConveyor", "Detect"]),
])
def test_one_onion_hand_written_action_sequences(blemished, y, blemish_up, robot, human):
    assert _one_onion_actions(blemished, y, blemish_up) == {"robot": robot, "human": human}


def test_robot_keeps_off_the_belt_while_the_human_reaches_into_the_shared_region(episodes):
    """Where the two zones overlap, the human has priority: while its hand is down there,
    the robot's hand is not on the belt and the robot is not on its way to it."""
    shared_y = (HUMAN_LAYOUT.zone_y[0], ROBOT_LAYOUT.zone_y[1])
    frames = 0
    for seed, (truths, _) in episodes.items():
        for k, truth in enumerate(truths):
            if not _hand_over_belt(truth["agents"]["human"]["hand_position"], HUMAN_LAYOUT, shared_y):
                continue
            frames += 1
            robot = truth["agents"]["robot"]
            held = robot["focus_onion"] is not None and {o["id"]: o["status"] for o in truth["objects"]}[
                robot["focus_onion"]] == "held_by_robot"
            headed = (robot["action"] == "Pick" and not held) or (robot["action"] == "PlaceOnConveyor" and held)
            assert not headed and not _hand_over_belt(robot["hand_position"], ROBOT_LAYOUT), (seed, k, robot["action"])
    assert frames >= 5


def test_run_task_is_run_without_rendering():
    cfg = SortingCellConfig(**TINY)
    with SortingCell(cfg, seed=3) as cell:
        rendered = [{key: t.groundtruth[key] for key in ("agents", "objects", "time_s")} for t in cell.run(3.0)]
    with SortingCell(cfg, seed=3) as cell:
        assert json.dumps(list(cell.run_task(3.0))) == json.dumps(rendered)


def test_a_picked_onion_is_carried_by_the_hand_that_holds_it(episode):
    truths, _ = episode
    carried = 0
    for truth in truths:
        for o in truth["objects"]:
            if o["status"].startswith("held_by_"):
                hand = truth["agents"][o["status"][len("held_by_"):]]["hand_position"]
                assert np.linalg.norm(np.subtract(o["position"], hand)) < 0.15
                carried += 1
    assert carried > 100


def test_blemish_can_hide_on_the_belt(episode):
    """Some blemished onion looked Good when detected and was found Bad on inspection."""
    truths, blemished = episode
    found = False
    for agent in S.AGENTS:
        for truth in truths:
            a = truth["agents"][agent]
            if a["decision"] and a["action"] == "Inspect" and blemished[a["focus_onion"]]:
                assert a["state"]["prediction"] == "Good"  # otherwise the expert would have binned it
                found = True
    assert found


# ----------------------------------------------------------------------------- realism
def test_passerby_occludes_and_ground_truth_says_so():
    cfg = SortingCellConfig(width=32, height=24, passerby_rate_per_min=60.0, passerby_cameras=("cam_robot",),
                            passerby_stop_s=0.0)  # people walking past (the stop: tests/test_occlusion_truth.py)
    with SortingCell(cfg, seed=2) as cell:
        ticks = list(cell.run(6.0))
    fractions = np.array([t.groundtruth["cameras"]["cam_robot"]["passerby_pixel_fraction"] for t in ticks])
    occlusion = np.array([t.groundtruth["cameras"]["cam_robot"]["occlusion"] for t in ticks])
    assert fractions.max() > 0.1
    # While the passer-by is in view it hides the human far more than the robot arm does.
    assert occlusion[fractions > 0].max() > np.median(occlusion[fractions == 0]) + 0.3
    never = dataclasses.replace(cfg, passerby_rate_per_min=0.0, passerby_crossings_per_episode=0)
    with SortingCell(never, seed=2) as cell:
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
    """Panda IK within 1 cm of every commanded pose its joint velocity limits let it
    reach (held back on a few ticks only, and back within 1 cm right after); the
    human's two-link arm exact."""
    with SortingCell(SortingCellConfig(**TINY), seed=4) as cell:
        errors = {"robot": [], "human": []}
        limited = []
        for _ in cell.run_task(30.0):
            for sorter in (cell.robot, cell.human):
                errors[sorter.name].append(np.linalg.norm(sorter.body.tcp_position() - sorter.pose[:3]))
            limited.append(cell.robot.body.limited_last)
    robot, limited = np.array(errors["robot"]), np.array(limited)
    lagging = limited | np.r_[False, limited[:-1]] | np.r_[False, False, limited[:-2]]
    assert robot[~lagging].max() < 0.01
    assert limited.mean() < 0.05 and robot.max() < 0.05
    assert max(errors["human"]) < 1e-6


def test_onions_are_textured():
    """The onion skin varies within the onion's silhouette, unlike a flat-coloured copy.

    Shading varies smoothly over both; the measure is the fine detail left after
    subtracting a 5x5 blur, inside the silhouette shrunk by 3 px (no edge effects).
    """
    import cv2

    from hrcdata.sim.lighting import NEUTRAL_LIGHTING

    with SortingCell(SortingCellConfig(**TINY, n_onions=1, blemished_fraction=0.0), seed=5) as cell:
        pb, onion = cell.pb, cell.onions[0]
        flat = pb.createMultiBody(0, -1, pb.createVisualShape(pb.GEOM_MESH, fileName=onion.shape.mesh_path,
                                                              rgbaColor=onion.shape.color), [0, 0, -5])
        stds = {}
        for uid in (onion.uid, flat):
            # Both bodies at the same pose in turn, seen from 20 cm, neutral light.
            for other in {onion.uid, flat} - {uid}:
                pb.resetBasePositionAndOrientation(other, [0, 0, -5], [0, 0, 0, 1])
            pb.resetBasePositionAndOrientation(uid, [0, 0, 1.5], onion.orientation.tolist())
            view = pb.computeViewMatrix([0, -0.2, 1.55], [0, 0, 1.5], [0, 0, 1])
            proj = pb.computeProjectionMatrixFOV(40, 4 / 3, 0.05, 2.0)
            _, _, rgba, _, seg = pb.getCameraImage(64, 48, view, proj, renderer=pb.ER_TINY_RENDERER,
                                                   **NEUTRAL_LIGHTING.kwargs())
            mask = cv2.erode((np.asarray(seg).reshape(48, 64) == uid).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
            grey = np.asarray(rgba, np.uint8).reshape(48, 64, 4)[..., :3].astype(np.float32).mean(axis=2)
            detail = grey - cv2.GaussianBlur(grey, (5, 5), 0)
            assert mask.sum() > 100
            stds[uid] = float(detail[mask].std())
    assert stds[onion.uid] > 5.0 and stds[onion.uid] > 2.0 * stds[flat], stds  # measured ~7.7 vs ~2.6
