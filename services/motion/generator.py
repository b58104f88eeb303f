"""The motion generator: an estimated behavior plus sensor values in, motor set-points out.

The paper (Fig. 2) places a "motion generator" between the intention estimator and the
follower robot and leaves its details out. This module is our version of it. It is pure:
time arrives as ``now_ns``, state is an explicit :class:`GeneratorState`, nothing is read from
the environment.

Frames and signs
    Robot frame: x forward, y to the left, yaw rate positive counter-clockwise (a left turn).
    Grip force fx > 0 pushes forward, fy > 0 pushes to the operator's left, fz > 0 pulls up.

Axes and the model per behavior (Table 2 of the paper names the five behaviors)
    ``move``
        forward speed v = shape(fx), turn rate w = shape(fy), where
        shape(f) = gain * sign(f) * (|f| - dead band) for |f| > dead band, else 0, then clipped
        to the axis limit. Arm and lift are held (ramped to 0). Outriggers are retracted and
        the wheels are held until they are (see "Outrigger interlock").
    ``avoid_during_movement``
        as ``move``, scaled by s = max(min_risk_scale, 1 - risk) with risk the estimate's
        degree of risk clipped to [0, 1]; a sensor whose obstacle is closer than
        ``risk_distance_m`` blocks motion toward it (front: v <= 0, back: v >= 0,
        left: w <= 0, right: w >= 0), so backing off and turning away stay possible.
    ``operate_arm``
        wheels ramp to 0; outriggers deploy; arm extension speed = shape(fx) and lift speed
        = shape(fz) with their own gains and limits, the arm only once the outriggers are
        deployed.
    ``avoid_during_arm_operation``
        wheels 0, lift 0, arm extension speed clipped to <= 0 (retracting allowed).
    ``stop``, or an estimate older than ``estimate_max_age_s``, stamped more than
    ``clock_tolerance_s`` ahead of now (a wrong clock), or none yet
        every speed 0; outriggers keep their last command (retracting them under a load is
        what they are there to prevent).

Keep-out distance
    In ``move`` too, a sensor closer than ``keep_out_m`` blocks motion toward it, with the
    same direction rules. Without it, a robot stopped by the TTC rule in front of a static
    obstacle resumes (the approach velocity falls to 0), is stopped again, and so creeps up
    to the obstacle asymptotically while the estimator's history still says ``move``.

Time-to-collision stop
    For each sensor with an obstacle approaching (approach velocity > 0, positive when
    closing), TTC = distance / approach velocity [s]. When the smallest TTC is below
    ``ttc_stop_s`` every axis stops. This is checked in ``move`` as well as in
    ``avoid_during_movement``: the estimator's history filter may hold ``move`` for a while
    after the risk rises, and a hard stop must not wait for it.

Ramps
    Every axis is rate limited: |dv/dt| <= forward_accel_mps2, |dw/dt| <= turn_accel_radps2,
    arm and lift <= their own limits [m/s^2]. The emergency cases (stop, stale estimate, TTC
    stop) brake the wheels at ``emergency_decel_mps2`` / ``emergency_turn_decel_radps2``
    instead, and stop arm and lift at once: they are slow axes (tens of mm/s) whose steppers
    can stop within one step. A ramp never lets an emergency case *accelerate*.
    The step dt is clamped to ``max_step_s`` so that a pause in calls cannot produce a jump.

Wheel speeds
    left = v - w * track / 2, right = v + w * track / 2 [m/s], track = the 200 mm footprint
    width of Table 1. If either exceeds ``max_wheel_speed_mps`` both are scaled by the same
    factor, which keeps the curvature.

Outrigger interlock
    The generator cannot see the outriggers directly. The arm moves only once they are
    deployed: when the caller passes ``outriggers_deployed`` (the follower's fresh report) that
    report decides, otherwise ``outrigger_travel_s`` must have passed since the generator
    first commanded "deploy". The wheels move only once they are retracted: the travel time
    must have passed since "retract" was commanded and the follower must not report them
    deployed (the report is a bool, so "not deployed" may still mean moving).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from schemas.freshness import DEFAULT_CLOCK_TOLERANCE_S, Freshness
from schemas.messages import Behavior

SensorPosition = Literal["front", "back", "left", "right"]
Outrigger = Literal["retract", "deploy"]
EMERGENCY_REASONS = ("stop", "estimate_stale", "ttc_stop")

_NS_PER_S = 1_000_000_000


class MotionError(ValueError):
    """Base class of the generator's errors."""


