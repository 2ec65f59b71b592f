"""The colour-camera model: noise, exposure response, blur, motion blur, vignetting."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.sim.color import ColorSensor, ColorSensorModel, MovingPart

H, W = 48, 64
OFF = dict(read_noise_dn=0.0, shot_noise_dn=0.0, blur_sigma_px=0.0, exposure_time_s=0.0, exposure_response_s=0.0,
           vignetting=0.0)


def only(**kw) -> ColorSensorModel:
    return ColorSensorModel(**{**OFF, **kw})


def grey(level: int) -> np.ndarray:
    return np.full((H, W, 3), level, np.uint8)


def test_everything_off_passes_the_render_through():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    assert np.array_equal(ColorSensor(only(), H, W, seed=0, fps=10)(image.copy()), image)


def test_read_and_shot_noise():
    """Variance = read² + shot²·signal/255: flat at read² without shot noise, growing
    with the signal with it."""
    read = ColorSensor(only(read_noise_dn=2.0), H, W, seed=1, fps=10)
    for level in (20, 200):
        assert abs(read(grey(level)).astype(float).std() - 2.0) < 0.25
    shot = ColorSensor(only(shot_noise_dn=6.0), H, W, seed=1, fps=10)
    dark, bright = (np.std(shot(grey(level)).astype(float)) for level in (40, 230))
    assert abs(dark - 6.0 * np.sqrt(40 / 255)) < 0.4 and abs(bright - 6.0 * np.sqrt(230 / 255)) < 0.6
    assert abs(np.mean(shot(grey(128)).astype(float)) - 128) < 0.3  # unbiased


def test_noise_is_seeded_and_differs_between_frames():
    model = ColorSensorModel()
    a = [ColorSensor(model, H, W, seed=3, fps=10)(grey(100)) for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    assert not np.array_equal(a[0], ColorSensor(model, H, W, seed=4, fps=10)(grey(100)))
    sensor = ColorSensor(model, H, W, seed=3, fps=10)
    assert not np.array_equal(sensor(grey(100)), sensor(grey(100)))


def test_auto_exposure_reaches_the_target_with_its_time_constant_and_clips_after_a_step():
    model = only(exposure_response_s=0.5, exposure_target=0.4)
    sensor = ColorSensor(model, H, W, seed=0, fps=10)
    first = sensor(grey(60))
    assert abs(first.mean() / 255 - 0.4) < 0.01          # settled on the first frame
    # The scene gets 2.2x brighter in linear light (a lamp switched on).
    step = int(round(60 * 2.2 ** (1 / 2.2)))
    frames = np.array([sensor(grey(step)).mean() / 255 for _ in range(40)])
    assert frames[0] > 0.5                                  # over-exposed right after the switch
    # The log brightness error decays as exp(-t / 0.5 s): to 1/e five frames later.
    decay = np.log(frames[5] / 0.4) / np.log(frames[0] / 0.4)
    assert abs(decay - np.exp(-1.0)) < 0.05
    assert abs(frames[-1] - 0.4) < 0.01
    assert ColorSensor(only(exposure_response_s=0.0), H, W, seed=0, fps=10)(grey(60)).mean() == 60


def test_highlights_clip_at_full_scale():
    sensor = ColorSensor(only(exposure_response_s=0.5, exposure_target=0.8), H, W, seed=0, fps=10)
    image = grey(150)
    image[:, :8] = 250
    out = sensor(image)
    assert (out[:, :8] == 255).all()


def test_optical_blur_softens_edges():
    image = grey(0)
    image[:, W // 2:] = 200
    sharp = ColorSensor(only(), H, W, seed=0, fps=10)(image.copy())
    soft = ColorSensor(only(blur_sigma_px=1.0), H, W, seed=0, fps=10)(image.copy())
    assert np.count_nonzero((sharp[0, :, 0] > 0) & (sharp[0, :, 0] < 200)) == 0
    assert np.count_nonzero((soft[0, :, 0] > 5) & (soft[0, :, 0] < 195)) >= 3


def test_motion_blur_streaks_a_moving_part_along_its_motion_only():
    image = grey(20)
    image[20:28, 20:28] = 230
    mask = np.ones((8, 8), bool)
    # 40 px of motion over the frame interval; exposure 0.05 s at 10 fps opens the shutter half of it.
    part = MovingPart((20, 20, 28, 28), mask, (40.0, 0.0))
    sensor = ColorSensor(only(exposure_time_s=0.05), H, W, seed=0, fps=10)
    out = sensor(image.copy(), [part]).astype(float)[..., 0]
    row = out[24]
    lit = np.nonzero(row > 25)[0]
    assert 25 <= lit[-1] - lit[0] + 1 <= 31                # 8 px wide smeared by ~20 px: 28 px
    assert abs(row.sum() - (20 * W + 210 * 8)) < 0.02 * row.sum()  # light is spread, not added
    assert (out[:16] == 20).all() and (out[32:] == 20).all()      # nothing else moves
    vertical = ColorSensor(only(exposure_time_s=0.05), H, W, seed=0, fps=10)(
        image.copy(), [MovingPart((20, 20, 28, 28), mask, (0.0, 30.0))]).astype(float)[..., 0]
    assert (vertical[:, 24] > 25).sum() > 16 and (vertical[24] > 25).sum() <= 8
    assert np.array_equal(ColorSensor(only(), H, W, seed=0, fps=10)(image.copy(), [part]), image)


def test_vignetting_darkens_the_corners():
    out = ColorSensor(only(vignetting=0.3), H, W, seed=0, fps=10)(grey(200)).astype(float)[..., 0]
    centre, corner = out[H // 2, W // 2], out[0, 0]
    assert abs(centre - 200) <= 1
    assert abs(corner / centre - (1 - 0.3 * 0.97) ** (1 / 2.2)) < 0.02


@pytest.mark.parametrize("field,value", [("read_noise_dn", -1.0), ("blur_sigma_px", 9.0), ("exposure_target", 1.5),
                                         ("vignetting", 1.0), ("exposure_time_s", -0.1)])
def test_color_model_validation(field, value):
    with pytest.raises(ValueError, match=field):
        ColorSensorModel(**{field: value})
