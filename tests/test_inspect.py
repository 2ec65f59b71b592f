"""`hrcdata inspect`: the .rrd it writes, read back with the rerun SDK (rerun.chunk's
RrdReader), against the recording, the tracks and the dataset it was made from."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hrcdata.cli import main
from hrcdata.frames import TF, WORLD_FRAME
from hrcdata.geometry import invert_transform, transform_points
from hrcdata.recording import Recording
from hrcdata.recording.streams import transform_between
from inspection_inputs import BASE_FRAME, dataset_from_truth, tracks_from_truth, truth_by_stamp

CAMERA = "cam_robot"


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("inspect") / "recordings"
    assert main(["record", "sorting", "--width", "32", "--height", "24", "--seconds", "0.5", "--out", str(out),
                 "--jobs", "1", "--quiet"]) == 0
    return out / "sorting_0_000.mcap"


@pytest.fixture(scope="module")
def frames(episode):
    with Recording(episode) as rec:
        return list(rec.frames())


class Rrd:
    """An .rrd read back: entity -> component -> [(stamp or None, value)], timelines."""

    def __init__(self, path: Path):
        from rerun.chunk import RrdReader

        reader = RrdReader(path)
        self.blueprints = reader.blueprints()
        self.rows: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        self.timelines: set[str] = set()
        for chunk in reader.stream():
            batch = chunk.to_record_batch()
            self.timelines |= set(chunk.timeline_names)
            index = chunk.timeline_names[0] if chunk.timeline_names else None
            times = batch.column(index).to_pylist() if index else [None] * batch.num_rows
            for name in batch.schema.names:
                if ":" not in name:
                    continue
                for time, value in zip(times, batch.column(name).to_pylist()):
                    if value is not None:
                        self.rows[chunk.entity_path][name].append((time, value))

    def values(self, entity: str, component: str) -> list:
        return [v for _, v in sorted(self.rows[entity][component], key=lambda tv: (tv[0] is not None, tv[0]))]

    def stamps(self, entity: str, component: str) -> list[int]:
        return sorted(int(t.value) for t, _ in self.rows[entity][component])


def _inspect(*args) -> int:
    return main(["inspect", *map(str, args), "--quiet"])


@pytest.fixture(scope="module")
def full(episode, tmp_path_factory):
    """One inspection of everything: the recording, tracks of CAMERA, a dataset."""
    where = tmp_path_factory.mktemp("full")
    tracks = tracks_from_truth(episode, CAMERA, where / "tracks.parquet")
    dataset = dataset_from_truth(episode, where / "ds")
    out = where / "view.rrd"
    assert _inspect(episode, "--tracks", where / "tracks.parquet", "--dataset", where / "ds", "--save", out) == 0
    return Rrd(out), tracks, dataset


def test_every_camera_frame_is_logged_once_on_the_recording_stamps(full, frames):
    rrd, _, _ = full
    assert rrd.timelines == {"stamp"}  # one timeline: no log_time, no log_tick
    assert len(rrd.blueprints) == 1
    for camera in frames[0].frames:
        image = f"/base/cameras/{camera}/image"
        want = [f[camera].stamp_ns for f in frames]
        assert rrd.stamps(image, "EncodedImage:blob") == want
        assert rrd.stamps(f"{image}/depth", "DepthImage:buffer") == want
        assert len(rrd.rows[image]["Pinhole:image_from_camera"]) == 1
        K = frames[0][camera].intrinsics
        assert np.allclose(np.array(rrd.values(image, "Pinhole:image_from_camera")[0]).reshape(3, 3).T, K.K)
        assert rrd.values(image, "Pinhole:resolution")[0] == [[K.width, K.height]]


def test_depth_is_the_recordings_metres_with_nan_for_none(full, frames):
    rrd, _, _ = full
    depth = rrd.values(f"/base/cameras/{CAMERA}/image/depth", "DepthImage:buffer")[2]
    assert rrd.values(f"/base/cameras/{CAMERA}/image/depth", "DepthImage:meter")[2] == [1.0]
    logged = np.frombuffer(bytes(depth[0]), dtype=np.float32).reshape(frames[2][CAMERA].depth_m.shape)
    np.testing.assert_array_equal(logged, frames[2][CAMERA].depth_m)


def test_camera_poses_come_from_tf_static_in_the_base_frame(full, episode):
    rrd, _, _ = full
    with Recording(episode) as rec:
        static = rec.static_transforms()
    for camera in ("cam_robot", "cam_human", "cam_overhead"):
        entity = f"/base/cameras/{camera}"
        T = transform_between(static, BASE_FRAME, f"{camera}_color_optical_frame")
        assert rrd.rows[entity]["Transform3D:translation"][0][0] is None  # static
        assert np.allclose(rrd.values(entity, "Transform3D:translation")[0], [T[:3, 3]], atol=1e-6)
        assert np.allclose(np.array(rrd.values(entity, "Transform3D:mat3x3")[0]).reshape(3, 3).T, T[:3, :3], atol=1e-6)


def test_point_clouds_lie_at_the_depth_of_their_pixels(full, frames, episode):
    rrd, _, _ = full
    with Recording(episode) as rec:
        T_base_camera = transform_between(rec.static_transforms(), BASE_FRAME, f"{CAMERA}_color_optical_frame")
    clouds = rrd.values(f"/base/clouds/{CAMERA}", "Points3D:positions")
    assert len(clouds) == len(frames)
    frame = frames[0][CAMERA]
    points = transform_points(invert_transform(T_base_camera), np.array(clouds[0]))
    # 32x24 pixels are fewer than --cloud-points: every pixel with depth is a point.
    assert len(points) == int(np.isfinite(frame.depth_m).sum())
    uv = np.rint(frame.intrinsics.project(points)).astype(int)
    np.testing.assert_allclose(points[:, 2], frame.depth_m[uv[:, 1], uv[:, 0]], atol=1e-5)


def test_every_track_row_is_one_box_at_its_frame_with_its_class(full):
    rrd, tracks, _ = full
    entity = f"/base/cameras/{CAMERA}/image/tracks"
    per_frame = rrd.rows[entity]["Boxes2D:half_sizes"]
    assert sum(len(v) for _, v in per_frame) == len(tracks)
    counts = tracks.groupby("stamp_ns").size()
    assert {int(t.value): len(v) for t, v in per_frame if v} == counts.to_dict()
    first = tracks[tracks["stamp_ns"] == tracks["stamp_ns"].min()]
    (_, centres), = [(t, v) for t, v in rrd.rows[entity]["Boxes2D:centers"] if int(t.value) == first["stamp_ns"].iloc[0]]
    np.testing.assert_allclose(centres, np.column_stack([(first.u0 + first.u1) / 2, (first.v0 + first.v1) / 2]), atol=1e-4)
    (_, labels), = [(t, v) for t, v in rrd.rows[entity]["Boxes2D:labels"] if int(t.value) == first["stamp_ns"].iloc[0]]
    assert labels == [f"#{t} {label}" for t, label in zip(first.track_id, first.label)]
    context = rrd.values("/", "AnnotationContext:context")[-1][0]
    names = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    (_, ids), = [(t, v) for t, v in rrd.rows[entity]["Boxes2D:class_ids"] if int(t.value) == first["stamp_ns"].iloc[0]]
    assert [names[i] for i in ids] == list(first.label)
    located = rrd.rows[f"/base/tracks/{CAMERA}"]["Points3D:positions"]
    assert sum(len(v) for _, v in located) == len(tracks)


def test_ground_truth_onions_and_robot_links_are_in_the_base_frame(full, episode, frames):
    rrd, _, _ = full
    truth = truth_by_stamp(episode)
    with Recording(episode) as rec:
        T_base_world = transform_between(rec.static_transforms(), BASE_FRAME, WORLD_FRAME)
        first_tf = next(rec.transforms())
    stamp = frames[0].stamp_ns
    onions = [v for t, v in rrd.rows["/base/groundtruth/onions"]["Points3D:positions"] if int(t.value) == stamp][0]
    want = transform_points(T_base_world, np.array([o["position"] for o in truth[stamp]["objects"]]))
    np.testing.assert_allclose(onions, want, atol=1e-5)
    links = [v for t, v in rrd.rows["/base/robot/links"]["Points3D:positions"] if int(t.value) == stamp][0]
    np.testing.assert_allclose(links, [t.matrix[:3, 3] for t in first_tf.transforms], atol=1e-5)
    assert len(rrd.rows["/base/robot/links"]["Points3D:positions"]) == len(frames)


def test_each_labelled_step_is_one_text_line_with_its_verdict(full, episode):
    rrd, _, dataset = full
    steps = dataset.steps
    truth_agents = {stamp: gt["agents"] for stamp, gt in truth_by_stamp(episode).items()}
    for agent in ("robot", "human"):
        mine = steps[steps["agent"] == agent]
        levels = [lv[0] for lv in rrd.values(f"/agents/{agent}/labels", "TextLog:level")]
        assert len(levels) == len(mine)
        wrong = (~mine["occluded"]) & (mine["obs_state"] != mine["gt_state"])
        assert levels.count("WARN") == int(mine["occluded"].sum())
        assert levels.count("ERROR") == int(wrong.sum())
        agree = rrd.rows[f"/agents/{agent}/agree/prediction"]["Scalars:scalars"]
        assert len(agree) == int((~mine["occluded"]).sum())
        assert sum(v[0] == 0.0 for _, v in agree) == int(wrong.sum())
        assert rrd.stamps(f"/agents/{agent}/labels", "TextLog:text") == sorted(mine["stamp_ns"])
        decisions = {entry[agent]["decision_id"] for entry in truth_agents.values()}
        texts = rrd.values(f"/agents/{agent}/truth", "TextLog:text")
        assert len(texts) == len(decisions) and texts[0][0].startswith("true (")


def test_every_and_max_frames_thin_the_frames_and_the_steps(episode, frames, tmp_path):
    tracks_from_truth(episode, CAMERA, tmp_path / "tracks.parquet")
    dataset = dataset_from_truth(episode, tmp_path / "ds")
    out = tmp_path / "thin.rrd"
    assert _inspect(episode, "--tracks", tmp_path, tmp_path / "ds", "--every", "2", "--max-frames", "2",
                    "--save", out) == 0  # a folder holding tracks.parquet stands for it
    rrd = Rrd(out)
    want = [frames[0].stamp_ns, frames[2].stamp_ns]
    assert rrd.stamps(f"/base/cameras/{CAMERA}/image", "EncodedImage:blob") == want
    assert rrd.stamps(f"/base/cameras/{CAMERA}/image/tracks", "Boxes2D:half_sizes") == want
    robot = dataset.steps[dataset.steps["agent"] == "robot"]
    assert len(rrd.rows["/agents/robot/labels"]["TextLog:text"]) == int((robot["stamp_ns"] <= want[-1]).sum())


def test_a_dataset_without_recording_goes_on_a_step_sequence(episode, tmp_path):
    dataset = dataset_from_truth(episode, tmp_path / "ds", sampled=True)
    out = tmp_path / "steps.rrd"
    assert _inspect(tmp_path / "ds", "--save", out) == 0
    rrd = Rrd(out)
    assert rrd.timelines == {"step"}
    for agent in ("robot", "human"):
        assert [t for t, _ in rrd.rows[f"/agents/{agent}/labels"]["TextLog:text"]] == list(range(len(dataset.steps) // 2))


def test_the_episode_recorded_is_found_by_its_ground_truth(episode, tmp_path):
    dataset_from_truth(episode, tmp_path / "a", episode=0)
    other = dataset_from_truth(episode, tmp_path / "b", episode=1).steps.copy()
    other["gt_state"] = (other["gt_state"] + 1) % 96  # another recording's truth, the same stamps
    other["obs_state"] = np.where(other["occluded"], -1, other["gt_state"].astype("int64"))
    two = pd.concat([pd.read_parquet(tmp_path / "a" / "steps.parquet"), other], ignore_index=True)
    two.to_parquet(tmp_path / "a" / "steps.parquet", index=False)
    assert _inspect(episode, tmp_path / "a", "--save", tmp_path / "found.rrd") == 0
    texts = Rrd(tmp_path / "found.rrd").values("/agents/human/labels", "TextLog:text")
    assert texts and all(t[0].startswith("episode 0 ") for t in texts)
    other["gt_state"] = two[two["episode"] == 0]["gt_state"].to_numpy()
    pd.concat([two[two["episode"] == 0], other], ignore_index=True).to_parquet(tmp_path / "a" / "steps.parquet", index=False)
    assert _inspect(episode, tmp_path / "a", "--save", tmp_path / "twin.rrd") == 2
    assert _inspect(episode, tmp_path / "a", "--episode", "1", "--save", tmp_path / "twin.rrd") == 0


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


def _tracks_variant(episode, path: Path, change) -> Path:
    rows = tracks_from_truth(episode, CAMERA, path)
    change(rows)
    rows.to_parquet(path, index=False)
    return path


@pytest.mark.parametrize("change, says", [
    (lambda r: r.__setitem__("camera", "cam_human"), "another camera"),
    (lambda r: r.__setitem__("camera", "cam_side"), "is not in the recording"),
    (lambda r: r.__setitem__("stamp_ns", r["stamp_ns"] + 100_000_000_000), "lie outside the recording's"),
    (lambda r: r.__setitem__("stamp_ns", r["stamp_ns"] + 1), "at no frame of their camera"),
    (lambda r: r.__setitem__("frame", "tool0"), "its points are in frame 'tool0', which is not in"),
    (lambda r: r.pop("score"), "lacks the columns ['score']"),
])
def test_tracks_of_another_recording_or_camera_are_refused(episode, tmp_path, capsys, change, says):
    tracks = _tracks_variant(episode, tmp_path / "tracks.parquet", change)
    out = tmp_path / "view.rrd"
    assert _inspect(episode, "--tracks", tracks, "--save", out) == 2
    assert says in _one_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tracks.parquet"]  # nothing half-written


def test_a_dataset_from_another_time_is_refused(episode, tmp_path, capsys):
    dataset_from_truth(episode, tmp_path / "ds", stamp_shift_ns=3_600_000_000_000)
    assert _inspect(episode, tmp_path / "ds", "--save", tmp_path / "v.rrd") == 2
    assert "is the dataset from another recording?" in _one_error(capsys)


def test_input_that_is_neither_and_missing_destination_are_one_line(episode, tmp_path, capsys):
    junk = tmp_path / "notes.txt"
    junk.write_text("not a recording\n")
    assert _inspect(junk, "--save", tmp_path / "v.rrd") == 2
    assert "inspect takes a recording, a trajectory dataset folder" in _one_error(capsys)
    assert _inspect(episode) == 2
    assert "--save FILE.rrd writes a file, --spawn opens a viewer" in _one_error(capsys)
    assert _inspect(tmp_path / "tracks.parquet", "--save", tmp_path / "v.rrd") == 2
    assert "no such file" in _one_error(capsys)
    assert _inspect(episode, "--save", tmp_path / "v.png") == 2
    assert "end in .rrd" in _one_error(capsys)
    assert _inspect(episode, "--episode", "0", "--save", tmp_path / "v.rrd") == 2
    assert "pass the dataset too" in _one_error(capsys)
    assert not (tmp_path / "v.rrd").exists()


def test_save_follows_the_out_rule(episode, tmp_path, capsys):
    out = tmp_path / "v.rrd"
    out.write_bytes(b"precious")
    assert _inspect(episode, "--max-frames", "1", "--save", out) == 2
    assert "already exists; pass --overwrite" in _one_error(capsys)
    assert out.read_bytes() == b"precious"
    assert _inspect(episode, "--max-frames", "1", "--save", out, "--overwrite") == 0
    assert Rrd(out).stamps(f"/base/cameras/{CAMERA}/image", "EncodedImage:blob")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.rrd"]
    assert _inspect(episode, "--save", episode.with_suffix(".rrd"), "--max-frames", "1") == 0  # beside its input: fine


def test_raw_colour_keeps_the_pixels(episode, frames, tmp_path):
    out = tmp_path / "raw.rrd"
    assert _inspect(episode, "--jpeg-quality", "0", "--cloud-points", "0", "--max-frames", "1", "--save", out) == 0
    rrd = Rrd(out)
    pixels = rrd.values(f"/base/cameras/{CAMERA}/image", "Image:buffer")[0][0]
    np.testing.assert_array_equal(np.frombuffer(bytes(pixels), np.uint8).reshape(24, 32, 3), frames[0][CAMERA].color)
    assert not rrd.rows[f"/base/clouds/{CAMERA}"]


def test_a_realsense_rosbag2_folder_without_tf_is_drawn_in_its_static_tree(tmp_path):
    from test_recording_realsense import COLOR_OPTICAL, FRAMES, write_unaligned_ros2_bag

    write_unaligned_ros2_bag(tmp_path / "bag")
    out = tmp_path / "bag.rrd"
    assert _inspect(tmp_path / "bag", "--save", out) == 0
    rrd = Rrd(out)
    camera = "/base/cameras/camera\\/camera"  # the camera "camera/camera", one path part
    assert len(rrd.rows[f"{camera}/image"]["EncodedImage:blob"]) == FRAMES
    with Recording(tmp_path / "bag") as rec:
        T = transform_between(rec.static_transforms(), "camera_link", COLOR_OPTICAL)
    assert np.allclose(rrd.values(camera, "Transform3D:translation")[0], [T[:3, 3]])
    assert len(rrd.rows["/base/clouds/camera\\/camera"]["Points3D:positions"]) == FRAMES
    assert not rrd.rows["/base/robot/links"]


def test_spawn_without_a_display_says_so(episode, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert _inspect(episode, "--spawn") == 2
    assert "needs a display" in _one_error(capsys)


def test_cameras_the_tf_tree_does_not_reach_are_shown_without_a_pose(tmp_path, capsys):
    from hrcdata.recording import write_episode
    from test_recording_support import CAMERAS, synthetic_ticks

    write_episode(tmp_path / "loose.mcap", synthetic_ticks(3))  # /tf base_link -> tool0, no /tf_static
    out = tmp_path / "loose.rrd"
    assert main(["inspect", str(tmp_path / "loose.mcap"), "--save", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("is not joined to the base frame 'base_link'") == len(CAMERAS), err
    rrd = Rrd(out)
    for camera in CAMERAS:
        assert len(rrd.rows[f"/base/cameras/{camera}/image"]["EncodedImage:blob"]) == 3
        assert not rrd.rows[f"/base/cameras/{camera}"] and not rrd.rows[f"/base/clouds/{camera}"]
    assert len(rrd.rows["/base/robot/links"]["Points3D:positions"]) == 3


def test_a_batch_tracks_file_gives_each_recording_its_own_rows(episode, tmp_path, capsys):
    """`hrcdata perceive A B --out DIR` writes one file with a `recording` column; the
    recording inspected keeps its rows only (the other's share stamps and track ids)."""
    ours = tracks_from_truth(episode, CAMERA, tmp_path / "one.parquet")
    other = ours.assign(u0=ours.u0 + 1.0)
    batch = pd.concat([ours.assign(recording=str(episode)), other.assign(recording="elsewhere/other.mcap")])
    batch.to_parquet(tmp_path / "tracks.parquet", index=False)
    out = tmp_path / "view.rrd"
    assert _inspect(episode, "--tracks", tmp_path / "tracks.parquet", "--save", out) == 0
    per_frame = Rrd(out).rows[f"/base/cameras/{CAMERA}/image/tracks"]["Boxes2D:half_sizes"]
    assert sum(len(v) for _, v in per_frame) == len(ours)
    batch.assign(recording=["x/a.mcap"] * len(ours) + ["x/b.mcap"] * len(other)).to_parquet(tmp_path / "ab.parquet")
    assert _inspect(episode, "--tracks", tmp_path / "ab.parquet", "--save", tmp_path / "no.rrd") == 2
    assert "holds the tracks of 2 recordings (a.mcap, b.mcap), none of them" in _one_error(capsys)
