"""Cameras with lens distortion: what camera_info's K and D say is what the pixels do,
and the lighting schedule."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hrcdata.geometry import invert_transform
from hrcdata.sim.camera import CameraSpec, make_camera_model
from hrcdata.sim.lens import DistortionWarp, draw_distortion, project_points, render_focal_scale, undistorted_normalised
from hrcdata.sim.lighting import NEUTRAL_LIGHTING, LightingSchedule

D = (-0.07, 0.03, 6e-4, -4e-4, 0.0)


@pytest.fixture()
def pb():
    from hrcdata.sim.bullet import connect_direct

    client = connect_direct()
    yield client
    client.disconnect()


def test_project_points_is_opencvs_model():
    rng = np.random.default_rng(0)
    p = np.c_[rng.uniform(-0.6, 0.6, (50, 2)), rng.uniform(0.8, 3.0, 50)]
    K = np.array([[600.0, 0, 320], [0, 600, 239], [0, 0, 1]])
    ours = project_points(p, K, D)
    theirs = cv2.projectPoints(p, np.zeros(3), np.zeros(3), K, np.array(D))[0].reshape(-1, 2)
    assert np.abs(ours - theirs).max() < 1e-9
    x = undistorted_normalised(ours, K, D)
    assert np.abs(x - p[:, :2] / p[:, 2:]).max() < 1e-9


def test_the_render_holds_the_source_of_every_distorted_pixel():
    K = np.array([[520.0, 0, 320], [0, 520, 239], [0, 0, 1]])
    s = render_focal_scale(K, D, 640, 480)
    assert 0.9 < s < 1.0  # barrel distortion: the render is a little wider
    render_K = K.copy()
    render_K[:2, :2] *= s
    warp = DistortionWarp(K, D, render_K, 640, 480)
    uu, vv = np.meshgrid(np.arange(640.0), np.arange(480.0))
    src = undistorted_normalised(np.c_[uu.ravel(), vv.ravel()], K, D) * [render_K[0, 0], render_K[1, 1]] + [320, 239]
    assert src[:, 0].min() >= 0 and src[:, 0].max() <= 639 and src[:, 1].min() >= 0 and src[:, 1].max() <= 479
    assert not warp.identity and DistortionWarp(K, (0.0,) * 5, K, 640, 480).identity


def test_draw_distortion_is_small_seeded_and_off_at_zero():
    a, b = draw_distortion(np.random.default_rng(1), 1.0), draw_distortion(np.random.default_rng(1), 1.0)
    assert a == b and -0.08 <= a[0] <= -0.02 and abs(a[2]) <= 1e-3
    assert draw_distortion(np.random.default_rng(1), 0.0) == (0.0,) * 5


def _spheres(pb, points, radius=0.03):
    vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 1, 1, 1])
    return [pb.createMultiBody(0, -1, vis, list(map(float, p))) for p in points]


def _render(pb, cam):
    _, _, rgba, depth, seg = pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix,
                                               renderer=pb.ER_TINY_RENDERER, **NEUTRAL_LIGHTING.kwargs())
    near, far = cam.spec.near, cam.spec.far
    z = far * near / (far - (far - near) * np.asarray(depth, np.float32).reshape(cam.height, cam.width))
    return np.asarray(seg).reshape(cam.height, cam.width), z.astype(np.float32)


def test_distorted_images_undistort_to_the_pinhole_geometry(pb):
    """Spheres land where cv2.projectPoints(K, D) puts them; undistorting the warped
    segmentation and depth with the published K, D gives the pinhole camera's."""
    W, H = 320, 240
    spec = CameraSpec("c", (0.0, -2.0, 1.0), (0.0, 0.0, 1.0), near=0.1, far=6.0, vertical_fov_deg=50.0)
    distorted = make_camera_model(pb, spec, W, H, pb._client, D)
    pinhole = make_camera_model(pb, spec, W, H, pb._client)
    assert np.allclose(distorted.intrinsics.K, pinhole.intrinsics.K) and distorted.intrinsics.distortion == D
    assert distorted.render_intrinsics.fx < distorted.intrinsics.fx
    rng = np.random.default_rng(2)
    points = np.c_[rng.uniform(-0.9, 0.9, 12), rng.uniform(-0.3, 0.3, 12), rng.uniform(0.45, 1.55, 12)]
    uids = _spheres(pb, points)
    warp = DistortionWarp(distorted.intrinsics.K, D, distorted.render_intrinsics.K, W, H)
    seg_d, z_d = (warp.nearest(a) for a in _render(pb, distorted))
    seg_p, z_p = _render(pb, pinhole)
    T = invert_transform(distorted.T_world_camera)
    p_cam = points @ T[:3, :3].T + T[:3, 3]
    expected = project_points(p_cam, distorted.intrinsics.K, D)
    shifts = []
    for uid, uv, uv_pinhole in zip(uids, expected, pinhole.intrinsics.project(p_cam)):
        v, u = np.nonzero(seg_d == uid)
        assert len(u) > 20 and np.hypot(u.mean() - uv[0], v.mean() - uv[1]) < 0.5
        shifts.append(np.hypot(*(uv - uv_pinhole)))
    assert max(shifts) > 1.5  # the distortion is real: a pinhole model would be pixels off
    # Undistort with the published calibration (nearest: ids and depths are not blended).
    maps = cv2.initUndistortRectifyMap(distorted.intrinsics.K, np.array(D), None, pinhole.intrinsics.K, (W, H),
                                       cv2.CV_32FC1)
    seg_u = cv2.remap(seg_d.astype(np.float32), *maps, cv2.INTER_NEAREST).astype(int)
    z_u = cv2.remap(z_d, *maps, cv2.INTER_NEAREST)
    sphere = seg_p >= 0
    # Away from edges (where two nearest-pixel resamplings may move a boundary by a pixel):
    uniform = cv2.erode(seg_p.astype(np.float32), np.ones((3, 3))) == cv2.dilate(seg_p.astype(np.float32), np.ones((3, 3)))
    assert (seg_u[sphere & uniform] == seg_p[sphere & uniform]).mean() > 0.995
    same = sphere & uniform & (seg_u == seg_p)
    # Depth on a 3 cm sphere changes by mm per pixel: within a pixel's resampling of it.
    assert np.median(np.abs(z_u[same] - z_p[same])) < 2e-3