class UnknownBehaviorError(MotionError):
    """An estimate names a behavior the generator does not know."""


class MotionParams(BaseModel):
    """Tuning of the motion generator (all limits are magnitudes, > 0)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    dead_band_n: float = Field(default=2.0, ge=0, description="Force dead band [N]")
    forward_gain_mps_per_n: float = Field(
        default=0.02, gt=0, description="Forward speed per newton of fx beyond the dead band"
    )
    turn_gain_radps_per_n: float = Field(
        default=0.08, gt=0, description="Turn rate per newton of fy beyond the dead band"
    )
    arm_gain_mps_per_n: float = Field(
        default=0.002, gt=0, description="Arm extension speed per newton of fx [m/s/N]"
    )
    lift_gain_mps_per_n: float = Field(
        default=0.002, gt=0, description="Lift speed per newton of fz [m/s/N]"
    )
    max_forward_mps: float = Field(default=0.3, gt=0, description="Forward speed limit [m/s]")
    max_turn_radps: float = Field(default=1.0, gt=0, description="Turn rate limit [rad/s]")
    max_wheel_speed_mps: float = Field(default=0.4, gt=0, description="Wheel speed limit [m/s]")
    max_arm_mps: float = Field(default=0.03, gt=0, description="Arm extension speed limit [m/s]")
    max_lift_mps: float = Field(default=0.03, gt=0, description="Lift speed limit [m/s]")
    forward_accel_mps2: float = Field(default=0.5, gt=0, description="Forward accel limit")
    turn_accel_radps2: float = Field(default=2.0, gt=0, description="Turn accel [rad/s^2]")
    arm_accel_mps2: float = Field(default=0.1, gt=0, description="Arm accel limit [m/s^2]")
    lift_accel_mps2: float = Field(default=0.1, gt=0, description="Lift accel limit [m/s^2]")
    emergency_decel_mps2: float = Field(
        default=2.0, gt=0, description="Forward deceleration in emergency stops [m/s^2]"
    )
    emergency_turn_decel_radps2: float = Field(
        default=8.0, gt=0, description="Turn deceleration in emergency stops [rad/s^2]"
    )
    track_width_m: float = Field(
        default=0.200, gt=0, description="Wheel track; the footprint width of Table 1 [m]"
    )
    risk_distance_m: float = Field(
        default=0.6, gt=0, description="A sensor closer than this blocks motion toward it [m]"
    )
    keep_out_m: float = Field(
        default=0.15,
        ge=0,
        description="In every driving behavior, a sensor closer than this blocks motion "
        "toward it [m]",
    )
    min_risk_scale: float = Field(
        default=0.25, ge=0, le=1, description="Speed scale at the highest degree of risk"
    )
    ttc_stop_s: float = Field(
        default=1.0, gt=0, description="Full stop below this time-to-collision [s]"
    )
    estimate_max_age_s: float = Field(
        default=0.5, gt=0, description="An estimate older than this stops everything [s]"
    )
    force_max_age_s: float = Field(
        default=0.2, gt=0, description="A force sample older than this counts as zero [s]"
    )
    obstacles_max_age_s: float = Field(
        default=0.3, gt=0, description="Obstacle data older than this is ignored [s]"
    )
    command_deadline_s: float = Field(
        default=0.1, gt=0, description="A command is valid for this long after its stamp [s]"
    )
    clock_tolerance_s: float = Field(
        default=DEFAULT_CLOCK_TOLERANCE_S,
        ge=0,
        description="An input stamped further ahead than this counts as stale (a wrong clock) [s]",
    )
    outrigger_travel_s: float = Field(
        default=1.5, gt=0, description="Assumed outrigger deploy/retract time [s]"
    )
    max_step_s: float = Field(
        default=0.1, gt=0, description="Longest dt one step may integrate a ramp over [s]"
    )


@dataclass(frozen=True, slots=True)
class EstimateView:
    """The parts of an IntentionEstimate the generator uses."""

    behavior: str
    risk: float
    stamp_ns: int


@dataclass(frozen=True, slots=True)
class ForceView:
    """Grip force [N] with its stamp."""

    fx_n: float
    fy_n: float
    fz_n: float
    stamp_ns: int


@dataclass(frozen=True, slots=True)
class SensorObstacle:
    """One distance sensor's obstacle: ``distance_m`` None means nothing in range."""

    position: SensorPosition
    distance_m: float | None
    approach_velocity_mps: float = 0.0


