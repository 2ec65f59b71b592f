"""The simulated depth sensor and lighting: each realism knob does what it says."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.sim.camera import NEUTRAL_LIGHTING, DepthDegrader, DepthSensorModel, LightingSchedule, degrade_depth

H, W = 48, 64
GREY = np.full((H, W, 3), 128, np.uint8)
NO_HOLES = dict(edge_hole_probability=0.0, dark_hole_probability=0.0, speckle_hole_fraction=0.0)


def plane(z: float) -> np.ndarray:
    return np.full((H, W), z, np.float32)


def test_zero_noise_gives_exact_quantised_depth():
    rng = np.random.default_rng(0)
    z = rng.uniform(0.3, 3.5, (H, W)).astype(np.float32)
    out = degrade_depth(z, GREY, DepthSensorModel(noise_at_1m_m=0.0, **NO_HOLES))
    assert out.dtype == np.uint16
    # The nearest millimetre (up to float32 rounding at exact half-millimetre ties).
    error_mm = np.abs(out.astype(np.float64) - z.astype(np.float64) * 1000)
    assert error_mm.max() <= 0.5 + 1e-3
    assert np.mean(out == np.rint(z.astype(np.float64) * 1000)) > 0.99


def test_noise_grows_with_distance_squared():
    model = DepthSensorModel(noise_at_1m_m=0.004, **NO_HOLES)
    degrader = DepthDegrader(model, H, W, seed=1)
    near = np.concatenate([degrader(plane(1.0), GREY).astype(float).ravel() - 1000 for _ in range(5)])
    far = np.concatenate([degrader(plane(3.0), GREY).astype(float).ravel() - 3000 for _ in range(5)])
    assert 3.0 < near.std() < 5.0                  # ~4 mm at 1 m (plus quantisation)
    assert 7.0 < far.std() / near.std() < 11.0     # (3 m / 1 m)² = 9
    assert abs(far.mean()) < 1.5                   # unbiased


def test_holes_at_depth_edges_only_when_asked():
    z = plane(1.0)
    z[:, W // 2:] = 2.0  # a step of 1 m between two columns
    edges = DepthSensorModel(noise_at_1m_m=0.0, edge_hole_probability=1.0, dark_hole_probability=0.0,
                             speckle_hole_fraction=0.0)
    out = degrade_depth(z, GREY, edges)
    holes = out == 0
    assert holes[:, W // 2 - 1:W // 2 + 1].all()
    assert not holes[:, : W // 2 - 1].any() and not holes[:, W // 2 + 1:].any()
    assert not (degrade_depth(z, GREY, DepthSensorModel(noise_at_1m_m=0.0, **NO_HOLES)) == 0).any()


def test_grazing_surfaces_lose_depth_at_any_resolution():
    """A floor-like ramp: fine at a resolution where its per-pixel step is small, holes
    where the same surface is seen so obliquely that depth jumps more than tan(80°)·z/fx."""
    model = DepthSensorModel(noise_at_1m_m=0.0, edge_threshold_m=0.01, edge_grazing_tan=6.0, edge_hole_probability=1.0,
                             dark_hole_probability=0.0, speckle_hole_fraction=0.0)
    fx = 50.0
    for tan_theta, expect_holes in ((2.0, False), (12.0, True)):
        rows = 2.0 + np.arange(H, dtype=np.float32)[:, None] * (2.0 * tan_theta / fx) * np.ones((1, W), np.float32)
        z = np.clip(rows, 0, 3.9).astype(np.float32)[: H // 4]  # keep within range
        out = degrade_depth(z, GREY[: H // 4], model, fx=fx)
        interior = out[1:-1, 1:-1]
        assert (interior == 0).any() == expect_holes


def test_holes_on_dark_surfaces():
    color = GREY.copy()
    color[:, :20] = 10  # a black patch
    model = DepthSensorModel(noise_at_1m_m=0.0, edge_hole_probability=0.0, dark_hole_probability=0.5,
                             speckle_hole_fraction=0.0)
    out = degrade_depth(plane(1.5), color, model, seed=4)
    dark_holes = (out[:, :20] == 0).mean()
    assert 0.35 < dark_holes < 0.65
    assert not (out[:, 20:] == 0).any()


def test_no_depth_beyond_range_or_where_nothing_rendered():
    z = plane(1.0)
    z[0, :] = np.nan
    z[1, :] = 5.0
    out = degrade_depth(z, GREY, DepthSensorModel(noise_at_1m_m=0.0, max_range_m=4.0, **NO_HOLES))
    assert (out[:2] == 0).all() and (out[2:] == 1000).all()


def test_noise_never_reports_depth_beyond_range():
    """Depth just inside the range plus noise: nothing published past max_range_m."""
    model = DepthSensorModel(noise_at_1m_m=0.01, max_range_m=4.0, **NO_HOLES)  # ~16 cm std at 4 m
    degrader = DepthDegrader(model, H, W, seed=3)
    frames = np.stack([degrader(plane(3.98), GREY) for _ in range(5)])
    assert frames.max() <= 4000
    valid = frames[frames > 0]
    assert valid.min() < 3900                  # the noise is there (and is kept below the limit)
    assert 0.3 < (frames == 0).mean() < 0.7    # about half of the noisy measurements lie beyond 4 m


def test_hole_causes_are_independent():
    """Dark, edge and speckle holes come from separate draws: P(dark and edge) = P(dark)·P(edge)."""
    color = np.full((H, W, 3), 5, np.uint8)    # all dark
    z = plane(1.0)
    z[:, 1::2] = 2.0                           # every pixel on a depth edge
    only = dict(noise_at_1m_m=0.0, edge_hole_probability=0.0, dark_hole_probability=0.0, speckle_hole_fraction=0.0)
    p_edge, p_dark = 0.5, 0.5
    both = DepthSensorModel(**{**only, "edge_hole_probability": p_edge, "dark_hole_probability": p_dark})
    holes = np.concatenate([(DepthDegrader(both, H, W, seed=s)(z, color) == 0).ravel() for s in range(4)])
    # Independent: 1 - (1 - 0.5)² = 0.75. With the old single shared draw (edge: u < 0.5,
    # dark: u >= 0.5) the two never overlapped and every pixel was a hole.
    assert 0.70 < holes.mean() < 0.80
    speckle = DepthSensorModel(**{**only, "dark_hole_probability": 0.5, "speckle_hole_fraction": 0.2})
    holes = np.concatenate([(DepthDegrader(speckle, H, W, seed=s)(plane(1.0), color) == 0).ravel() for s in range(4)])
    assert 0.55 < holes.mean() < 0.65          # 1 - 0.5·0.8 = 0.6 (the shared draw gave 0.5)


def test_speckle_fraction():
    model = DepthSensorModel(noise_at_1m_m=0.0, edge_hole_probability=0.0, dark_hole_probability=0.0,
                             speckle_hole_fraction=0.05)
    frac = (degrade_depth(plane(1.0), GREY, model, seed=2) == 0).mean()
    assert 0.03 < frac < 0.07


def test_degrader_is_seeded():
    model = DepthSensorModel()
    a = [DepthDegrader(model, H, W, seed=7)(plane(2.0), GREY) for _ in range(2)]
    b = DepthDegrader(model, H, W, seed=8)(plane(2.0), GREY)
    assert np.array_equal(a[0], a[1]) and not np.array_equal(a[0], b)
    # Successive frames of one degrader differ (fresh noise per frame).
    d = DepthDegrader(model, H, W, seed=7)
    assert not np.array_equal(d(plane(2.0), GREY), d(plane(2.0), GREY))


@pytest.mark.parametrize("field,value", [("noise_at_1m_m", -0.1), ("max_range_m", 0.0), ("edge_hole_probability", 1.5),
                                         ("edge_grazing_tan", -1.0),
                                         ("dark_luminance", 300.0), ("speckle_hole_fraction", -0.01)])
def test_depth_model_validation(field, value):
    with pytest.raises(ValueError, match=field):
        DepthSensorModel(**{field: value})


def test_lighting_fixed_without_variation_and_varies_with_it():
    fixed = LightingSchedule(0.0, 40.0, 1.0, seed=0)
    assert fixed.at(0.0) == fixed.at(33.0) == NEUTRAL_LIGHTING
    a, b = LightingSchedule(1.0, 40.0, 1.0, seed=0), LightingSchedule(1.0, 40.0, 1.0, seed=1)
    assert a.at(0.0) != b.at(0.0)                          # between episodes
    assert a.at(0.0) != a.at(10.0)                         # within an episode
    assert LightingSchedule(1.0, 40.0, 1.0, seed=0).at(5.0) == a.at(5.0)  # seeded
    for t in np.linspace(0, 600, 50):
        light = a.at(float(t))
        assert 0.0 < light.ambient <= 1.0 and light.direction[2] > 0
