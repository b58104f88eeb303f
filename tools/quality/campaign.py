"""Seeded operator sessions with misoperation bursts, for measuring the estimator.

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
scenarios (section 5) and four everyday misoperations:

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

All of the above is the family ``held_grip``; ``tools.quality.families`` names and documents
the other families of misoperation physics (``generate_session(seed, family=...)``), each
varying one thing, and is the one home of their names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchInputs
from tools.quality import families
from tools.quality.families import DEFAULT_FAMILY, PHYSICS, FamilyName, Physics

FloatArray = npt.NDArray[np.float64]
CodeArray = npt.NDArray[np.uint8]

# labelled: a misoperation label of a recording (tools.quality.recorded), not generated here.
BurstKind = Literal["foot_slip", "legs_closing", "sideways_push", "greet", "labelled"]
ObstacleKind = Literal["fixed", "moving"]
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
    family: FamilyName = DEFAULT_FAMILY
    # Samples whose inputs were stale (a recording's, tools.quality.recorded): scored as the
    # live service answers them, a stop that resets the history. None: every sample fresh.
    stale: npt.NDArray[np.bool_] | None = None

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


@dataclass(frozen=True, slots=True)
class _Family:
    """The session's family: its physics and its own generator (``families.family_rng``)."""

    name: FamilyName
    physics: Physics
    rng: np.random.Generator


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
    fam: _Family,
) -> int:
    """Ramp from the previous pattern into a new one, then hold it.

    Returns, in a family whose hand lags the feet, the samples from the change until the
    hand holds the new pattern (bursts wait that long more); 0 in held_grip, whose ramp ends
    within the 1 s burst margin.
    """
    old = (
        (draft.fx[-1], draft.fy[-1], draft.fz[-1], draft.step[-1])
        if draft.fx
        else (0.0, 0.0, 0.0, rng.uniform(*LEGS_TOGETHER_MM))
    )
    new = _pattern(rng, intention, old[3])
    ramp = min(length, config.samples(rng.uniform(0.0, config.transition_max_s)))
    step_switch = int(rng.integers(0, ramp + 1))
    hold = lag = 0
    driving = (MOVE, OPERATE_ARM)
    between_driving = intention in driving and bool(draft.intention)
    between_driving = between_driving and draft.intention[-1] in driving
    if fam.physics.slow_ramp:
        ramp = min(length, families.slow_ramp_samples(fam.rng, config.period_s))
        step_switch, lag = 0, ramp
    elif fam.physics.keep_force and between_driving:
        hold = min(length, families.hold_samples(fam.rng, config.period_s))
        step_switch, lag = 0, hold + ramp
    start = old[:3]
    moved = families.drift(old[:3], new[:3]) if hold else np.zeros(3)
    if hold:
        start = (old[0] + moved[0], old[1] + moved[1], old[2] + moved[2])
    for k in range(length):
        if k < hold:
            w = (k + 1) / hold
            draft.fx.append(old[0] + moved[0] * w)
            draft.fy.append(old[1] + moved[1] * w)
            draft.fz.append(old[2] + moved[2] * w)
        else:
            j = k - hold
            frac = (j + 1) / (ramp + 1) if j < ramp else 1.0
            draft.fx.append(start[0] + (new[0] - start[0]) * frac)
            draft.fy.append(start[1] + (new[1] - start[1]) * frac)
            draft.fz.append(start[2] + (new[2] - start[2]) * frac)
        draft.step.append(old[3] if k < step_switch else new[3])
        draft.intention.append(intention)
    return lag


def _burst(
    draft: _Draft,
    rng: np.random.Generator,
    config: CampaignConfig,
    fam: _Family,
    span: Span,
) -> Burst | None:
    """Overwrite one burst into the segment if it fits, from ``span``'s earliest start."""
    _, seg_end, _, first = span
    margin = config.samples(config.burst_margin_s)
    length = int(rng.integers(1, config.burst_max_samples + 1))
    last = seg_end - margin - length
    if last < first:
        return None
    start = int(rng.integers(first, last + 1))
    return _write_burst(draft, rng, config, fam, span, start, length)