@dataclass(frozen=True, slots=True)
class ObstaclesView:
    """All sensors' obstacles at one stamp."""

    sensors: tuple[SensorObstacle, ...]
    stamp_ns: int


@dataclass(frozen=True, slots=True)
class GeneratorState:
    """What the generator remembers between steps."""

    forward_mps: float = 0.0
    turn_radps: float = 0.0
    arm_mps: float = 0.0
    lift_mps: float = 0.0
    outrigger: Outrigger = "retract"
    # When the outrigger command last changed; None: settled (the boot state is retracted).
    outrigger_moving_since_ns: int | None = None
    last_ns: int | None = None


@dataclass(frozen=True, slots=True)
class MotionSetpoint:
    """One command for the follower, with why it is what it is."""

    left_mps: float
    right_mps: float
    forward_mps: float
    turn_radps: float
    lift_mps: float
    arm_mps: float
    outrigger: Outrigger
    behavior: Behavior
    stamp_ns: int
    deadline_ns: int
    estimate_stale: bool
    ttc_stop: bool
    min_ttc_s: float | None
    blocked: tuple[SensorPosition, ...]
    risk_scale: float
    arm_interlocked: bool
    wheels_interlocked: bool

    @property
    def emergency(self) -> bool:
        """True when the set-point was braked as an emergency (stop, stale, TTC)."""
        return self.behavior is Behavior.STOP or self.estimate_stale or self.ttc_stop

    @property
    def emergency_stop(self) -> bool:
        """True when the firmware is asked for a hard stop: a stale estimate or a TTC stop.

        A plain ``stop`` behavior is not one: it brakes on the emergency ramp only.
        """
        return self.estimate_stale or self.ttc_stop


@dataclass(frozen=True, slots=True)
class _Targets:
    forward_mps: float = 0.0
    turn_radps: float = 0.0
    arm_mps: float = 0.0
    lift_mps: float = 0.0


def shape_force(force_n: float, dead_band_n: float, gain: float, limit: float) -> float:
    """Dead band, gain and symmetric limit: the force-to-speed map of every axis."""
    excess = abs(force_n) - dead_band_n
    if excess <= 0.0:
        return 0.0
    return math.copysign(min(gain * excess, limit), force_n)


def ramp(current: float, target: float, rate: float, dt_s: float) -> float:
    """Move ``current`` toward ``target`` by at most ``rate * dt_s``."""
    step = rate * dt_s
    return current + max(-step, min(step, target - current))


