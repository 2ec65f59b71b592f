"""The sorting cell's camera rig: mount errors, lenses, sensor models and per-camera truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hrcdata.geometry import invert_transform, quat_to_matrix
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.sim.color import ColorSensorModel
from hrcdata.sim.depth import DepthSensorModel
from hrcdata.sim.lens import project_points
from hrcdata.sim.rig import BLEMISH_VISIBLE_MIN_PX

TINY = dict(width=16, height=12)
COLOR_OFF = ColorSensorModel(read_noise_dn=0.0, shot_noise_dn=0.0, blur_sigma_px=0.0, exposure_time_s=0.0,
                             exposure_response_s=0.0, vignetting=0.0)
DEPTH_OFF = DepthSensorModel(noise_at_1m_m=0.0, occlusion_shadows=False, flying_pixel_probability=0.0,
                             edge_hole_probability=0.0, range_falloff_start_m=7.0, max_range_m=7.0, min_range_m=0.05,
                             surface_dropout=0.0, speckle_hole_fraction=0.0)
SENSORS_OFF = dict(color=COLOR_OFF, depth=DEPTH_OFF, lens_distortion=0.0)


def _published(cell) -> dict[str, np.ndarray]:
    return {t.child: t.matrix for t in cell.static_transforms() if t.child.endswith("_optical_frame")}


def test_mount_error_moves_tf_static_not_the_truth_and_belongs_to_the_rig():
    def rig(seed, **kw):
        with SortingCell(SortingCellConfig(**TINY, **kw), seed=seed) as cell:
            truth = {f"{n}_color_optical_frame": c.T_world_camera.copy() for n, c in cell.cameras.items()}
            lenses = {n: c.intrinsics.distortion for n, c in cell.cameras.items()}
            recorded = next(cell.run(0.1)).groundtruth["cameras"]
            return _published(cell), truth, lenses, recorded

    a_pub, a_true, a_lens, a_gt = rig(0)
    b_pub, b_true, b_lens, _ = rig(5)                      # another episode of the same rig
    c_pub, c_true, c_lens, _ = rig(0, rig_seed=1)          # another rig
    d_pub, d_true, _, _ = rig(0, mount_error_m=0.0, mount_error_deg=0.0)
    for frame in a_pub:
        assert np.array_equal(a_pub[frame], b_pub[frame])  # the same error in every episode of a rig
        assert np.array_equal(a_true[frame], b_true[frame]) and np.array_equal(a_true[frame], c_true[frame])
        assert not np.allclose(a_pub[frame], c_pub[frame])
        error = invert_transform(a_true[frame]) @ a_pub[frame]
        assert np.linalg.norm(error[:3, 3]) == pytest.approx(0.004, abs=1e-9)
        angle = np.degrees(np.arccos(np.clip((np.trace(error[:3, :3]) - 1) / 2, -1, 1)))
        assert angle == pytest.approx(1.0, abs=1e-3)  # the view matrix is float32
        assert np.allclose(d_pub[frame], d_true[frame])
        name = frame[: -len("_color_optical_frame")]
        assert np.allclose(a_gt[name]["T_world_camera"], a_true[frame])  # /groundtruth/cameras keeps the truth
        assert np.allclose(a_gt[name]["T_world_camera_published"], a_pub[frame])
    assert a_lens == b_lens and a_lens != c_lens


def _snapshot(cell):
    """Render the current tick and, of the same scene, a bare segmentation per camera."""
    cell._decide()
    tick = cell._record()
    pb = cell.pb
    segs = {}
    for name, cam in cell.cameras.items():
        seg = pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix,
                                renderer=pb.ER_TINY_RENDERER, flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX)[4]
        segs[name] = np.asarray(seg).reshape(cam.height, cam.width)
    return tick, segs


def _box(mask):
    v, u = np.nonzero(mask)
    return [int(u.min()), int(v.min()), int(u.max()), int(v.max())] if len(u) else None


def test_per_camera_truth_counts_what_the_segmentation_shows():
    """Without lens distortion the published image is the render: the truth's pixel
    counts and boxes of every onion, blemish, agent part and the passer-by equal a plain
    count over PyBullet's segmentation of the same scene."""
    cfg = SortingCellConfig(width=96, height=72, **SENSORS_OFF)
    with SortingCell(cfg, seed=3) as cell:
        for _ in cell.run_task(6.5):  # hands at work, the guaranteed passer-by on its way
            pass
        tick, segs = _snapshot(cell)
        uid_of = {o.id: o for o in cell.onions}
        arm, human = cell.robot.body, cell.human.body
        walker = set(cell.passerby.uids)
    checked = 0
    for name, seg in segs.items():
        truth = tick.groundtruth["cameras"][name]
        obj, link = seg & 0xFFFFFF, (seg >> 24) - 1
        obj[seg < 0] = -1
        for o in truth["objects"]:
            onion = uid_of[o["id"]]
            skin, blemish = (obj == onion.uid) & (link == -1), (obj == onion.uid) & (link == 0)
            assert o["pixels"] == skin.sum() and o["box"] == _box(skin) and o["visible"] == bool(skin.any())
            assert o["blemish_pixels"] == blemish.sum()
            assert o["blemish_visible"] == (blemish.sum() >= BLEMISH_VISIBLE_MIN_PX)
            checked += o["visible"]
        bodies = truth["bodies"]
        gripper = (obj == arm.uid) & np.isin(link, (8, 9, 10, 11))
        glove = obj == human.glove
        groups = {"gripper": gripper, "robot": obj == arm.uid, "glove": glove,
                  "human": np.isin(obj, human.body_ids), "passerby": np.isin(obj, list(walker))}
        for group, mask in groups.items():
            assert bodies[group]["pixels"] == mask.sum() and bodies[group]["box"] == _box(mask), (name, group)
        assert truth["passerby_pixel_fraction"] == pytest.approx(groups["passerby"].mean())
    assert checked >= 10