def _write_burst(
    draft: _Draft,
    rng: np.random.Generator,
    config: CampaignConfig,
    fam: _Family,
    span: Span,
    start: int,
    length: int,
) -> Burst:
    """The burst of ``length`` samples from ``start``: its kind and inputs, drawn."""
    seg_start, seg_end = span[0], span[1]
    intention = draft.intention[seg_start]
    own = "foot_slip" if intention == OPERATE_ARM else "legs_closing"
    kinds: tuple[BurstKind, ...] = (own, "sideways_push", "greet")  # type: ignore[assignment]
    kind = kinds[int(rng.integers(0, 3))]
    crossed = LEGS_APART_MM if intention == OPERATE_ARM else LEGS_TOGETHER_MM
    step = rng.uniform(*crossed)
    side = 1.0 if rng.random() < 0.5 else -1.0
    lateral = side * (rng.uniform(5.0, 12.0) if kind == "sideways_push" else rng.uniform(2.0, 5.0))
    scale = rng.uniform(0.7, 1.0) if kind == "greet" else 1.0
    if fam.physics.swing:
        kind = "greet"
    for k in range(start, start + length):
        draft.step[k] = step
        if kind in ("sideways_push", "greet") and not fam.physics.swing:
            draft.fx[k] *= scale
            draft.fz[k] *= scale
            draft.fy[k] = draft.fy[k] * scale + lateral
    _family_force(draft, config, fam, start, length, seg_end)
    since = (start - seg_start) * config.period_s
    return Burst(start, start + length, kind, intention, since)


def _family_force(
    draft: _Draft, config: CampaignConfig, fam: _Family, start: int, length: int, seg_end: int
) -> None:
    """What the family's hand does to the force of the burst [start, start + length)."""
    physics, period = fam.physics, config.period_s
    if physics.unload:
        room = seg_end - start - length
        for i, factor in enumerate(families.unload_factors(fam.rng, length, room, period)):
            draft.fx[start + i] *= factor
            draft.fy[start + i] *= factor
            draft.fz[start + i] *= factor
    if physics.jolt:
        offsets = families.jolt_offsets(fam.rng, length)
        for i in range(offsets.shape[1]):
            draft.fx[start + i] += offsets[0, i]
            draft.fy[start + i] += offsets[1, i]
            draft.fz[start + i] += offsets[2, i]
    if physics.swing:
        scale, lateral = families.swing(fam.rng, length, period)
        for i in range(length):
            draft.fx[start + i] *= scale
            draft.fz[start + i] *= scale
            draft.fy[start + i] = draft.fy[start + i] * scale + lateral[i]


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


# start, end (samples) and intention of one segment, and the earliest sample a burst may start
Span = tuple[int, int, int, int]


def _segments(
    rng: np.random.Generator, cfg: CampaignConfig, draft: _Draft, fam: _Family
) -> tuple[list[Span], list[Change]]:
    """The session's segments drawn into ``draft``; 2 s of stop first."""
    spans: list[Span] = []
    changes: list[Change] = []
    intention = STOP
    for index in range(cfg.segments):
        previous = intention
        intention = STOP if index == 0 else _next_intention(rng, previous, cfg.stop_probability)
        seconds = rng.uniform(cfg.segment_min_s, cfg.segment_max_s) if index else 2.0
        start, length = len(draft.fx), max(1, cfg.samples(seconds))
        lag = _append_segment(draft, rng, cfg, intention, length, fam)
        margin = cfg.samples(
            cfg.burst_margin_s if fam.physics.start_margin_s is None else fam.physics.start_margin_s
        )
        spans.append((start, start + length, intention, start + margin + lag))
        if index:
            changes.append(Change(start, start + length, intention, previous))
    return spans, changes


@dataclass(slots=True)
class _Events:
    """The bursts and obstacle runs drawn over a session's segments."""

    distance: FloatArray
    velocity: FloatArray
    bursts: list[Burst] = field(default_factory=list)
    obstacles: list[ObstacleRun] = field(default_factory=list)


