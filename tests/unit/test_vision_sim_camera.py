"""The simulated camera renders what the real pipeline measures back, frame by frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.scenario import Scenario
from services.vision.sim_camera import (
    NoisePool,
    SimCamera,
    SimCameraParams,
    marker_centres_px,
    render_frame,
)
from services.vision.step_length import StepLengthParams, measure

PARAMS = SimCameraParams()
MEASURE = StepLengthParams()
#: The sim draws with the default calibration, so the default pipeline should agree with
#: the drawn step length to within 0.6 mm (0.5 px). Over 300 random steps (40–760 mm) and
#: times, the measured worst case was 0.43 mm and the mean 0.12 mm.
BOUND_MM = 0.6


def ramp(noise_mm: float = 0.0) -> Scenario:
    return Scenario.model_validate(
        {
            "name": "ramp",
            "noise": {"step_length_mm": noise_mm},
            "segments": [
                {
                    "label": "open",
                    "duration_s": 2.0,
                    "intention": "move",
                    "force_n": [0, 0, 0],
                    "step_length_mm": 80.0,
                    "step_length_end_mm": 560.0,
                },
                {
                    "label": "hold",
                    "duration_s": 1.0,
                    "intention": "move",
                    "force_n": [0, 0, 0],
                    "step_length_mm": 560.0,
                },
            ],
        }
    )


def test_frame_shape_and_type():
    frame = render_frame(300.0, 0.0, PARAMS)
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8


@pytest.mark.parametrize("step_mm", [45.0, 100.0, 333.3, 600.0, 750.0])
@pytest.mark.parametrize("t_s", [0.0, 1.3, 2.9])
def test_pipeline_measures_the_rendered_step(step_mm, t_s):
    noise = NoisePool(PARAMS, np.random.default_rng(0)).draw(np.random.default_rng(1))
    result = measure(render_frame(step_mm, t_s, PARAMS, noise), MEASURE)
    assert result.step_length_mm is not None
    assert abs(result.step_length_mm - step_mm) <= BOUND_MM


@pytest.mark.parametrize("axis_deg", [0.0, 90.0, 37.0])
def test_marker_centres_are_step_length_apart_along_the_axis(axis_deg):
    params = PARAMS.model_copy(update={"axis_deg": axis_deg})
    (x0, y0), (x1, y1) = marker_centres_px(250.0, 0.7, params)
    assert math.hypot(x1 - x0, y1 - y0) * params.mm_per_px == pytest.approx(250.0)
    assert math.degrees(math.atan2(y1 - y0, x1 - x0)) == pytest.approx(axis_deg)


def test_markers_closer_than_their_diameter_merge_and_read_invalid():
    result = measure(render_frame(20.0, 0.0, PARAMS), MEASURE)
    assert result.markers_found == 1 and result.step_length_mm is None


def test_lighting_varies_with_time():
    quarter_s = PARAMS.lighting_period_s / 4
    bright = render_frame(300.0, quarter_s, PARAMS).mean()
    dim = render_frame(300.0, 3 * quarter_s, PARAMS).mean()
    assert bright / dim == pytest.approx(
        (1 + PARAMS.lighting_amplitude) / (1 - PARAMS.lighting_amplitude), rel=0.02
    )


def test_gradient_darkens_the_left_side():
    frame = render_frame(300.0, 0.0, PARAMS).astype(float)
    left, right = frame[:, :40].mean(), frame[:, -40:].mean()
    assert right / left == pytest.approx(
        (1 + PARAMS.gradient / 2) / (1 - PARAMS.gradient / 2), rel=0.02
    )


def test_noise_pool_has_the_configured_spread_and_changes_per_draw():
    rng = np.random.default_rng(5)
    pool = NoisePool(PARAMS, rng)
    a, b = pool.draw(rng), pool.draw(rng)
    assert a.shape == (480, 640, 3) and not a.flags.writeable
    assert a.std() == pytest.approx(PARAMS.noise_std, rel=0.02)
    assert abs(np.corrcoef(a.ravel()[:50000], b.ravel()[:50000])[0, 1]) < 0.05


def test_camera_follows_the_scenario_ramp():
    camera = SimCamera(ramp(), PARAMS, seed=0)
    for t_s in np.arange(0.0, 3.0, 0.25):
        shot = camera.frame_at(float(t_s))
        expected_mm = 80.0 + 480.0 * min(t_s / 2.0, 1.0)
        assert shot.step_length_mm == pytest.approx(expected_mm)
        measured = measure(shot.frame_bgr, MEASURE).step_length_mm
        assert measured is not None and abs(measured - expected_mm) <= BOUND_MM


def test_scenario_noise_reaches_the_image_and_is_reproducible():
    shots = [SimCamera(ramp(noise_mm=10.0), PARAMS, seed=7).frame_at(2.5) for _ in range(2)]
    assert shots[0].step_length_mm == shots[1].step_length_mm != 560.0
    assert np.array_equal(shots[0].frame_bgr, shots[1].frame_bgr)
    measured = measure(shots[0].frame_bgr, MEASURE).step_length_mm
    assert measured is not None and abs(measured - shots[0].step_length_mm) <= BOUND_MM


def test_noise_free_params_render_deterministic_frames():
    quiet = PARAMS.model_copy(update={"noise_std": 0.0})
    camera = SimCamera(ramp(), quiet, seed=1)
    assert np.array_equal(camera.frame_at(1.0).frame_bgr, render_frame(320.0, 1.0, quiet))