def wheel_speeds(
    forward_mps: float, turn_radps: float, track_m: float, max_wheel_mps: float
) -> tuple[float, float]:
    """Differential-drive inverse kinematics with a curvature-preserving wheel limit."""
    half = turn_radps * track_m / 2.0
    left, right = forward_mps - half, forward_mps + half
    peak = max(abs(left), abs(right))
    if peak > max_wheel_mps:
        scale = max_wheel_mps / peak
        left, right = left * scale, right * scale
    return left, right


def min_time_to_collision_s(obstacles: ObstaclesView | None) -> float | None:
    """Smallest distance / approach velocity over sensors whose obstacle is closing."""
    if obstacles is None:
        return None
    ttcs = [
        s.distance_m / s.approach_velocity_mps
        for s in obstacles.sensors
        if s.distance_m is not None and s.approach_velocity_mps > 0.0
    ]
    return min(ttcs) if ttcs else None


def blocked_sensors(
    obstacles: ObstaclesView | None, risk_distance_m: float
) -> tuple[SensorPosition, ...]:
    """Sensors whose obstacle is close enough to forbid motion toward it."""
    if obstacles is None:
        return ()
    return tuple(
        s.position
        for s in obstacles.sensors
        if s.distance_m is not None and s.distance_m < risk_distance_m
    )


def _age_ok(stamp_ns: int, now_ns: int, max_age_s: float, p: MotionParams) -> bool:
    """Fresh by the one rule every consumer applies (schemas/freshness.py)."""
    return Freshness(max_age_s, p.clock_tolerance_s).is_fresh(stamp_ns, now_ns)


def _fresh_force(force: ForceView | None, now_ns: int, p: MotionParams) -> ForceView | None:
    if force is None or not _age_ok(force.stamp_ns, now_ns, p.force_max_age_s, p):
        return None
    return force


def _fresh_obstacles(
    obstacles: ObstaclesView | None, now_ns: int, p: MotionParams
) -> ObstaclesView | None:
    if obstacles is None or not _age_ok(obstacles.stamp_ns, now_ns, p.obstacles_max_age_s, p):
        return None
    return obstacles


def _drive_targets(force: ForceView | None, p: MotionParams) -> _Targets:
    if force is None:
        return _Targets()
    return _Targets(
        forward_mps=shape_force(
            force.fx_n, p.dead_band_n, p.forward_gain_mps_per_n, p.max_forward_mps
        ),
        turn_radps=shape_force(
            force.fy_n, p.dead_band_n, p.turn_gain_radps_per_n, p.max_turn_radps
        ),
    )


def _arm_targets(force: ForceView | None, p: MotionParams) -> _Targets:
    if force is None:
        return _Targets()
    return _Targets(
        arm_mps=shape_force(force.fx_n, p.dead_band_n, p.arm_gain_mps_per_n, p.max_arm_mps),
        lift_mps=shape_force(force.fz_n, p.dead_band_n, p.lift_gain_mps_per_n, p.max_lift_mps),
    )


def risk_scale(risk: float, p: MotionParams) -> float:
    """Speed factor in ``avoid_during_movement``: 1 at no risk, ``min_risk_scale`` at risk 1."""
    return max(p.min_risk_scale, 1.0 - min(max(risk, 0.0), 1.0))


def _avoid(targets: _Targets, scale: float, blocked: tuple[SensorPosition, ...]) -> _Targets:
    v, w = targets.forward_mps * scale, targets.turn_radps * scale
    if "front" in blocked:
        v = min(v, 0.0)
    if "back" in blocked:
        v = max(v, 0.0)
    if "left" in blocked:
        w = min(w, 0.0)
    if "right" in blocked:
        w = max(w, 0.0)
    return _Targets(forward_mps=v, turn_radps=w)


def _outrigger_wanted(behavior: Behavior, current: Outrigger) -> Outrigger:
    if behavior in (Behavior.OPERATE_ARM, Behavior.AVOID_DURING_ARM_OPERATION):
        return "deploy"
    if behavior in (Behavior.MOVE, Behavior.AVOID_DURING_MOVEMENT):
        return "retract"
    return current