def _second_burst(
    draft: _Draft, cfg: CampaignConfig, fam: _Family, span: Span, first: Burst
) -> Burst | None:
    """early_and_back_to_back: maybe a second burst after ``first``, drawn by the family."""
    if fam.rng.random() >= fam.physics.second_burst_probability:
        return None
    start = first.end + families.gap_samples(fam.rng, cfg.period_s)
    length = int(fam.rng.integers(1, cfg.burst_max_samples + 1))
    if start + length > span[1] - cfg.samples(cfg.burst_margin_s):
        return None
    return _write_burst(draft, fam.rng, cfg, fam, span, start, length)


def _events(
    rng: np.random.Generator, cfg: CampaignConfig, draft: _Draft, spans: list[Span], fam: _Family
) -> _Events:
    """Per driving segment, maybe bursts (drawn into ``draft``) and maybe an obstacle run."""
    n = len(draft.fx)
    events = _Events(np.full(n, math.inf), np.zeros(n))
    for span in spans:
        start, end, intention, _ = span
        if intention == STOP:
            continue
        if rng.random() < cfg.burst_probability:
            burst = _burst(draft, rng, cfg, fam, span)
            if burst is not None:
                events.bursts.append(burst)
                if fam.physics.second_burst_probability > 0:
                    second = _second_burst(draft, cfg, fam, span, burst)
                    if second is not None:
                        events.bursts.append(second)
        if rng.random() < cfg.obstacle_probability:
            found = _obstacle(rng, cfg, intention, start, end)
            if found is not None:
                run, d, v = found
                events.distance[run.start : run.end] = d
                events.velocity[run.start : run.end] = v
                events.obstacles.append(run)
    return events


def generate_session(
    seed: int, config: CampaignConfig | None = None, family: FamilyName = DEFAULT_FAMILY
) -> Session:
    """The session of (``family``, ``seed``): deterministic, independent of any other seed."""
    if family not in PHYSICS:
        families.parse_families(family)  # raises UnknownFamilyError naming the choices
    cfg = config or CampaignConfig()
    rng = np.random.default_rng(seed)
    fam = _Family(family, PHYSICS[family], families.family_rng(family, seed))
    draft = _Draft()
    spans, changes = _segments(rng, cfg, draft, fam)
    ev = _events(rng, cfg, draft, spans, fam)
    force_noise_n = families.noise_sigma_n(fam.rng, fam.physics, cfg.force_noise_n)
    inputs = _noisy_inputs(rng, cfg, draft, ev.distance, ev.velocity, force_noise_n)
    intentions = np.asarray(draft.intention, dtype=np.uint8)
    return Session(
        seed,
        cfg.period_s,
        inputs,
        intentions,
        tuple(ev.bursts),
        tuple(changes),
        tuple(ev.obstacles),
        family,
    )


def _noisy_inputs(
    rng: np.random.Generator,
    cfg: CampaignConfig,
    draft: _Draft,
    distance: FloatArray,
    velocity: FloatArray,
    force_noise_n: float,
) -> BatchInputs:
    n = len(draft.fx)
    noise = rng.normal(0.0, 1.0, size=(5, n))
    near = np.isfinite(distance)
    noisy_distance = distance.copy()
    noisy_distance[near] = np.maximum(0.0, distance[near] + cfg.distance_noise_m * noise[4][near])
    return BatchInputs(
        fx_n=np.asarray(draft.fx, dtype=np.float64) + force_noise_n * noise[0],
        fy_n=np.asarray(draft.fy, dtype=np.float64) + force_noise_n * noise[1],
        fz_n=np.asarray(draft.fz, dtype=np.float64) + force_noise_n * noise[2],
        step_length_mm=np.maximum(0.0, np.asarray(draft.step) + cfg.step_noise_mm * noise[3]),
        distance_m=noisy_distance,
        velocity_mps=velocity,
    )


def generate_campaign(
    seeds: list[int], config: CampaignConfig | None = None, family: FamilyName = DEFAULT_FAMILY
) -> list[Session]:
    """One session of ``family`` per seed, in order."""
    return [generate_session(seed, config, family) for seed in seeds]