def test_boxes_are_in_the_distorted_image():
    """An unoccluded onion's truth box is where projecting its mesh through the
    published K and D puts it (to a pixel); a pinhole projection misses by more."""
    cfg = SortingCellConfig(width=320, height=240, color=COLOR_OFF, depth=DEPTH_OFF, lens_distortion=2.5)
    errors, pinhole_errors = [], []
    with SortingCell(cfg, seed=1) as cell:
        for _ in cell.run_task(1.0):
            pass
        tick, _ = _snapshot(cell)
        onions = {o.id: o for o in cell.onions}
        for name, cam in cell.cameras.items():
            T = invert_transform(cam.T_world_camera)
            for o in tick.groundtruth["cameras"][name]["objects"]:
                onion = onions[o["id"]]
                world = onion.shape.vertices @ quat_to_matrix(onion.orientation).T + onion.position
                p = world @ T[:3, :3].T + T[:3, 3]
                uv = project_points(p, cam.intrinsics.K, cam.intrinsics.distortion)
                hull = cv2.convexHull(np.round(uv * 8).astype(np.int32))
                area = cv2.contourArea(hull) / 64.0
                inside = uv.min() >= 2 and uv[:, 0].max() < cam.width - 2 and uv[:, 1].max() < cam.height - 2
                if not o["visible"] or o["pixels"] < 0.9 * area or area < 30 or not inside:
                    continue  # occluded or cut by the image border
                pinhole = project_points(p, cam.intrinsics.K, np.zeros(5))  # CameraIntrinsics.project applies D
                for projected, out in ((uv, errors), (pinhole, pinhole_errors)):
                    box = [projected[:, 0].min(), projected[:, 1].min(), projected[:, 0].max(), projected[:, 1].max()]
                    out.append(np.abs(np.subtract(box, o["box"])).max())
    assert len(errors) >= 10
    # Pixel boxes against continuous extents: within a pixel (quantisation), plus half a
    # pixel for the nearest-pixel warp and a little for the rasteriser's edge rules.
    assert np.median(errors) <= 1.0 and max(errors) <= 2.0
    assert max(pinhole_errors) > 3.0 and np.median(pinhole_errors) > np.median(errors)


def _put_onion_in_front_of(cell, onion, camera: str, blemish_towards: bool):
    """Place `onion` 0.8 m in front of the camera, its blemish facing it or away."""
    from scipy.spatial.transform import Rotation

    cam = cell.cameras[camera]
    eye = cam.T_world_camera[:3, 3]
    forward = cam.T_world_camera[:3, 2]
    onion.position = eye + 0.8 * forward
    to_camera = -forward if blemish_towards else forward
    rotation, _ = Rotation.align_vectors([to_camera], [onion.shape.blemish_direction])
    onion.orientation = rotation.as_quat()
    onion.status = "held_by_human"  # out of the belt's way for this frame
    cell._apply_onion(onion)