def _update_outrigger(state: GeneratorState, wanted: Outrigger, now_ns: int) -> GeneratorState:
    if wanted == state.outrigger:
        return state
    return replace(state, outrigger=wanted, outrigger_moving_since_ns=now_ns)


def _outrigger_reached(
    state: GeneratorState, now_ns: int, reported_deployed: bool | None, p: MotionParams
) -> bool:
    """Whether the outriggers are where the state commands them.

    Deployed: the follower's report decides when there is one, else the travel timer.
    Retracted: the report is only a bool (not deployed may still mean moving), so the timer
    must have run out *and* the follower must not report them down.
    """
    since = state.outrigger_moving_since_ns
    timer_done = since is None or now_ns - since >= p.outrigger_travel_s * _NS_PER_S
    if state.outrigger == "deploy":
        return timer_done if reported_deployed is None else reported_deployed
    return timer_done and reported_deployed is not True


def _ramp_normal(state: GeneratorState, t: _Targets, dt_s: float, p: MotionParams) -> _Targets:
    return _Targets(
        forward_mps=ramp(state.forward_mps, t.forward_mps, p.forward_accel_mps2, dt_s),
        turn_radps=ramp(state.turn_radps, t.turn_radps, p.turn_accel_radps2, dt_s),
        arm_mps=ramp(state.arm_mps, t.arm_mps, p.arm_accel_mps2, dt_s),
        lift_mps=ramp(state.lift_mps, t.lift_mps, p.lift_accel_mps2, dt_s),
    )


def _ramp_emergency(state: GeneratorState, dt_s: float, p: MotionParams) -> _Targets:
    return _Targets(
        forward_mps=ramp(state.forward_mps, 0.0, p.emergency_decel_mps2, dt_s),
        turn_radps=ramp(state.turn_radps, 0.0, p.emergency_turn_decel_radps2, dt_s),
    )


def _dt_s(state: GeneratorState, now_ns: int, p: MotionParams) -> float:
    if state.last_ns is None:
        return 0.0
    return min(max(now_ns - state.last_ns, 0) / _NS_PER_S, p.max_step_s)


def _behavior(name: str) -> Behavior:
    try:
        return Behavior(name)
    except ValueError:
        raise UnknownBehaviorError(f"unknown behavior {name!r}") from None


@dataclass(frozen=True, slots=True)
class _Plan:
    behavior: Behavior
    targets: _Targets
    emergency: bool
    stale: bool
    ttc_stop: bool
    min_ttc_s: float | None
    blocked: tuple[SensorPosition, ...]
    scale: float


def _plan(
    estimate: EstimateView | None,
    force: ForceView | None,
    obstacles: ObstaclesView | None,
    now_ns: int,
    p: MotionParams,
) -> _Plan:
    stale = estimate is None or not _age_ok(estimate.stamp_ns, now_ns, p.estimate_max_age_s, p)
    behavior = Behavior.STOP if estimate is None or stale else _behavior(estimate.behavior)
    force = _fresh_force(force, now_ns, p)
    obstacles = _fresh_obstacles(obstacles, now_ns, p)
    ttc = min_time_to_collision_s(obstacles)
    drives = behavior in (Behavior.MOVE, Behavior.AVOID_DURING_MOVEMENT)
    ttc_stop = drives and ttc is not None and ttc < p.ttc_stop_s
    blocked = blocked_sensors(obstacles, p.risk_distance_m)
    scale = 1.0
    targets = _Targets()
    if behavior is Behavior.MOVE:
        targets = _avoid(_drive_targets(force, p), 1.0, blocked_sensors(obstacles, p.keep_out_m))
    elif behavior is Behavior.AVOID_DURING_MOVEMENT:
        scale = risk_scale(estimate.risk if estimate is not None else 1.0, p)
        # Without fresh obstacle data there is nothing to steer away from: hold the wheels.
        targets = (
            _Targets() if obstacles is None else _avoid(_drive_targets(force, p), scale, blocked)
        )
    elif behavior is Behavior.OPERATE_ARM:
        targets = _arm_targets(force, p)
    elif behavior is Behavior.AVOID_DURING_ARM_OPERATION:
        arm = _arm_targets(force, p)
        targets = _Targets(arm_mps=min(arm.arm_mps, 0.0))
    emergency = behavior is Behavior.STOP or ttc_stop
    return _Plan(behavior, targets, emergency, stale, ttc_stop, ttc, blocked, scale)


