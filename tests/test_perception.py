"""The perception pipeline on a tiny fresh recording, against the simulator's truth:
positions of tracked onions, the tracks contract, calibrations, missing depth, the
scene frames extract reads, and `hrcdata perceive` / `hrcdata extract` end to end.

Boxes come from `tests/perception_inputs.TruthDetector` (the detector's own training
labels), so these tests are about tracking, localisation and frames, not detection;
the CLI tests run the classical detector (no weights needed)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from hrcdata.detectors.labels import MIN_VISIBLE_PX
from hrcdata.calibration.files import Calibration, CameraCalibration, write_calibration
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, transform_points
from hrcdata.detectors.tracking import Detection, MultiObjectTracker, TrackerConfig
from hrcdata.labelers.tracked_scene import make_perception
from hrcdata.perception import ONLINE_TRACKING, TRACK_COLUMNS, PerceptionConfig, perceive_recording
from hrcdata.perception.detections import TrackedDetections, drop_weak_tracks, resolve_tentative
from hrcdata.rigs import RigChoice, Workspace, default_rig, resolve_rig
from hrcdata.recording import Recording
from hrcdata.recording.streams import transform_between
from hrcdata.types import SyncedFrames

from perception_inputs import TruthDetector

W, H = 160, 120
BASE = "panda_link0"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("rec") / "r"
    assert main(["record", "sorting", "--episodes", "1", "--seconds", "4", "--width", str(W), "--height", str(H),
                 "--seed", "3", "--passerby-stop", "0", "--jobs", "1", "--quiet", "--out", str(out)]) == 0
    return next(out.glob("*.mcap"))


@pytest.fixture(scope="module")
def truth(recording):
    with Recording(recording) as rec:
        by_stamp: dict[int, dict] = {}
        for gt in rec.groundtruth(["objects", "cameras", "agents"]):
            by_stamp.setdefault(gt.stamp_ns, {})[gt.key] = gt.data
        T_base_world = transform_between(rec.static_transforms(), BASE, "world")
    return by_stamp, T_base_world


@pytest.fixture(scope="module")
def detector(recording):
    return TruthDetector(recording)


@pytest.fixture(scope="module")
def true_calibration(recording, truth, tmp_path_factory):
    """A calibration holding each camera's TRUE pose (the published /tf_static is off
    by the rig's mount errors) and its camera_info intrinsics."""
    by_stamp, T_base_world = truth
    first = by_stamp[min(by_stamp)]["cameras"]
    with Recording(recording) as rec:
        intrinsics = dict(rec.intrinsics)
    cameras = {name: CameraCalibration("eye-to-hand", T_base_world @ np.asarray(cam["T_world_camera"]), "truth",
                                       intrinsics=intrinsics[name]) for name, cam in first.items()}
    return write_calibration(tmp_path_factory.mktemp("calib") / "true.yaml", Calibration(BASE, cameras))


def _errors_to_truth(tracks, truth) -> np.ndarray:
    """Each localised onion row's distance to the nearest true onion (base frame)."""
    by_stamp, T_base_world = truth
    rows = tracks[tracks["label"].str.startswith("onion") & tracks["x"].notna()]
    out = []
    for stamp, group in rows.groupby("stamp_ns"):
        true = transform_points(T_base_world, np.array([o["position"] for o in by_stamp[stamp]["objects"]]))
        for p in group[["x", "y", "z"]].to_numpy():
            out.append(np.min(np.linalg.norm(true - p, axis=1)))
    return np.asarray(out)


@pytest.fixture(scope="module")
def tracks(recording, detector, true_calibration):
    return perceive_recording(recording, detector, calibration=true_calibration)


def test_tracked_onions_lie_where_the_simulator_put_them(tracks, truth):
    err = _errors_to_truth(tracks, truth)
    assert len(err) > 50
    # 160x120 images: a pixel is ~2 cm at 2 m; the thesis ROI holds the centre to ~1 px.
    assert np.median(err) < 0.02 and np.percentile(err, 80) < 0.03