def test_lighting_fixed_without_variation_and_varies_with_it():
    fixed = LightingSchedule(0.0, 40.0, 1.0, seed=0)
    assert fixed.at(0.0) == fixed.at(33.0) == NEUTRAL_LIGHTING
    a, b = LightingSchedule(1.0, 40.0, 1.0, seed=0), LightingSchedule(1.0, 40.0, 1.0, seed=1)
    assert a.at(0.0) != b.at(0.0)
    assert a.at(0.0) != a.at(10.0)
    assert LightingSchedule(1.0, 40.0, 1.0, seed=0).at(5.0) == a.at(5.0)
    for t in np.linspace(0, 600, 50):
        light = a.at(float(t))
        assert 0.0 < light.ambient <= 1.0 and light.direction[2] > 0


def test_guaranteed_lamp_switches_land_in_the_episode():
    for seed in range(6):
        schedule = LightingSchedule(1.0, 40.0, 0.0, seed=seed)  # no switches from the rate
        assert len(schedule.switch_times) == 0
        schedule.guarantee_switches(2.0, 12.0, 2)
        times = schedule.switch_times
        assert len(times) == 2 and ((times >= 3.0) & (times <= 11.0)).all()
        before, after = schedule.at(float(times[0]) - 1e-6), schedule.at(float(times[0]) + 1e-6)
        assert schedule.lamp_on(float(times[0]) - 1e-6) != schedule.lamp_on(float(times[0]) + 1e-6)
        brighter, darker = (after, before) if schedule.lamp_on(float(times[0]) + 1e-6) else (before, after)
        assert brighter.ambient > 1.2 * darker.ambient and brighter.diffuse > 1.2 * darker.diffuse
        schedule.guarantee_switches(2.0, 12.0, 2)  # already there: nothing added
        assert len(schedule.switch_times) == 2
    still = LightingSchedule(0.0, 40.0, 1.0, seed=0)
    still.guarantee_switches(0.0, 10.0, 3)
    assert len(still.switch_times) == 0  # no variation: the light never changes
