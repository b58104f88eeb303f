"""Parameters of the operating-intention estimator (paper sections 3.2 and 4).

The paper's Figures 10–13 show the shapes of the antecedent membership functions but give no
numbers, so the peaks below are this project's defaults, editable in
``config/estimator.yaml``. Every input uses a *shouldered triangular partition*: one label
per peak, a triangle between neighbouring peaks, the first label 1 at or below the first
peak and the last label 1 at or above the last peak. The labels of one input then sum to 1
and at most two of them are non-zero at any value, which the inference exploits.

- distance [m], labels VN N M F VF
- approach velocity [m/s], positive when closing, labels VSl Sl M F VF
- force per axis [N], labels NB ZO PB
- step length [mm], labels S B

Gains G_M, G_A, G_R and the history length n are those of equation (2); the paper's values
are G_M = 1.2, G_A = 1.5, G_R = 1.0 and n = 30 (sections 4 and 5.1).

``method`` chooses what corrects the raw indices: ``paper`` is equation (2) with the fields
above; ``adaptive`` is this project's change detector (``services.intention.adaptive``)
with its own parameters under ``adaptive``. Counts are samples, as the paper's n is (at
the paper's 0.2 s period, 2 samples = 0.4 s).
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

RiskHistory = Literal["paper", "conservative"]
Method = Literal["paper", "adaptive"]


def _strictly_increasing(peaks: tuple[float, ...]) -> tuple[float, ...]:
    if any(b <= a for a, b in pairwise(peaks)):
        raise ValueError(f"peaks must be strictly increasing, got {list(peaks)}")
    return peaks


class AdaptiveParams(BaseModel):
    """Parameters of the adaptive method (``services.intention.adaptive`` states the model)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    confirm_samples: int = Field(
        default=2,
        ge=1,
        le=1000,
        description=(
            "Consecutive samples of a new raw behavior, with the grip force turned towards the "
            "new class's direction, needed to follow it (2 = 0.4 s at 5 Hz)"
        ),
    )
    burst_samples: int = Field(
        default=9,
        ge=1,
        le=1000,
        description=(
            "Samples of a new raw behavior needed while the grip force still shows the held "
            "pattern (9 = 1.8 s at 5 Hz: longer than a 1.6 s misoperation)"
        ),
    )
    stop_samples: int = Field(
        default=1,
        ge=1,
        le=1000,
        description="Samples of a raw stop needed to stop (stopping is always safe)",
    )
    depart_ratio: float = Field(
        default=0.45,
        gt=0,
        le=10,
        description=(
            "The force has turned towards the new class when (fx, |fz|) has moved perpendicular "
            "to the held pattern's direction, towards the new class's, by more than this "
            "fraction of the held pattern's magnitude"
        ),
    )
    depart_floor_n: float = Field(
        default=2.0,
        ge=0,
        le=100,
        description=(
            "...and more than this [N] (also the magnitude below which no direction is held)"
        ),
    )
    reference_rate: float = Field(
        default=0.25,
        gt=0,
        le=1,
        description="Per-sample weight of the exponential average tracking the held pattern",
    )
    noise_k: float = Field(
        default=3.0,
        ge=0,
        le=100,
        description=(
            "A turn of the force towards the candidate's direction counts only beyond this "
            "many estimated noise deviations (per axis) as well"
        ),
    )
    noise_rate: float = Field(
        default=0.05,
        gt=0,
        le=1,
        description=(
            "Per-sample weight of the exponential average estimating the force noise per axis "
            "from successive differences of (fx, fz), each clipped at 3 estimated deviations"
        ),
    )
    noise_init_n: float = Field(
        default=0.5,
        gt=0,
        le=100,
        description="Force noise per axis [N] assumed before the first sample",
    )
    noise_min_n: float = Field(
        default=0.1,
        gt=0,
        le=100,
        description="The noise estimate never falls below this [N] (the sensor's resolution)",
    )
    lead_samples: int = Field(
        default=5,
        ge=1,
        le=1000,
        description=(
            "A switch after this many samples of the new raw class with the held pattern "
            "(the feet leading the hand by 1 s at 5 Hz), followed within burst_samples by the "
            "hand turning to the new class, marks an operator who re-steps before re-gripping; "
            "from then on equation (2), computed alongside, decides on held-pattern samples"
        ),
    )
    drift_z: float = Field(
        default=3.0,
        gt=0,
        le=100,
        description=(
            "A slow turn is followed once the turn summed over the candidate's samples exceeds "
            "this many noise deviations of that sum (noise * sqrt(samples))"
        ),
    )
    drift_clip: float = Field(
        default=2.0,
        gt=0,
        le=100,
        description=(
            "Each sample adds at most this many noise deviations to that sum, so a transient "
            "(a jolt of the arm) cannot make a slow turn on its own"
        ),
    )


