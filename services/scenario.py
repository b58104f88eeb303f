"""Scripted operator sessions: one format played by every simulated device.

A scenario is a list of timed segments. Each segment says what the operator's inputs do
(force vector [N], step length [mm], an obstacle ahead) and what the operator *meant*
(the original intention, and whether the segment is a misoperation). The estimator's
offline tests, the simulated Leptrino sensor, the simulated camera and the simulated
follower all read the same file, so a scenario means the same thing everywhere.

Values inside a segment are constant or ramp linearly from the ``*_n``/``*_mm``/``*_m``
start value to the optional ``*_end`` value. Noise is Gaussian (standard deviation) plus
an optional sinusoidal tremor on the force, drawn from a caller-supplied seeded RNG so
that runs are reproducible. This module is pure: no I/O beyond :func:`load_scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.messages import Behavior

# What an operator can mean: the three behaviors without the avoidance variants (those are
# the estimator's reaction to risk, not an intention).
Intention = Literal[Behavior.MOVE, Behavior.OPERATE_ARM, Behavior.STOP]


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ObstacleSegment(_Strict):
    """An obstacle straight ahead of the follower, as the distance sensors would see it."""

    distance_m: float = Field(gt=0, description="Distance at the segment start [m]")
    distance_end_m: float | None = Field(
        default=None, gt=0, description="Distance at the segment end [m]; default constant"
    )
    velocity_mps: float | None = Field(
        default=None,
        description="Approach velocity [m/s], positive when closing; default from the ramp",
    )


class Segment(_Strict):
    """One stretch of operator input with constant or linearly ramping values."""

    label: str = Field(description="What the inputs express, e.g. 'operate_arm', 'foot_slip'")
    duration_s: float = Field(gt=0, description="Length of the segment [s]")
    intention: Intention = Field(description="The operator's original intention")
    misoperation: bool = Field(default=False, description="True when inputs contradict intent")
    force_n: tuple[float, float, float] = Field(description="Grip force fx, fy, fz [N] at start")
    force_end_n: tuple[float, float, float] | None = Field(
        default=None, description="Grip force at the segment end [N]; default constant"
    )
    step_length_mm: float = Field(ge=0, description="Distance between the toe markers [mm]")
    step_length_end_mm: float | None = Field(
        default=None, ge=0, description="Step length at the segment end [mm]; default constant"
    )
    obstacle: ObstacleSegment | None = Field(
        default=None, description="Obstacle ahead during the segment; none means nothing in range"
    )


class Noise(_Strict):
    """Measurement noise added on playback."""

    force_n: float = Field(default=0.0, ge=0, description="Force noise standard deviation [N]")
    step_length_mm: float = Field(default=0.0, ge=0, description="Step length noise std [mm]")
    distance_m: float = Field(default=0.0, ge=0, description="Distance noise std [m]")
    tremor_n: float = Field(default=0.0, ge=0, description="Force tremor amplitude [N]")
    tremor_hz: float = Field(default=8.0, gt=0, description="Force tremor frequency [Hz]")


class Pose(_Strict):
    x_m: float = Field(default=0.0, description="Position x [m]")
    y_m: float = Field(default=0.0, description="Position y [m]")
    heading_rad: float = Field(default=0.0, description="Heading, 0 along +x [rad]")


class Wall(_Strict):
    x0_m: float = Field(description="Wall start x [m]")
    y0_m: float = Field(description="Wall start y [m]")
    x1_m: float = Field(description="Wall end x [m]")
    y1_m: float = Field(description="Wall end y [m]")


class Box(_Strict):
    x_m: float = Field(description="Box centre x [m]")
    y_m: float = Field(description="Box centre y [m]")
    width_m: float = Field(gt=0, description="Extent along x [m]")
    depth_m: float = Field(gt=0, description="Extent along y [m]")


class Mover(_Strict):
    """A moving round obstacle, e.g. a walking person, on a straight path."""

    x_m: float = Field(description="Start x [m]")
    y_m: float = Field(description="Start y [m]")
    vx_mps: float = Field(default=0.0, description="Velocity x [m/s]")
    vy_mps: float = Field(default=0.0, description="Velocity y [m/s]")
    radius_m: float = Field(default=0.25, gt=0, description="Radius [m]")
    start_s: float = Field(default=0.0, ge=0, description="Time it starts moving [s]")


class World(_Strict):
    """The 2-D world the simulated follower drives in."""

    robot_start: Pose = Field(default_factory=Pose, description="Initial robot pose")
    walls: tuple[Wall, ...] = Field(default=(), description="Line-segment walls")
    boxes: tuple[Box, ...] = Field(default=(), description="Axis-aligned boxes")
    movers: tuple[Mover, ...] = Field(default=(), description="Moving round obstacles")


class Scenario(_Strict):
    """A scripted operator session."""

    name: str = Field(description="Short identifier")
    description: str = Field(default="", description="What happens and why")
    segments: tuple[Segment, ...] = Field(min_length=1, description="Timed segments, in order")
    noise: Noise = Field(default_factory=Noise, description="Playback noise")
    world: World | None = Field(default=None, description="World for the simulated follower")
    loop: bool = Field(default=False, description="Restart from the first segment at the end")

    @model_validator(mode="after")
    def _positive_duration(self) -> Scenario:
        if self.duration_s <= 0:
            raise ValueError("scenario has zero duration")
        return self

    @property
    def duration_s(self) -> float:
        return math.fsum(s.duration_s for s in self.segments)


@dataclass(frozen=True, slots=True)
class OperatorInputs:
    """What the leader devices and the follower's sensors see at one instant."""

    t_s: float
    force_n: tuple[float, float, float]
    step_length_mm: float
    obstacle_distance_m: float | None
    obstacle_velocity_mps: float
    intention: Intention
    misoperation: bool
    segment_index: int
    label: str