def _interlock(
    targets: _Targets, state: GeneratorState, reached: bool
) -> tuple[_Targets, bool, bool]:
    """Hold the arm until deployed and the wheels until retracted."""
    arm_locked = state.outrigger == "deploy" and not reached and targets.arm_mps != 0.0
    wheels_locked = (
        state.outrigger == "retract"
        and not reached
        and (targets.forward_mps != 0.0 or targets.turn_radps != 0.0)
    )
    if arm_locked:
        targets = replace(targets, arm_mps=0.0)
    if wheels_locked:
        targets = replace(targets, forward_mps=0.0, turn_radps=0.0)
    return targets, arm_locked, wheels_locked


def step(
    state: GeneratorState,
    estimate: EstimateView | None,
    force: ForceView | None,
    obstacles: ObstaclesView | None,
    now_ns: int,
    params: MotionParams,
    outriggers_deployed: bool | None = None,
) -> tuple[GeneratorState, MotionSetpoint]:
    """One generator step at ``now_ns``: the new state and the set-point to send.

    ``outriggers_deployed`` is the follower's report when it has one; ``None`` makes the
    generator rely on ``outrigger_travel_s`` instead. Raises :class:`UnknownBehaviorError`
    for a behavior outside Table 2.
    """
    plan = _plan(estimate, force, obstacles, now_ns, params)
    dt_s = _dt_s(state, now_ns, params)
    state = _update_outrigger(state, _outrigger_wanted(plan.behavior, state.outrigger), now_ns)
    reached = _outrigger_reached(state, now_ns, outriggers_deployed, params)
    targets, arm_locked, wheels_locked = _interlock(plan.targets, state, reached)
    if plan.emergency or plan.stale:
        speeds = _ramp_emergency(state, dt_s, params)
    else:
        speeds = _ramp_normal(state, targets, dt_s, params)
    new_state = replace(
        state,
        forward_mps=speeds.forward_mps,
        turn_radps=speeds.turn_radps,
        arm_mps=speeds.arm_mps,
        lift_mps=speeds.lift_mps,
        last_ns=now_ns,
    )
    return new_state, _setpoint(new_state, plan, now_ns, params, arm_locked, wheels_locked)


def _setpoint(
    state: GeneratorState,
    plan: _Plan,
    now_ns: int,
    p: MotionParams,
    arm_locked: bool,
    wheels_locked: bool,
) -> MotionSetpoint:
    left, right = wheel_speeds(
        state.forward_mps, state.turn_radps, p.track_width_m, p.max_wheel_speed_mps
    )
    return MotionSetpoint(
        left_mps=left,
        right_mps=right,
        forward_mps=state.forward_mps,
        turn_radps=state.turn_radps,
        lift_mps=state.lift_mps,
        arm_mps=state.arm_mps,
        outrigger=state.outrigger,
        behavior=plan.behavior,
        stamp_ns=now_ns,
        deadline_ns=now_ns + round(p.command_deadline_s * _NS_PER_S),
        estimate_stale=plan.stale,
        ttc_stop=plan.ttc_stop,
        min_ttc_s=plan.min_ttc_s,
        blocked=plan.blocked,
        risk_scale=plan.scale,
        arm_interlocked=arm_locked,
        wheels_interlocked=wheels_locked,
    )
