"""Simulated leader camera: renders the two toe markers at a scenario's step length.

The renderer is pure: frame = f(step length [mm], t [s], params, seeded RNG). Pacing at the
camera rate lives in :class:`services.vision.frames.SimCameraSource`, never here.

Image model (640×480 BGR ``uint8`` by default):

* a plain floor of colour ``background_bgr``;
* two filled, anti-aliased discs of ``marker_diameter_mm`` (the paper's ≈30 mm markers,
  section 2.3) and colour ``marker_bgr``, centred symmetrically about the image centre along
  ``axis_deg`` (0° = image x axis), ``step_length_mm`` apart. Millimetres become pixels
  through the same ``mm_per_px`` as the default calibration in
  :data:`services.vision.step_length.DEFAULT_MM_PER_PX`, so the real pipeline with default
  parameters measures the scenario's step length;
* the pair's midpoint sways slowly by ``sway_mm`` (a seated operator's feet are never still);
* lighting: a global gain ``1 + lighting_amplitude·sin(2π t / lighting_period_s)`` times a
  left-to-right ramp of ± ``gradient``/2 (a window on one side);
* additive Gaussian sensor noise of ``noise_std`` grey levels per channel.

Below one marker diameter the discs overlap and merge into one blob: the pipeline then
reports one marker and no step length, as it would with real feet together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from services.scenario import Scenario, noisy_inputs_at
from services.vision.step_length import DEFAULT_MM_PER_PX

BgrTriple = tuple[int, int, int]

#: Sub-pixel bits for cv2.circle: centres and radii are drawn at 1/16 px resolution.
_SHIFT_BITS = 4


class SimCameraParams(BaseModel):
    """What the simulated camera sees and how it degrades the image."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width_px: int = Field(default=640, ge=32, description="Frame width [px]")
    height_px: int = Field(default=480, ge=32, description="Frame height [px]")
    mm_per_px: float = Field(
        default=DEFAULT_MM_PER_PX, gt=0, description="Foot-plane scale [mm/px]"
    )
    marker_diameter_mm: float = Field(default=30.0, gt=0, description="Marker diameter [mm]")
    marker_bgr: BgrTriple = Field(default=(40, 40, 200), description="Marker colour (B, G, R)")
    background_bgr: BgrTriple = Field(default=(95, 105, 115), description="Floor colour (B, G, R)")
    axis_deg: float = Field(
        default=0.0, description="Direction of the step in the image, 0° along +x [deg]"
    )
    sway_mm: float = Field(default=5.0, ge=0, description="Amplitude of the midpoint sway [mm]")
    sway_period_s: float = Field(default=5.0, gt=0, description="Period of the sway [s]")
    lighting_amplitude: float = Field(
        default=0.15, ge=0, lt=1, description="Relative amplitude of the global gain swing"
    )
    lighting_period_s: float = Field(
        default=7.0, gt=0, description="Period of the global gain swing [s]"
    )
    gradient: float = Field(
        default=0.2, ge=0, lt=1, description="Left-to-right illumination ramp, peak to peak"
    )
    noise_std: float = Field(default=4.0, ge=0, description="Sensor noise std [grey levels]")


@dataclass(frozen=True, slots=True)
class SimFrame:
    """A rendered frame and the step length it was drawn with (the ground truth)."""

    t_s: float
    frame_bgr: np.ndarray
    step_length_mm: float


