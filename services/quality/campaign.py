"""Seeded operator sessions with misoperation bursts, for measuring the estimator (issue 8).

A session is a chain of intended segments sampled every ``period_s`` (0.2 s, the paper's
period, section 5.1). Each segment has one intention and nominal inputs drawn per segment:

- move: fx U(9, 15) N forward, fy U(-5, 5) N steering, fz 0, step U(380, 480) mm (legs apart);
- operate arm: |f| U(8, 15) N at U(35, 90) deg from the x axis in the x-z plane (extend or
  retract, 70 % extend; lift or lower), fy 0, step U(60, 130) mm (legs together);
- stop: no force, the step length of the segment before.

Against the default membership functions (Tables 4 and 5) these give raw move, operate arm
and, with any sensor noise, the class of the step length for stop (the ZO/ZO rules give 0
only for exactly zero force), so changes *into* stop are not scored for follow delay.
A genuine change is not instantaneous: the force ramps from the old pattern to the new one
over U(0, 0.6) s and the step length switches at a uniform moment within that ramp.

Misoperation bursts (0.2–1.6 s in 0.2 s steps, uniform) fall in driving segments at a
uniform moment from 1 s after the change (the paper's method follows a change in 0.6 s
median) to 1 s before the segment end (the scoring window), modelled on the paper's
scenarios (section 5) and the issue's list:

- foot slip during arm work: the step length jumps to U(380, 480) mm, the force stays;
- legs closing while moving: the step length drops to U(60, 130) mm, the forward push stays;
- a sideways push: the feet shift (the step length crosses to the other class) and the grip
  gets a lateral fy of U(5, 12) N either way on top of the held force;
- a turn to greet a colleague: the feet shift likewise, the grip relaxes to U(0.7, 1.0) of
  the held force and twists by a lateral U(2, 5) N.

Obstacles approach in some driving segments from U(1.5, 2.5) m: fixed ones (the follower
driving towards them at U(0.10, 0.25) m/s, move segments only) and moving ones (a person
walking up at U(0.3, 0.6) m/s, any driving segment), down to 0.1 m where they stop. Noise:
Gaussian on force [N], step [mm] and distance [m]. Pure and seeded: the same seed gives the
same session, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchInputs

FloatArray = npt.NDArray[np.float64]
CodeArray = npt.NDArray[np.uint8]

BurstKind = Literal["foot_slip", "legs_closing", "sideways_push", "greet"]
ObstacleKind = Literal["fixed", "moving"]
INTENTION_NAMES = {MOVE: "move", OPERATE_ARM: "operate_arm", STOP: "stop"}
LEGS_APART_MM = (380.0, 480.0)
LEGS_TOGETHER_MM = (60.0, 130.0)


class CampaignError(ValueError):
    """Base of the errors of this module."""


class CampaignConfigError(CampaignError):
    """A campaign configuration that cannot produce sessions."""


@dataclass(frozen=True, slots=True)
class CampaignConfig:
    """What the generator draws from; the defaults are the documented campaign."""

    period_s: float = 0.2
    segments: int = 10
    segment_min_s: float = 3.0
    segment_max_s: float = 12.0
    burst_probability: float = 0.85
    burst_max_samples: int = 8
    burst_margin_s: float = 1.0
    stop_probability: float = 0.25
    obstacle_probability: float = 0.35
    transition_max_s: float = 0.6
    force_noise_n: float = 0.4
    step_noise_mm: float = 6.0
    distance_noise_m: float = 0.005

    def __post_init__(self) -> None:
        if self.period_s <= 0 or self.segments < 1 or self.burst_max_samples < 1:
            raise CampaignConfigError("period_s, segments and burst_max_samples must be positive")
        if not 0 < self.segment_min_s <= self.segment_max_s:
            raise CampaignConfigError("need 0 < segment_min_s <= segment_max_s")

    def samples(self, seconds: float) -> int:
        """Whole samples in ``seconds`` (rounded)."""
        return round(seconds / self.period_s)


@dataclass(frozen=True, slots=True)
class Burst:
    """A misoperation: samples [start, end) whose inputs contradict ``intention``."""

    start: int
    end: int
    kind: BurstKind
    intention: int
    since_change_s: float

    def length_s(self, period_s: float) -> float:
        """Burst duration [s]."""
        return (self.end - self.start) * period_s


@dataclass(frozen=True, slots=True)
class Change:
    """A genuine change of intention at sample ``index``; the new segment ends at ``end``."""

    index: int
    end: int
    intention: int
    previous: int


@dataclass(frozen=True, slots=True)
class ObstacleRun:
    """Samples [start, end) with an obstacle approaching."""

    start: int
    end: int
    kind: ObstacleKind


@dataclass(frozen=True, slots=True)
class Session:
    """One seeded operator session: inputs, ground truth and the events to score."""

    seed: int
    period_s: float
    inputs: BatchInputs
    intention: CodeArray
    bursts: tuple[Burst, ...]
    changes: tuple[Change, ...]
    obstacles: tuple[ObstacleRun, ...]

    def __len__(self) -> int:
        return len(self.inputs)

    @property
    def stamps_ns(self) -> npt.NDArray[np.int64]:
        """Sample stamps [ns] from 0."""
        return np.arange(len(self), dtype=np.int64) * round(self.period_s * 1e9)


@dataclass(slots=True)
class _Draft:
    """Clean per-sample channels while a session is being built."""

    fx: list[float] = field(default_factory=list)
    fy: list[float] = field(default_factory=list)
    fz: list[float] = field(default_factory=list)
    step: list[float] = field(default_factory=list)
    intention: list[int] = field(default_factory=list)


def _pattern(
    rng: np.random.Generator, intention: int, step_mm: float
) -> tuple[float, float, float, float]:
    """Nominal (fx, fy, fz, step) of a segment with the given intention."""
    if intention == MOVE:
        return rng.uniform(9.0, 15.0), rng.uniform(-5.0, 5.0), 0.0, rng.uniform(*LEGS_APART_MM)
    if intention == OPERATE_ARM:
        magnitude = rng.uniform(8.0, 15.0)
        angle = math.radians(rng.uniform(35.0, 90.0))
        sign_x = 1.0 if rng.random() < 0.7 else -1.0
        sign_z = 1.0 if rng.random() < 0.5 else -1.0
        fx = sign_x * magnitude * math.cos(angle)
        return fx, 0.0, sign_z * magnitude * math.sin(angle), rng.uniform(*LEGS_TOGETHER_MM)
    return 0.0, 0.0, 0.0, step_mm


def _next_intention(rng: np.random.Generator, previous: int, stop_probability: float) -> int:
    if previous == STOP:
        return MOVE if rng.random() < 0.5 else OPERATE_ARM
    if rng.random() < stop_probability:
        return STOP
    return OPERATE_ARM if previous == MOVE else MOVE


def _append_segment(
    draft: _Draft,
    rng: np.random.Generator,
    config: CampaignConfig,
    intention: int,
    length: int,
) -> tuple[float, float, float, float]:
    """Ramp from the previous pattern into a new one, then hold it; returns the pattern."""
    old = (
        (draft.fx[-1], draft.fy[-1], draft.fz[-1], draft.step[-1])
        if draft.fx
        else (0.0, 0.0, 0.0, rng.uniform(*LEGS_TOGETHER_MM))
    )
    new = _pattern(rng, intention, old[3])
    ramp = min(length, config.samples(rng.uniform(0.0, config.transition_max_s)))
    step_switch = int(rng.integers(0, ramp + 1))
    for k in range(length):
        frac = (k + 1) / (ramp + 1) if k < ramp else 1.0
        draft.fx.append(old[0] + (new[0] - old[0]) * frac)
        draft.fy.append(old[1] + (new[1] - old[1]) * frac)
        draft.fz.append(old[2] + (new[2] - old[2]) * frac)
        draft.step.append(old[3] if k < step_switch else new[3])
        draft.intention.append(intention)
    return new


def _burst(
    draft: _Draft,
    rng: np.random.Generator,
    config: CampaignConfig,
    seg_start: int,
    seg_end: int,
) -> Burst | None:
    """Overwrite one burst into the segment [seg_start, seg_end) if it fits."""
    margin = config.samples(config.burst_margin_s)
    length = int(rng.integers(1, config.burst_max_samples + 1))
    first, last = seg_start + margin, seg_end - margin - length
    if last < first:
        return None
    start = int(rng.integers(first, last + 1))
    intention = draft.intention[seg_start]
    own = "foot_slip" if intention == OPERATE_ARM else "legs_closing"
    kinds: tuple[BurstKind, ...] = (own, "sideways_push", "greet")  # type: ignore[assignment]
    kind = kinds[int(rng.integers(0, 3))]
    crossed = LEGS_APART_MM if intention == OPERATE_ARM else LEGS_TOGETHER_MM
    step = rng.uniform(*crossed)
    side = 1.0 if rng.random() < 0.5 else -1.0
    lateral = side * (rng.uniform(5.0, 12.0) if kind == "sideways_push" else rng.uniform(2.0, 5.0))
    scale = rng.uniform(0.7, 1.0) if kind == "greet" else 1.0
    for k in range(start, start + length):
        draft.step[k] = step
        if kind in ("sideways_push", "greet"):
            draft.fx[k] *= scale
            draft.fz[k] *= scale
            draft.fy[k] = draft.fy[k] * scale + lateral
    since = (start - seg_start) * config.period_s
    return Burst(start, start + length, kind, intention, since)


def _obstacle(
    rng: np.random.Generator, config: CampaignConfig, intention: int, start: int, end: int
) -> tuple[ObstacleRun, FloatArray, FloatArray] | None:
    """An approaching obstacle in [start', end) with its clean distance and velocity."""
    kind: ObstacleKind = "fixed" if intention == MOVE and rng.random() < 0.5 else "moving"
    speed = rng.uniform(0.10, 0.25) if kind == "fixed" else rng.uniform(0.3, 0.6)
    begin = start + int(rng.integers(0, max(1, (end - start) // 2)))
    t_s = np.arange(end - begin, dtype=np.float64) * config.period_s
    distance = np.maximum(rng.uniform(1.5, 2.5) - speed * t_s, 0.1)
    velocity = np.where(distance > 0.1, speed, 0.0)
    return ObstacleRun(begin, end, kind), distance, velocity


def generate_session(seed: int, config: CampaignConfig | None = None) -> Session:
    """The session of ``seed``: deterministic, independent of any other seed."""
    cfg = config or CampaignConfig()
    rng = np.random.default_rng(seed)
    draft = _Draft()
    changes: list[Change] = []
    bursts: list[Burst] = []
    spans: list[tuple[int, int, int]] = []
    intention = STOP
    for index in range(cfg.segments):
        previous = intention
        intention = STOP if index == 0 else _next_intention(rng, previous, cfg.stop_probability)
        seconds = rng.uniform(cfg.segment_min_s, cfg.segment_max_s) if index else 2.0
        start, length = len(draft.fx), max(1, cfg.samples(seconds))
        _append_segment(draft, rng, cfg, intention, length)
        spans.append((start, start + length, intention))
        if index:
            changes.append(Change(start, start + length, intention, previous))
    n = len(draft.fx)
    distance = np.full(n, math.inf)
    velocity = np.zeros(n)
    obstacles: list[ObstacleRun] = []
    for start, end, seg_intention in spans:
        if seg_intention == STOP:
            continue
        if rng.random() < cfg.burst_probability:
            burst = _burst(draft, rng, cfg, start, end)
            if burst is not None:
                bursts.append(burst)
        if rng.random() < cfg.obstacle_probability:
            found = _obstacle(rng, cfg, seg_intention, start, end)
            if found is not None:
                run, d, v = found
                distance[run.start : run.end] = d
                velocity[run.start : run.end] = v
                obstacles.append(run)
    inputs = _noisy_inputs(rng, cfg, draft, distance, velocity)
    intentions = np.asarray(draft.intention, dtype=np.uint8)
    return Session(
        seed, cfg.period_s, inputs, intentions, tuple(bursts), tuple(changes), tuple(obstacles)
    )


def _noisy_inputs(
    rng: np.random.Generator,
    cfg: CampaignConfig,
    draft: _Draft,
    distance: FloatArray,
    velocity: FloatArray,
) -> BatchInputs:
    n = len(draft.fx)
    noise = rng.normal(0.0, 1.0, size=(5, n))
    near = np.isfinite(distance)
    noisy_distance = distance.copy()
    noisy_distance[near] = np.maximum(0.0, distance[near] + cfg.distance_noise_m * noise[4][near])
    return BatchInputs(
        fx_n=np.asarray(draft.fx) + cfg.force_noise_n * noise[0],
        fy_n=np.asarray(draft.fy) + cfg.force_noise_n * noise[1],
        fz_n=np.asarray(draft.fz) + cfg.force_noise_n * noise[2],
        step_length_mm=np.maximum(0.0, np.asarray(draft.step) + cfg.step_noise_mm * noise[3]),
        distance_m=noisy_distance,
        velocity_mps=velocity,
    )


def generate_campaign(seeds: list[int], config: CampaignConfig | None = None) -> list[Session]:
    """One session per seed, in order."""
    return [generate_session(seed, config) for seed in seeds]
