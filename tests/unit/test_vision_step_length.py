"""Step length from frames drawn here: known distances, noise, blur, lighting, distractors."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from services.vision.step_length import (
    DEFAULT_MM_PER_PX,
    InvalidFrameError,
    StepLengthParams,
    clean_mask,
    find_markers,
    largest_blobs,
    marker_mask,
    measure,
)

W, H = 640, 480
RED = (40, 40, 200)  # BGR; hue ≈ 0, saturation ≈ 204
FLOOR = (95, 105, 115)
MARKER_MM = 30.0
#: Stated accuracy on clean-to-degraded frames: 0.5 mm (0.4 px at 1.25 mm/px); the worst case
#: measured over these frames was 0.2 mm.
ERROR_BOUND_MM = 0.5


def draw(
    centres_px: list[tuple[float, float]],
    diameters_px: list[float] | None = None,
    colour: tuple[int, int, int] | list[tuple[int, int, int]] = RED,
    noise_std: float = 0.0,
    blur_px: int = 0,
    gain: float = 1.0,
    gradient: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """A floor with filled anti-aliased discs at sub-pixel centres, then degradations."""
    image: np.ndarray = np.empty((H, W, 3), np.uint8)
    image[:] = FLOOR
    diameters = diameters_px or [MARKER_MM / DEFAULT_MM_PER_PX] * len(centres_px)
    colours = colour if isinstance(colour, list) else [colour] * len(centres_px)
    for (x, y), d, bgr in zip(centres_px, diameters, colours, strict=True):
        cv2.circle(
            image, (round(x * 16), round(y * 16)), round(d / 2 * 16), bgr, -1, cv2.LINE_AA, 4
        )
    if blur_px:
        image = cv2.GaussianBlur(image, (blur_px, blur_px), 0)
    lit = image.astype(np.float32) * gain
    lit *= (1.0 + np.linspace(-gradient / 2, gradient / 2, W, dtype=np.float32)).reshape(1, W, 1)
    lit += np.random.default_rng(seed).normal(0, noise_std, lit.shape).astype(np.float32)
    out: np.ndarray = np.clip(lit, 0, 255).astype(np.uint8)
    return out


def length_mm(frame: np.ndarray, params: StepLengthParams) -> float:
    """The measured step length, failing the test if the frame gave none."""
    result = measure(frame, params)
    assert result.step_length_mm is not None, result
    return result.step_length_mm


def pair(distance_mm: float, angle_deg: float, mid: tuple[float, float] = (320.3, 240.7)):
    half_px = distance_mm / DEFAULT_MM_PER_PX / 2
    angle = math.radians(angle_deg)
    dx, dy = half_px * math.cos(angle), half_px * math.sin(angle)
    return [(mid[0] - dx, mid[1] - dy), (mid[0] + dx, mid[1] + dy)]


PARAMS = StepLengthParams()

DEGRADATIONS: dict[str, dict[str, float]] = {
    "clean": {},
    "noise": {"noise_std": 8.0},
    "blur": {"blur_px": 7.0},
    "dim": {"gain": 0.55, "noise_std": 4.0},
    "bright": {"gain": 1.25, "noise_std": 4.0},
    "gradient": {"gradient": 0.4, "noise_std": 4.0},
    "all": {"noise_std": 6.0, "blur_px": 5.0, "gain": 0.7, "gradient": 0.3},
}


@pytest.mark.parametrize("name", DEGRADATIONS)
@pytest.mark.parametrize(
    ("distance_mm", "angle_deg"),
    [(45.0, 0.0), (120.0, 90.0), (250.0, 33.0), (410.0, -12.0), (560.0, 180.0), (735.0, 1.5)],
)
def test_step_length_error_within_bound(name, distance_mm, angle_deg):
    degrade = DEGRADATIONS[name]
    frame = draw(
        pair(distance_mm, angle_deg),
        noise_std=degrade.get("noise_std", 0.0),
        blur_px=int(degrade.get("blur_px", 0)),
        gain=degrade.get("gain", 1.0),
        gradient=degrade.get("gradient", 0.0),
        seed=int(distance_mm),
    )
    result = measure(frame, PARAMS)
    assert result.valid and result.markers_found == 2
    assert result.step_length_mm is not None
    assert abs(result.step_length_mm - distance_mm) <= ERROR_BOUND_MM


def test_centroids_are_the_marker_centres():
    centres = pair(300.0, 20.0)
    result = measure(draw(centres, noise_std=4.0), PARAMS)
    found = sorted(result.centroids_px)
    for (fx, fy), (tx, ty) in zip(found, sorted(centres), strict=True):
        assert math.hypot(fx - tx, fy - ty) < 0.5


def test_smaller_distractor_does_not_displace_the_markers():
    centres = pair(300.0, 0.0)
    distractor = (320.0, 400.0)  # 15 mm blob of the same colour, well above the area floor
    frame = draw([*centres, distractor], [24.0, 24.0, 12.0], noise_std=5.0)
    assert measure(frame, PARAMS).markers_found == 2
    assert abs(length_mm(frame, PARAMS) - 300.0) <= ERROR_BOUND_MM


def test_blob_below_the_area_floor_is_not_a_marker():
    frame = draw([(200.0, 240.0), (400.0, 240.0)], [24.0, 6.0])  # 6 px disc ≈ 28 px²
    result = measure(frame, PARAMS)
    assert result.markers_found == 1
    assert result.step_length_mm is None and not result.valid


def test_one_marker_is_invalid_without_a_length():
    result = measure(draw([(320.0, 240.0)], noise_std=4.0), PARAMS)
    assert (result.markers_found, result.step_length_mm, result.valid) == (1, None, False)
    assert len(result.centroids_px) == 1


def test_no_marker_is_invalid_without_a_length():
    result = measure(draw([], noise_std=8.0, gain=1.3), PARAMS)
    assert (result.markers_found, result.step_length_mm, result.valid) == (0, None, False)
    assert result.centroids_px == ()


def test_touching_markers_merge_into_one():
    result = measure(draw(pair(MARKER_MM * 0.8, 0.0)), PARAMS)
    assert result.markers_found == 1 and not result.valid


def test_hue_wrap_finds_red_on_both_sides_of_zero():
    # BGR (60, 20, 200) has hue ≈ 173 (just below 180); (20, 60, 200) has hue ≈ 7.
    frame = draw(pair(200.0, 0.0), colour=[(60, 20, 200), (20, 60, 200)])
    hues = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)[240, [240, 400], 0]
    assert hues[0] > 170 and hues[1] < 10
    assert PARAMS.hue_wraps
    assert measure(frame, PARAMS).markers_found == 2
    no_wrap = PARAMS.model_copy(update={"hsv_lower": (0, 120, 70), "hsv_upper": (10, 255, 255)})
    assert measure(frame, no_wrap).markers_found == 1


def test_non_wrapping_range_selects_its_colour_only():
    green = StepLengthParams(hsv_lower=(45, 120, 70), hsv_upper=(75, 255, 255))
    assert not green.hue_wraps
    red_frame = draw(pair(200.0, 0.0))
    green_frame = draw(pair(200.0, 0.0), colour=(40, 200, 40))
    assert measure(red_frame, green).markers_found == 0
    assert abs(length_mm(green_frame, green) - 200.0) <= ERROR_BOUND_MM


def test_mm_per_px_scales_the_result():
    frame = draw(pair(300.0, 0.0))
    doubled = PARAMS.model_copy(update={"mm_per_px": 2 * DEFAULT_MM_PER_PX})
    assert length_mm(frame, doubled) == pytest.approx(2 * length_mm(frame, PARAMS))


def test_morphology_removes_speckle_that_would_be_a_marker():
    frame = draw(pair(300.0, 0.0)[:1])
    rng = np.random.default_rng(1)
    ys, xs = rng.integers(0, H, 4000), rng.integers(0, W, 4000)
    frame[ys, xs] = RED  # isolated red pixels all over the frame
    speckle_floor = PARAMS.model_copy(update={"min_blob_area_px": 1, "morph_kernel_px": 1})
    assert measure(frame, speckle_floor).markers_found == 2  # speckle counted without clean-up
    cleaned = PARAMS.model_copy(update={"min_blob_area_px": 1})
    assert measure(frame, cleaned).markers_found == 1


@pytest.mark.parametrize(
    "frame",
    [np.zeros((H, W), np.uint8), np.zeros((H, W, 4), np.uint8), np.zeros((H, W, 3), np.float32)],
)
def test_frames_that_are_not_bgr_uint8_raise(frame):
    with pytest.raises(InvalidFrameError):
        measure(frame, PARAMS)


@pytest.mark.parametrize(
    "update",
    [
        {"hsv_lower": (180, 0, 0)},
        {"hsv_upper": (10, 256, 255)},
        {"hsv_lower": (0, 200, 0), "hsv_upper": (10, 100, 255)},
        {"mm_per_px": 0.0},
        {"morph_kernel_px": 0},
        {"min_blob_area_px": 0},
        {"colour": "red"},
    ],
)
def test_bad_params_are_rejected(update):
    with pytest.raises(ValidationError):
        StepLengthParams.model_validate({**PARAMS.model_dump(), **update})


def test_params_are_frozen():
    with pytest.raises(ValidationError):
        PARAMS.mm_per_px = 2.0  # type: ignore[misc]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    kernel_px=st.sampled_from([1, 3, 5]),
    blobs=st.integers(0, 6),
)
def test_cropped_pipeline_matches_full_frame_reference(seed, kernel_px, blobs):
    rng = np.random.default_rng(seed)
    mask = np.zeros((120, 160), np.uint8)
    for _ in range(blobs):
        centre = (int(rng.integers(0, 160)), int(rng.integers(0, 120)))
        cv2.circle(mask, centre, int(rng.integers(1, 12)), 255, -1)
    mask[rng.integers(0, 120, 60), rng.integers(0, 160, 60)] = 255  # speckle
    params = PARAMS.model_copy(update={"morph_kernel_px": kernel_px, "min_blob_area_px": 5})
    reference = largest_blobs(clean_mask(mask, kernel_px), params.min_blob_area_px)
    found = find_markers(mask, params)
    assert len(found) == len(reference)
    np.testing.assert_allclose(
        np.array(found).reshape(-1, 2), np.array(reference).reshape(-1, 2), atol=1e-9
    )


def test_marker_mask_is_binary_and_marks_the_disc():
    mask = marker_mask(draw([(100.0, 100.0)]), PARAMS)
    assert set(np.unique(mask)) <= {0, 255}
    assert mask[100, 100] == 255 and mask[300, 300] == 0