def marker_centres_px(
    step_length_mm: float, t_s: float, params: SimCameraParams
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Centres (x, y) [px] of the two markers at time ``t_s``."""
    half_px = step_length_mm / params.mm_per_px / 2.0
    axis = math.radians(params.axis_deg)
    sway_px = params.sway_mm / params.mm_per_px * math.sin(2 * math.pi * t_s / params.sway_period_s)
    # The midpoint sways across the step axis, the way knees drift while seated.
    mid_x = params.width_px / 2.0 - sway_px * math.sin(axis)
    mid_y = params.height_px / 2.0 + sway_px * math.cos(axis)
    dx, dy = half_px * math.cos(axis), half_px * math.sin(axis)
    return (mid_x - dx, mid_y - dy), (mid_x + dx, mid_y + dy)


def _draw_disc(
    image: np.ndarray, centre_px: tuple[float, float], radius_px: float, bgr: BgrTriple
) -> None:
    scale = 1 << _SHIFT_BITS
    centre = (round(centre_px[0] * scale), round(centre_px[1] * scale))
    cv2.circle(image, centre, round(radius_px * scale), bgr, -1, cv2.LINE_AA, _SHIFT_BITS)


def _lighting_gain(t_s: float, params: SimCameraParams) -> np.ndarray:
    """Per-column gain (1×W×1 float32): global swing times the left-to-right ramp."""
    swing = 1.0 + params.lighting_amplitude * math.sin(2 * math.pi * t_s / params.lighting_period_s)
    ramp = np.linspace(-params.gradient / 2, params.gradient / 2, params.width_px, dtype=np.float32)
    return ((1.0 + ramp) * swing).reshape(1, -1, 1)


def render_frame(
    step_length_mm: float,
    t_s: float,
    params: SimCameraParams,
    noise: np.ndarray | None = None,
) -> np.ndarray:
    """Render one H×W×3 ``uint8`` BGR frame with the markers ``step_length_mm`` apart.

    ``noise`` is an H×W×3 ``float32`` array added after lighting, in grey levels (see
    :class:`NoisePool`); None renders a noise-free frame.
    """
    image = np.empty((params.height_px, params.width_px, 3), dtype=np.uint8)
    image[:] = params.background_bgr
    radius_px = params.marker_diameter_mm / params.mm_per_px / 2.0
    for centre in marker_centres_px(step_length_mm, t_s, params):
        _draw_disc(image, centre, radius_px, params.marker_bgr)
    lit: np.ndarray = image.astype(np.float32) * _lighting_gain(t_s, params)
    if noise is not None:
        lit += noise
    out: np.ndarray = np.clip(lit, 0, 255).astype(np.uint8)
    return out


class NoisePool:
    """Gaussian sensor noise, drawn once and served as random windows of a long buffer.

    Drawing 921 600 fresh normals per frame costs about 10 ms; a window at a random offset
    into a buffer of two frames' worth costs nothing and still decorrelates frames, which
    is all the vision pipeline can tell apart.
    """

    def __init__(self, params: SimCameraParams, rng: np.random.Generator) -> None:
        self._shape = (params.height_px, params.width_px, 3)
        self._size = params.height_px * params.width_px * 3
        pool = rng.standard_normal(2 * self._size, dtype=np.float32)
        self._pool = pool * np.float32(params.noise_std)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """An H×W×3 ``float32`` noise frame (a read-only view into the pool)."""
        offset = int(rng.integers(0, self._size))
        view = self._pool[offset : offset + self._size].reshape(self._shape)
        view.flags.writeable = False
        return view


class SimCamera:
    """Renders frames whose marker separation follows a scenario's (noisy) step length."""

    def __init__(self, scenario: Scenario, params: SimCameraParams, seed: int = 0) -> None:
        self._scenario = scenario
        self._params = params
        self._rng = np.random.default_rng(seed)
        self._noise = NoisePool(params, self._rng) if params.noise_std > 0 else None

    @property
    def params(self) -> SimCameraParams:
        return self._params

    def frame_at(self, t_s: float) -> SimFrame:
        """The frame at ``t_s`` [s] since the scenario start; ``t_s`` comes from the caller."""
        step_mm = noisy_inputs_at(self._scenario, t_s, self._rng).step_length_mm
        noise = self._noise.draw(self._rng) if self._noise is not None else None
        return SimFrame(t_s, render_frame(step_mm, t_s, self._params, noise), step_mm)