def test_blemish_visible_only_when_it_faces_the_camera_and_keeps_its_depth():
    cfg = SortingCellConfig(width=160, height=120, passerby_crossings_per_episode=0, passerby_rate_per_min=0.0)
    with SortingCell(cfg, seed=2) as cell:
        onion = next(o for o in cell.onions if o.shape.blemished)
        results = {}
        for towards in (True, False):
            _put_onion_in_front_of(cell, onion, "cam_robot", towards)
            tick, segs = _snapshot(cell)
            results[towards] = next(o for o in tick.groundtruth["cameras"]["cam_robot"]["objects"] if o["id"] == onion.id)
            if towards:
                seg = segs["cam_robot"]
                depth = tick.cameras["cam_robot"].depth_mm
                obj, link = seg & 0xFFFFFF, seg >> 24
                # The depth image is distorted, the segmentation a pinhole render: warp the masks.
                blemish = _warped(cell, "cam_robot", (obj == onion.uid) & (link == 1))
                skin = _warped(cell, "cam_robot", (obj == onion.uid) & (link == 0))
    assert results[True]["blemish_visible"] and results[True]["blemish_pixels"] >= 30
    assert not results[False]["blemish_visible"] and results[False]["blemish_pixels"] == 0
    assert results[True]["visible"] and results[False]["visible"]
    # Depth on the dark blemish is there as often as on the skin (no colour-tied holes).
    valid_blemish, valid_skin = (depth[blemish] > 0).mean(), (depth[skin] > 0).mean()
    assert blemish.sum() >= 10 and valid_blemish > 0.9 and valid_blemish > valid_skin - 0.1


def _warped(cell, camera, mask):
    """A render-geometry mask in the published (distorted) image, eroded a pixel."""
    out = cell.rig.warps[camera].nearest(mask.astype(np.uint8))
    return cv2.erode(out, np.ones((3, 3), np.uint8)) > 0


def test_sensor_models_are_seeded_and_switch_off():
    def frames(seed, **kw):
        with SortingCell(SortingCellConfig(**TINY, **kw), seed=seed) as cell:
            ticks = list(cell.run(0.5))
            reference = cell.render_reference()
            return ticks, reference, cell

    a, _, _ = frames(4)
    b, _, _ = frames(4)
    c, _, _ = frames(5)
    for ta, tb in zip(a, b):
        for name in ta.cameras:
            assert ta.cameras[name].color.tobytes() == tb.cameras[name].color.tobytes()
            assert ta.cameras[name].depth_mm.tobytes() == tb.cameras[name].depth_mm.tobytes()
    assert a[0].cameras["cam_overhead"].color.tobytes() != c[0].cameras["cam_overhead"].color.tobytes()
    # Everything off: the published colour is the bare render (the reference renders the last
    # tick's scene after it advanced, so compare a fresh render of a static cell).
    cfg = SortingCellConfig(**TINY, **SENSORS_OFF, lighting_variation=0.0)
    with SortingCell(cfg, seed=4) as cell:
        cell._decide()
        tick = cell._record()
        reference = cell.render_reference()
        for name, cam in cell.cameras.items():
            h, w = cam.height, cam.width
            rgb = np.asarray(reference[name][2], np.uint8).reshape(h, w, 4)[..., :3]
            assert np.array_equal(tick.cameras[name].color, rgb)
            buffer = np.asarray(reference[name][3], np.float32).reshape(h, w)
            near, far = np.float32(cam.spec.near), np.float32(cam.spec.far)
            z = (far * near) / (far - (far - near) * buffer)
            expected = np.where(z <= DEPTH_OFF.max_range_m, np.rint(z * 1000), 0)
            assert np.abs(tick.cameras[name].depth_mm.astype(float) - expected).max() <= 1


def test_the_room_is_closed():
    """Every pixel of every camera shows a surface (walls, floor, ceiling), none the void."""
    with SortingCell(SortingCellConfig(width=64, height=48), seed=0) as cell:
        for name, image in cell.render_reference().items():
            seg = np.asarray(image[4])
            assert (seg >= 0).all(), name