def test_tracks_begin_at_their_objects_first_frame(recording, detector, tracks):
    """Offline, a track's tentative detections are reported too: the objects in view from
    the first frame are tracked from it, where the online tracker starts min_hits - 1
    frames late; stitching leaves rows where they were, only their ids change."""
    online = perceive_recording(recording, detector, cameras=["cam_robot"], config=ONLINE_TRACKING)
    offline = tracks[tracks["camera"] == "cam_robot"]
    stamps = sorted(set(offline["stamp_ns"]))
    late = ONLINE_TRACKING.tracker.min_hits - 1
    assert not online["stamp_ns"].isin(stamps[:late]).any()
    first = offline[offline["stamp_ns"] == stamps[0]]
    assert len(first) == len(online[online["stamp_ns"] == stamps[late]]) > 0
    both = online.merge(offline, on=["stamp_ns", "u0", "v0", "u1", "v1"])
    assert len(both) == len(online)


def test_tentative_rows_take_their_confirmed_ids_also_when_no_track_died():
    tracker = MultiObjectTracker(TrackerConfig(min_hits=2), report_tentative=True)
    reported = [tracker.update([Detection((10.0, 10.0, 22.0, 22.0))], k * 100_000_000) for k in range(3)]
    rows = _rows(camera=["c"] * 3, track_id=[r[0].track_id for r in reported], x=[0.0, 1.0, 2.0])
    assert rows.track_id[0] < 0
    resolved = resolve_tentative(rows, {"c": tracker})
    assert resolved.track_id.tolist() == [1, 1, 1] and resolved.points[:, 0].tolist() == [0.0, 1.0, 2.0]
    assert rows.track_id[0] < 0  # a new table: the input is never edited in place


def _rows(camera, track_id, x, label=None, presence=None) -> TrackedDetections:
    n = len(camera)
    return TrackedDetections(np.arange(n, dtype=np.int64), np.array(camera, object), np.array(track_id, np.int64),
                             np.array(label or ["onion_good"] * n, object), np.ones(n),
                             np.array(presence or [1.0] * n, float), np.zeros((n, 4)),
                             np.column_stack([np.asarray(x, float), np.zeros(n), np.zeros(n)]), np.arange(n))


def test_tracked_detections_are_columns_filtered_and_concatenated():
    rows = _rows(camera=["a", "a", "b"], track_id=[1, 2, 3], x=[0.0, 1.0, 2.0])
    assert rows[np.array([True, False, True])].track_id.tolist() == [1, 3]
    both = TrackedDetections.concat([rows, TrackedDetections.empty(), rows])
    assert len(both) == 6 and both.camera.tolist() == ["a", "a", "b"] * 2
    with pytest.raises(ValueError, match="rows"):
        TrackedDetections(*(getattr(rows, f) for f in ("stamp_ns", "camera")), rows.track_id[:2], rows.label,
                          rows.score, rows.presence, rows.boxes, rows.points, rows.sync)


def test_weak_onion_tracks_go_other_labels_stay():
    """An onion track whose mean presence is under the detector's bar goes whole (all
    its rows, strong ones too); an onion track over it stays, and so does a glove track
    however weak (the cell's one glove is the human's hand)."""
    labels = ["onion_good"] * 3 + ["onion_blemished", "onion_good"] + ["glove"] * 2
    rows = _rows(camera=["c"] * 7, track_id=[1, 1, 1, 2, 2, 3, 3], label=labels,
                 presence=[0.9, 0.5, 0.4, 0.7, 0.8, 0.2, 0.3], x=list(range(7)))
    kept = drop_weak_tracks(rows, 0.65)
    assert kept.track_id.tolist() == [2, 2, 3, 3] and kept.points[:, 0].tolist() == [3, 4, 5, 6]
    assert len(drop_weak_tracks(kept, 0.0)) == 4 and len(rows) == 7
    from hrcdata.detectors.base import track_presence
    from hrcdata.detectors.classical import ClassicalConfig, ClassicalDetector
    assert track_presence(ClassicalDetector(ClassicalConfig(min_track_fill=0.6))) == 0.6
    assert track_presence(TruthDetector.__new__(TruthDetector)) == 0.0
    from hrcdata.detectors.fusion import FusedDetector
    assert track_presence(FusedDetector([ClassicalDetector(), ClassicalDetector()])) == 0.55


