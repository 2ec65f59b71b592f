"""The D435-like depth model: each effect does what it says, is seeded and switches off."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.sim.depth import DepthDegrader, DepthSensorModel, degrade_depth

H, W = 48, 64
FX = 60.0
# Every effect off: exact depth rounded to millimetres.
OFF = dict(noise_at_1m_m=0.0, occlusion_shadows=False, flying_pixel_probability=0.0, edge_hole_probability=0.0,
           range_falloff_start_m=5.0, max_range_m=5.0, min_range_m=0.0001, surface_dropout=0.0,
           speckle_hole_fraction=0.0)


def only(**kw) -> DepthSensorModel:
    return DepthSensorModel(**{**OFF, **kw})


def plane(z: float, h: int = H, w: int = W) -> np.ndarray:
    return np.full((h, w), z, np.float32)


def test_everything_off_gives_exact_quantised_depth():
    rng = np.random.default_rng(0)
    z = rng.uniform(0.3, 4.5, (H, W)).astype(np.float32)
    out = degrade_depth(z, only(), fx=FX)
    assert out.dtype == np.uint16
    assert np.abs(out.astype(np.float64) - z.astype(np.float64) * 1000).max() <= 0.5 + 1e-3


def test_noise_is_disparity_noise_growing_with_z_squared():
    """RMS error = noise_at_1m·z² (first order in the disparity noise), unbiased."""
    model = only(noise_at_1m_m=0.005, noise_correlation_px=0.0)
    degrader = DepthDegrader(model, H, W, seed=1, fx=FX)
    for z in (1.0, 2.0, 3.0):
        err = np.concatenate([degrader(plane(z)).astype(float).ravel() - 1000 * z for _ in range(6)])
        assert abs(err.std() / (1000 * model.rms_error_m(z)) - 1) < 0.1, z
        assert abs(err.mean()) < 0.1 * err.std() + 0.5
    assert model.rms_error_m(2.0) == pytest.approx(0.02)


def test_noise_is_spatially_correlated():
    def neighbour_correlation(correlation_px):
        model = only(noise_at_1m_m=0.01, noise_correlation_px=correlation_px)
        err = DepthDegrader(model, H, W, seed=2, fx=FX)(plane(2.0)).astype(float) - 2000
        return np.corrcoef(err[:, :-1].ravel(), err[:, 1:].ravel())[0, 1]

    assert neighbour_correlation(2.0) > 0.7
    assert abs(neighbour_correlation(0.0)) < 0.15


def test_occlusion_shadow_lies_left_of_foreground_and_is_as_wide_as_the_disparity_step():
    """Background within f·B·(1/z_near − 1/z_far) pixels left of a foreground bar has no
    depth; nothing right of it, nothing on it."""
    model = only(occlusion_shadows=True)
    for z_far, z_near in ((2.0, 1.0), (4.0, 0.5), (3.0, 1.3)):
        z = plane(z_far)
        z[:, 30:40] = z_near
        holes = degrade_depth(z, model, fx=FX) == 0
        step = FX * model.baseline_m * (1 / z_near - 1 / z_far)  # 1.5, 5.25, 1.31 px
        width = int(np.floor(step))
        assert holes[:, 30 - width:30].all() and not holes[:, :30 - width].any(), (z_far, z_near)
        assert not holes[:, 30:].any()
        assert not (degrade_depth(z, only(), fx=FX) == 0).any()


def test_flying_pixels_read_between_the_two_sides_of_an_edge():
    z = plane(1.0)
    z[:, W // 2:] = 2.0
    out = degrade_depth(z, only(flying_pixel_probability=1.0), fx=FX).astype(float)
    edge = out[:, W // 2 - 1:W // 2 + 1]
    assert ((edge > 1000) & (edge < 2000)).mean() > 0.9        # in between
    assert (out[:, :W // 2 - 1] == 1000).all() and (out[:, W // 2 + 1:] == 2000).all()
    holes = degrade_depth(z, only(edge_hole_probability=1.0), fx=FX) == 0
    assert holes[:, W // 2 - 1:W // 2 + 1].all() and holes.sum() == 2 * H


def test_grazing_surfaces_lose_depth_at_any_resolution():
    model = only(edge_threshold_m=0.01, edge_grazing_tan=6.0, edge_hole_probability=1.0)
    for tan_theta, expect_holes in ((2.0, False), (12.0, True)):
        rows = 2.0 + np.arange(H // 4, dtype=np.float32)[:, None] * (2.0 * tan_theta / FX) * np.ones((1, W), np.float32)
        out = degrade_depth(rows.astype(np.float32), model, fx=FX)
        assert (out[1:-1, 1:-1] == 0).any() == expect_holes


def test_range_falls_off_gradually():
    model = only(range_falloff_start_m=2.0, max_range_m=4.0)
    degrader = DepthDegrader(model, H, W, seed=3, fx=FX)
    valid = {z: np.mean([(degrader(plane(z)) > 0).mean() for _ in range(4)]) for z in (1.5, 2.5, 3.0, 3.5, 4.2)}
    assert valid[1.5] == 1.0 and valid[4.2] == 0.0
    for z in (2.5, 3.0, 3.5):  # P(no depth) = smoothstep((z - 2) / 2)
        t = (z - 2.0) / 2.0
        assert abs((1 - valid[z]) - t * t * (3 - 2 * t)) < 0.06, (z, valid[z])


def test_no_depth_beyond_range_or_where_nothing_is_or_too_near():
    z = plane(1.0)
    z[0, :] = np.nan
    z[1, :] = 5.5
    z[2, :] = 0.1
    out = degrade_depth(z, only(min_range_m=0.2), fx=FX)
    assert (out[:3] == 0).all() and (out[3:] == 1000).all()


def test_noise_never_reports_depth_beyond_range():
    model = only(noise_at_1m_m=0.01, range_falloff_start_m=4.0, max_range_m=4.0)
    degrader = DepthDegrader(model, H, W, seed=3, fx=FX)
    frames = np.stack([degrader(plane(3.95)) for _ in range(5)])
    assert frames.max() <= 4000 and frames[frames > 0].min() < 3900
    assert 0.25 < (frames == 0).mean() < 0.75


def test_surface_dropouts_follow_the_given_probability_in_blobs():
    p = np.zeros((H, W), np.float32)
    p[:, : W // 2] = 0.3
    model = only(surface_dropout=1.0)
    degrader = DepthDegrader(model, H, W, seed=5, fx=FX)
    holes = np.stack([degrader(plane(1.5), p) == 0 for _ in range(12)])
    assert abs(holes[:, :, : W // 2].mean() - 0.3) < 0.06
    assert not holes[:, :, W // 2:].any()
    # Blob-shaped: a hole's right neighbour is a hole far more often than 30 %.
    left, right = holes[:, :, : W // 2 - 1], holes[:, :, 1: W // 2]
    assert right[left].mean() > 0.6
    assert (DepthDegrader(only(surface_dropout=0.5), H, W, seed=5, fx=FX)(plane(1.5), p) == 0)[:, : W // 2].mean() < 0.25


def test_speckle_fraction():
    frac = (degrade_depth(plane(1.0), only(speckle_hole_fraction=0.05), seed=2, fx=FX) == 0).mean()
    assert 0.03 < frac < 0.07


def test_degrader_is_seeded_and_frames_differ():
    model = DepthSensorModel()
    z = plane(2.0)
    z[:, 20:30] = 1.2
    a = [DepthDegrader(model, H, W, seed=7, fx=FX)(z) for _ in range(2)]
    b = DepthDegrader(model, H, W, seed=8, fx=FX)(z)
    assert np.array_equal(a[0], a[1]) and not np.array_equal(a[0], b)
    d = DepthDegrader(model, H, W, seed=7, fx=FX)
    assert not np.array_equal(d(z), d(z))


@pytest.mark.parametrize("field,value", [("noise_at_1m_m", -0.1), ("max_range_m", 0.0), ("edge_hole_probability", 1.5),
                                         ("edge_grazing_tan", -1.0), ("surface_dropout", 2.0),
                                         ("speckle_hole_fraction", -0.01), ("flying_pixel_probability", -0.5)])
def test_depth_model_validation(field, value):
    with pytest.raises(ValueError, match=field):
        DepthSensorModel(**{field: value})


def test_depth_model_rejects_inconsistent_ranges():
    with pytest.raises(ValueError, match="range_falloff_start_m"):
        DepthSensorModel(range_falloff_start_m=6.0, max_range_m=5.0)
    with pytest.raises(ValueError, match="edge_hole_probability"):
        DepthSensorModel(flying_pixel_probability=0.7, edge_hole_probability=0.6)


def test_shadows_beside_pixels_without_any_surface():
    """Background beyond the range (no surface) next to a foreground bar: no shadow is
    cast from or onto nothing, and nothing breaks."""
    z = plane(9.0)  # beyond max_range: nothing there
    z[:, 30:40] = 1.0
    z[:, :10] = 2.0
    holes = degrade_depth(z, only(occlusion_shadows=True), fx=FX) == 0
    assert holes[:, 10:30].all() and not holes[:, 30:40].any() and not holes[:, :10].any()


def test_shadows_equal_a_brute_force_search_over_every_pixel_pair():
    """Pixel u is in the shadow iff some v > u has d(v) - d(u) > v - u (d: disparity in
    this image's pixels; no surface: no disparity), on random scenes with gaps."""
    degrader = DepthDegrader(only(occlusion_shadows=True), 24, 40, seed=0, fx=FX)
    rng = np.random.default_rng(0)
    for _ in range(15):
        z = rng.uniform(0.5, 4.0, (24, 40)).astype(np.float32)
        z[rng.random(z.shape) < 0.1] = 0.0
        d = np.where(z > 0, np.float32(FX * 0.05) / np.where(z > 0, z, 1), 0).astype(np.float32)
        b = d - np.arange(40, dtype=np.float32)
        expected = np.zeros(z.shape, bool)
        for u in range(39):
            expected[:, u] = (b[:, u + 1:] > b[:, u:u + 1] + np.float32(1e-3)).any(axis=1)
        assert np.array_equal(degrader._shadows(z), expected)