class ScenarioError(ValueError):
    """A scenario file that cannot be read or does not validate."""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file."""
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        return Scenario.model_validate(raw)
    except (OSError, yaml.YAMLError, ValueError) as exc:
        raise ScenarioError(f"{path}: {exc}") from exc


def _lerp(a: float, b: float | None, frac: float) -> float:
    return a if b is None else a + (b - a) * frac


def _locate(scenario: Scenario, t_s: float) -> tuple[int, float]:
    """Segment index and time into it; past the end holds the last segment (or loops)."""
    total = scenario.duration_s
    if scenario.loop:
        t_s = t_s % total
    t_s = max(t_s, 0.0)
    start = 0.0
    for i, seg in enumerate(scenario.segments):
        if t_s < start + seg.duration_s:
            return i, t_s - start
        start += seg.duration_s
    last = len(scenario.segments) - 1
    return last, scenario.segments[last].duration_s


def inputs_at(scenario: Scenario, t_s: float) -> OperatorInputs:
    """The noise-free operator inputs at time ``t_s`` [s] since the scenario start."""
    index, into_s = _locate(scenario, t_s)
    seg = scenario.segments[index]
    frac = into_s / seg.duration_s
    end = seg.force_end_n or seg.force_n
    force = (
        _lerp(seg.force_n[0], end[0], frac),
        _lerp(seg.force_n[1], end[1], frac),
        _lerp(seg.force_n[2], end[2], frac),
    )
    distance: float | None = None
    velocity = 0.0
    if seg.obstacle is not None:
        ob = seg.obstacle
        distance = _lerp(ob.distance_m, ob.distance_end_m, frac)
        ramp_velocity = (
            0.0
            if ob.distance_end_m is None
            else (ob.distance_m - ob.distance_end_m) / seg.duration_s
        )
        velocity = ob.velocity_mps if ob.velocity_mps is not None else ramp_velocity
    return OperatorInputs(
        t_s=t_s,
        force_n=force,
        step_length_mm=_lerp(seg.step_length_mm, seg.step_length_end_mm, frac),
        obstacle_distance_m=distance,
        obstacle_velocity_mps=velocity,
        intention=seg.intention,
        misoperation=seg.misoperation,
        segment_index=index,
        label=seg.label,
    )


def noisy_inputs_at(scenario: Scenario, t_s: float, rng: np.random.Generator) -> OperatorInputs:
    """Inputs at ``t_s`` with the scenario's noise and tremor applied."""
    clean = inputs_at(scenario, t_s)
    noise = scenario.noise
    tremor = noise.tremor_n * math.sin(2.0 * math.pi * noise.tremor_hz * t_s)
    jitter = rng.normal(0.0, 1.0, size=5)
    force = tuple(
        f + noise.force_n * float(j) + tremor
        for f, j in zip(clean.force_n, jitter[:3], strict=True)
    )
    step = max(0.0, clean.step_length_mm + noise.step_length_mm * float(jitter[3]))
    distance = clean.obstacle_distance_m
    if distance is not None:
        distance = max(0.0, distance + noise.distance_m * float(jitter[4]))
    return OperatorInputs(
        t_s=clean.t_s,
        force_n=(force[0], force[1], force[2]),
        step_length_mm=step,
        obstacle_distance_m=distance,
        obstacle_velocity_mps=clean.obstacle_velocity_mps,
        intention=clean.intention,
        misoperation=clean.misoperation,
        segment_index=clean.segment_index,
        label=clean.label,
    )


def loop_phase_s(scenario: Scenario, wall_ns: int) -> float:
    """Where a looping scenario stands at Unix time ``wall_ns`` [s into the loop].

    Loops are aligned to the Unix epoch, so simulated devices started at different moments
    (each its own process or container) that begin their scenario clocks here all play the
    same moment of the session. A scenario that does not loop starts at 0.
    """
    return (wall_ns / 1e9) % scenario.duration_s if scenario.loop else 0.0


def sample(scenario: Scenario, period_s: float, seed: int | None = 0) -> Iterator[OperatorInputs]:
    """Inputs every ``period_s`` from t = 0 to the end; ``seed=None`` gives noise-free values."""
    rng = np.random.default_rng(seed) if seed is not None else None
    count = round(scenario.duration_s / period_s)
    for k in range(count):
        t_s = k * period_s
        yield inputs_at(scenario, t_s) if rng is None else noisy_inputs_at(scenario, t_s, rng)