class EstimatorParams(BaseModel):
    """Everything the estimator core needs; frozen so a running estimator cannot drift."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    distance_peaks_m: tuple[float, float, float, float, float] = Field(
        default=(0.10, 0.30, 0.50, 0.80, 1.20),
        description="Peaks of the distance labels VN, N, M, F, VF [m] (paper Fig. 10)",
    )
    velocity_peaks_mps: tuple[float, float, float, float, float] = Field(
        default=(0.00, 0.10, 0.20, 0.30, 0.40),
        description="Peaks of the approach-velocity labels VSl, Sl, M, F, VF [m/s] (Fig. 11)",
    )
    force_peaks_n: tuple[float, float, float] = Field(
        default=(-10.0, 0.0, 10.0),
        description="Peaks of the force labels NB, ZO, PB, the same for x, y and z [N] (Fig. 12)",
    )
    step_peaks_mm: tuple[float, float] = Field(
        default=(150.0, 350.0),
        description="Step length [mm] at which S is 1 (and below) and B is 1 (and above) (Fig. 13)",
    )
    gain_movement: float = Field(
        default=1.2, description="G_M, history gain of the degree of movement (equation 2)"
    )
    gain_arm: float = Field(
        default=1.5, description="G_A, history gain of the degree of arm operation (equation 2)"
    )
    gain_risk: float = Field(
        default=1.0, description="G_R, history gain of the degree of risk (equation 2)"
    )
    history_length: int = Field(
        default=30, ge=1, le=10_000, description="n, number of past samples in equation (2)"
    )
    risk_history: RiskHistory = Field(
        default="paper",
        description=(
            "'paper': risk corrected by equation (2) as written; 'conservative': the map uses "
            "max(d_R, d'_R), so history may raise risk but never lower it"
        ),
    )
    use_history: bool = Field(
        default=True,
        description=(
            "Apply the history correction (equation (2) or the adaptive method); false makes "
            "the corrected values equal the raw ones"
        ),
    )
    method: Method = Field(
        default="paper",
        description=(
            "'paper': equation (2); 'adaptive': the change detector of "
            "services.intention.adaptive (risk_history then unused; the gains and n give "
            "its equation-(2) fallback)"
        ),
    )
    adaptive: AdaptiveParams = Field(
        default_factory=AdaptiveParams, description="Parameters of the adaptive method"
    )

    @field_validator("distance_peaks_m", "velocity_peaks_mps", "force_peaks_n", "step_peaks_mm")
    @classmethod
    def _check_peaks(cls, peaks: tuple[float, ...]) -> tuple[float, ...]:
        return _strictly_increasing(peaks)


class ParamsError(ValueError):
    """Base of every error raised while loading estimator parameters."""


class ParamsFileError(ParamsError):
    """The parameter file cannot be read or is not a YAML mapping."""


class ParamsFieldError(ParamsError):
    """A field of the parameter file is unknown or invalid; ``field`` names it."""

    def __init__(self, path: str, field: str, message: str) -> None:
        super().__init__(f"{path}: field '{field}': {message}")
        self.path = path
        self.field = field


def load_params(path: str | Path) -> EstimatorParams:
    """Read and validate an estimator YAML file; an empty file gives the defaults."""
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsFileError(f"{path}: {exc}") from exc
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ParamsFileError(f"{path}: expected a mapping of parameters, got {type(raw).__name__}")
    try:
        return EstimatorParams.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(part) for part in first["loc"]) or "<root>"
        raise ParamsFieldError(str(path), field, first["msg"]) from exc