def test_a_workspace_keeps_what_lies_inside_it(recording, detector, tracks, truth):
    """Detections localised outside the workspace never become tracks: with the world's
    x < 0 half of the belt as the workspace, every localised row lies in it, and the
    unbounded run had rows outside (so the test can fail)."""
    _, T_base_world = truth
    T_world_base = np.linalg.inv(T_base_world)
    half = Workspace("world", (-5.0, -5.0, -5.0), (0.0, 5.0, 5.0))
    cut = perceive_recording(recording, detector, calibration=None, config=dataclasses.replace(PerceptionConfig(),
                                                                                               workspace=half))
    x_all = transform_points(T_world_base, tracks[["x", "y", "z"]].to_numpy(float))[:, 0]
    x_cut = transform_points(T_world_base, cut[["x", "y", "z"]].to_numpy(float))[:, 0]
    assert (x_all[np.isfinite(x_all)] > 0.05).sum() > 20
    assert len(x_cut) > 20 and (x_cut[np.isfinite(x_cut)] <= 0.0).all()
    assert default_rig("sorting").workspace is not None
    box = Workspace.parse("world:-5,0,-5,5,-5,5")
    assert box == half
    for bad in ("world:1,0,0,1,0,1", "world:1,2,3", "nowhere", "-1,1,-1,1,-1,1", "sorting"):
        with pytest.raises(BadInputError, match="--workspace") as err:
            Workspace.parse(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(BadInputError, match="does not place the workspace's frame 'table'"):
        perceive_recording(recording, detector, cameras=["cam_robot"],
                           config=PerceptionConfig(workspace=Workspace("table", (0, 0, 0), (1, 1, 1))))


def test_tf_static_gives_the_published_poses(recording, detector, tracks, truth):
    # Without a calibration the points go through /tf_static (the rig's published
    # mounts, a few mm and ~1 deg off the true ones): the same boxes, other points.
    plain = perceive_recording(recording, detector, cameras=["cam_robot"])
    both = plain.merge(tracks, on=["stamp_ns", "camera", "track_id"], suffixes=("", "_cal")).dropna(subset=["x", "x_cal"])
    assert len(both) > 20 and np.allclose(both["u0"], both["u0_cal"])
    shift = np.linalg.norm(both[["x", "y", "z"]].to_numpy() - both[["x_cal", "y_cal", "z_cal"]].to_numpy(), axis=1)
    assert 0.001 < np.median(shift) < 0.08


def test_tracks_follow_the_contract(tracks):
    assert list(tracks.columns[:len(TRACK_COLUMNS)]) == list(TRACK_COLUMNS)
    assert tracks["stamp_ns"].dtype == np.int64 and tracks["track_id"].dtype == np.int64
    assert (tracks["track_id"] > 0).all()   # no provisional id of a tentative track is left
    for c in ("score", "u0", "v0", "u1", "v1", "x", "y", "z"):
        assert tracks[c].dtype == np.float64
    for c in ("camera", "label", "frame"):
        assert pd.api.types.is_string_dtype(tracks[c])
    assert set(tracks["frame"]) == {BASE} and set(tracks["camera"]) == {"cam_robot", "cam_human", "cam_overhead"}
    assert not tracks.duplicated(["camera", "stamp_ns", "track_id"]).any()
    # One class per track: the majority of its detections' classes, weighted by score.
    assert (tracks.groupby(["camera", "track_id"])["label"].nunique() == 1).all()
    for (_, _), g in tracks.groupby(["camera", "track_id"]):
        votes = g.groupby("detected_label")["score"].sum()
        assert g["label"].iloc[0] == votes.idxmax()
    assert (tracks["u1"] > tracks["u0"]).all() and (tracks["v1"] > tracks["v0"]).all()


def test_a_calibration_for_another_camera_is_one_line(recording, detector, tmp_path):
    with Recording(recording) as rec:
        k = rec.intrinsics["cam_robot"]
    other = CameraIntrinsics.from_K(np.diag([k.fx * 2, k.fy * 2, 1.0]) + np.array([[0, 0, k.cx * 2], [0, 0, k.cy * 2], [0, 0, 0]]),
                                    k.width * 2, k.height * 2)
    path = write_calibration(tmp_path / "c.yaml", Calibration(BASE, {
        "cam_robot": CameraCalibration("eye-to-hand", np.eye(4), "tsai", intrinsics=other)}))
    with pytest.raises(BadInputError, match=r"calibrated at 320x240 but the images are 160x120") as err:
        perceive_recording(recording, detector, calibration=path, cameras=["cam_robot"])
    assert "\n" not in str(err.value)
    with pytest.raises(BadInputError, match="no camera 'cam_human'"):
        perceive_recording(recording, detector, calibration=path, cameras=["cam_human"])


class _WithoutDepth:
    """A recording whose depth stream gave nothing (every pixel 0 = NaN)."""

    def __init__(self, recording):
        self._rec = recording

    def __getattr__(self, name):
        return getattr(self._rec, name)

    def frames(self):
        for synced in self._rec.frames():
            yield SyncedFrames(synced.stamp_ns, {
                n: dataclasses.replace(f, depth_m=np.full_like(f.depth_m, np.nan)) for n, f in synced.frames.items()})


def test_without_depth_positions_are_nan_never_a_wrong_point(recording, detector):
    with Recording(recording) as rec:
        blind = perceive_recording(_WithoutDepth(rec), detector, cameras=["cam_robot"])
    assert len(blind) > 20 and blind[["x", "y", "z"]].isna().all().all()


def test_scene_frames_hold_the_hands_and_what_each_agents_camera_sees(recording, detector, truth):
    by_stamp, _ = truth
    perception = make_perception(detector=detector)
    with Recording(recording) as rec:
        frames = perception.scene_frames(rec, resolve_rig(rec).spec)
    assert [f.stamp_ns for f in frames] == sorted(by_stamp)
    robot = [np.linalg.norm(f.hands["robot"] - by_stamp[f.stamp_ns]["agents"]["robot"]["hand_position"]) for f in frames]
    assert max(robot) < 1e-4  # the robot's own /tf
    human = [np.linalg.norm(f.hands["human"] - by_stamp[f.stamp_ns]["agents"]["human"]["hand_position"])
             for f in frames if f.hands["human"] is not None]
    assert len(human) > 0.5 * len(frames) and np.median(human) < 0.04  # the glove seen by cam_robot
    seen = [o for f in frames for o in f.onions_for("human")]
    assert seen and all(o.verdict_for("human") in (True, False, None) for o in seen)
    # World frame: onions on the belt lie near its top (0.80 m), give or take an onion.
    z = np.array([o.position[2] for f in frames for a in ("robot", "human") for o in f.onions_for(a)])
    assert np.median(np.abs(z - 0.82)) < 0.05
    # Every perceived camera's onions, for the reach: each lies at a true onion.
    points = np.concatenate([f.onion_points for f in frames])
    assert len(points) >= len(z)
    near = [min(np.linalg.norm(np.asarray(o["position"]) - q) for o in by_stamp[f.stamp_ns]["objects"])
            for f in frames for q in f.onion_points]
    assert np.median(near) < 0.03


def test_each_agents_verdict_is_what_the_camera_on_its_own_side_shows(recording, detector, truth):
    """An agent believes what its own viewpoint showed: its verdict on an onion is the
    class the camera on its side gave that onion in that frame (the truth detector's:
    blemished where the simulator says the blemish shows in that camera), unknown where
    that camera has no box of it; the facing camera's class stays `blemished`."""
    by_stamp, _ = truth
    perception = make_perception(detector=detector)
    with Recording(recording) as rec:
        rig = resolve_rig(rec).spec
        frames = perception.scene_frames(rec, rig)
    assert rig.verdict() == {"robot": "cam_robot", "human": "cam_human"}
    assert rig.facing() == {"robot": "cam_human", "human": "cam_robot"}
    judged = differ = unjudged = 0
    for f in frames:
        objects = by_stamp[f.stamp_ns]["objects"]
        cameras = by_stamp[f.stamp_ns]["cameras"]
        for agent, own in rig.verdict().items():
            facing = rig.facing()[agent]
            for o in f.onions_for(agent):
                nearest = min(objects, key=lambda t: np.linalg.norm(np.asarray(t["position"]) - o.position))
                seen_by = {c: {x["id"]: x for x in cameras[c]["objects"]}.get(nearest["id"], {}) for c in (own, facing)}
                verdict = o.verdict_for(agent)
                if verdict is None:  # that camera has no (tracked, localised) box of it
                    unjudged += seen_by[own].get("pixels", 0) >= MIN_VISIBLE_PX
                    continue
                judged += 1
                assert verdict == bool(nearest["blemished"] and seen_by[own]["blemish_visible"]), (agent, nearest["id"])
                differ += verdict != o.blemished
    assert judged > 50 and differ > 0 and unjudged < 0.2 * judged, (judged, differ, unjudged)


def test_perceive_cli_end_to_end(recording, tmp_path, capsys):
    from hrcdata.cli import main

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a recording")
    out = tmp_path / "tracks"
    rc = main(["perceive", str(recording), str(bad), "--classical", "--cameras", "cam_robot", "--jobs", "1", "--quiet",
               "--out", str(out)])
    assert rc == 1 and f"hrcdata: error: {bad}" in capsys.readouterr().err
    table = pd.read_parquet(out / "tracks.parquet")
    assert list(table.columns[1:len(TRACK_COLUMNS) + 1]) == list(TRACK_COLUMNS)
    assert set(table["recording"]) == {str(recording)} and set(table["camera"]) == {"cam_robot"} and len(table) > 0
    assert main(["perceive", str(recording), "--classical", "--quiet", "--out", str(out)]) == 2  # the --out rule
    # A workspace that holds nothing: the (empty) table is written and the user told why.
    capsys.readouterr()
    far = tmp_path / "far"
    assert main(["perceive", str(recording), "--classical", "--cameras", "cam_robot", "--jobs", "1", "--quiet",
                 "--workspace", "world:50,51,50,51,50,51", "--out", str(far)]) == 0
    assert len(pd.read_parquet(far / "tracks.parquet")) == 0
    assert "nothing was tracked inside --workspace world:50,51,50,51,50,51" in capsys.readouterr().err
    assert main(["extract", str(recording), "--workspace", "world:1,0", "--out", str(tmp_path / "ds")]) == 2
    assert "--workspace 'world:1,0': give FRAME:x0,x1,y0,y1,z0,z1" in capsys.readouterr().err


def test_extract_cli_runs_perception_and_labelling_end_to_end(recording, tmp_path):
    from hrcdata.cli import main
    from hrcdata.datasets.trajectories import TrajectoryDataset

    out = tmp_path / "ds"
    assert main(["extract", str(recording), "--classical", "--labeler", "rules", "--jobs", "1", "--quiet",
                 "--out", str(out)]) == 0
    ds = TrajectoryDataset.read(out)
    assert ds.meta.domain == "sorting-team" and set(ds.steps["agent"]) <= {"robot", "human"} and len(ds.steps)
    assert ds.meta.provenance["perception"] == "detector" and ds.meta.provenance["options"]["detector"] == "classical"


def test_extract_takes_a_rigs_own_camera_names(recording, tmp_path, capsys):
    """--camera AGENT=CAMERA names the camera facing an agent on another rig (here the
    cell's overhead camera for the robot); its verdicts then come from that camera too.
    A malformed pair or a camera the recording lacks is one clear line, non-zero exit."""
    from hrcdata.cli import main
    from hrcdata.datasets.trajectories import TrajectoryDataset

    out = tmp_path / "ds"
    assert main(["extract", str(recording), "--labeler", "rules", "--camera", "robot=cam_overhead", "--jobs", "1",
                 "--quiet", "--out", str(out)]) == 0
    rig = TrajectoryDataset.read(out).meta.provenance["recordings"][0]["rig"]
    assert rig["facing"] == "human=cam_robot,robot=cam_overhead"
    assert rig["verdict"] == "human=cam_robot,robot=cam_overhead"
    capsys.readouterr()
    assert main(["extract", str(recording), "--camera", "robot", "--quiet", "--out", str(tmp_path / "x")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--camera takes AGENT=CAMERA" in err[0]
    assert main(["extract", str(recording), "--labeler", "rules", "--camera", "human=cam_nowhere", "--jobs", "1",
                 "--quiet", "--out", str(tmp_path / "y")]) != 0
    assert "no camera 'cam_nowhere'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def _shift(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


class _TfOnly:
    """A recording holding only /tf: an arm whose links arrive in separate messages at
    different rates (as a real robot's tf publishers send them)."""

    path = "arm.bag"

    def transforms(self):
        from hrcdata.recording.streams import TimedTransforms
        from hrcdata.types import Transform

        for k in range(10):  # base -> link1 at 10 Hz, link1 -> hand at 2 Hz
            yield TimedTransforms(k * 100, (Transform("base", "link1", _shift(0.1 * k)),))
            if k % 5 == 0:
                yield TimedTransforms(k * 100 + 50, (Transform("link1", "hand", _shift(1.0 + k)),))


def test_tf_edges_are_each_the_latest_at_the_stamp():
    from hrcdata.recording.tf_timeline import TfTimeline

    tf = TfTimeline.read(_TfOnly())
    assert tf.root() == "base"
    # At 720 ns: link1 as of 700 ns (x 0.7), hand as of 550 ns (x 1 + 5).
    assert tf.lookup("base", "hand", 720)[0, 3] == pytest.approx(0.7 + 6.0)
    assert tf.lookup("base", "hand", 0)[0, 3] == pytest.approx(1.0)  # before the hand's first: its first
    with pytest.raises(BadInputError, match="no transform from 'wrist'"):
        tf.lookup("base", "wrist", 0)


def test_a_wrist_camera_moves_with_the_gripper(recording, detector, truth, tmp_path):
    # cam_robot declared on the wrist, with T_gripper_camera chosen so that at one
    # frame it sits where it truly is: there the points agree with the fixed camera's,
    # elsewhere they follow the hand's /tf (a wrist turn swings a point 2 m away).
    from hrcdata.recording.tf_timeline import TfTimeline

    by_stamp, T_base_world = truth
    t0 = min(by_stamp)
    T_base_camera = T_base_world @ np.asarray(by_stamp[t0]["cameras"]["cam_robot"]["T_world_camera"])
    with Recording(recording) as rec:
        k = rec.intrinsics["cam_robot"]
        timeline = TfTimeline.read(rec)
    fixed = write_calibration(tmp_path / "fixed.yaml", Calibration(BASE, {"cam_robot": CameraCalibration(
        "eye-to-hand", T_base_camera, "test", intrinsics=k)}))
    b = perceive_recording(recording, detector, calibration=fixed, cameras=["cam_robot"])
    at = int(np.median(b["stamp_ns"]))
    at = int(b["stamp_ns"].iloc[np.argmin(np.abs(b["stamp_ns"].to_numpy() - at))])
    T_base_hand = timeline.lookup(BASE, "panda_hand", at)
    wrist = write_calibration(tmp_path / "wrist.yaml", Calibration(BASE, {"cam_robot": CameraCalibration(
        "eye-in-hand", np.linalg.inv(T_base_hand) @ T_base_camera, "test", intrinsics=k, gripper_frame="panda_hand")}))
    a = perceive_recording(recording, detector, calibration=wrist, cameras=["cam_robot"])
    both = a.merge(b, on=["stamp_ns", "track_id"], suffixes=("", "_fixed")).dropna(subset=["x", "x_fixed"])
    d = np.linalg.norm(both[["x", "y", "z"]].to_numpy() - both[["x_fixed", "y_fixed", "z_fixed"]].to_numpy(), axis=1)
    there = (both["stamp_ns"] == at).to_numpy()
    assert there.any() and d[there].max() < 1e-6
    assert d.max() > 0.05


def test_scene_frames_carry_the_robots_gripper_from_the_joints_extract_names(recording, detector, tmp_path, capsys):
    """The robot's gripper in every scene frame from /joint_states (the Panda's finger
    joints by default); `none`, or joints the recording lacks, give no gripper; a
    malformed --gripper-joints is refused in one line."""
    from hrcdata.cli import main
    from hrcdata.perception.proprioception import robot_gripping

    perception = make_perception(detector=detector)
    with Recording(recording) as rec:
        frames = perception.scene_frames(rec, resolve_rig(rec).spec)
        expected = robot_gripping(rec, [f.stamp_ns for f in frames])
        none = perception.scene_frames(rec, resolve_rig(rec, RigChoice(gripper_joints="none")).spec)
        other = perception.scene_frames(rec, resolve_rig(rec, RigChoice(gripper_joints="left_finger, right_finger")).spec)
    assert (expected >= 0).all()
    assert [f.gripping["robot"] for f in frames] == [bool(g) for g in expected]
    assert all(f.gripping == {} for f in none + other)
    capsys.readouterr()
    assert main(["extract", str(recording), "--gripper-joints", " , ", "--quiet", "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gripper joints must be names" in err[0] and not (tmp_path / "g").exists()
