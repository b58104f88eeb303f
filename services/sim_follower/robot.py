"""The simulated follower's body: differential drive, lift, arm and outriggers.

Locomotion (paper Table 1: 200 mm wide x 250 mm deep)
    Two driven wheels on the sides, track ``track_m`` = 0.200 m. Each wheel's speed follows
    its target at most ``wheel_accel_mps2`` per second (the stepper driver's ACC/DEC ramp) and
    is clipped to ``max_wheel_mps``. A hard stop (the L6470 HardStop, docs/sources.md
    §3: "stops motor immediately") sets both to 0 in the same step. Over a step dt, with
    v = (l + r) / 2 and w = (r - l) / track, the pose follows the exact arc:
    heading' = heading + w dt, x' = x + v dt cos(heading + w dt / 2) * sinc(w dt / 2), likewise y.

Lift and arm (our numbers: the paper gives the actuators, not their travel)
    Lift: the SKR2602AE linear actuator, 0 ... 0.300 m travel, at most 0.050 m/s.
    Arm extension: 0 ... 0.250 m, at most 0.050 m/s (a PKP243 stepper on a screw).
    Both follow their speed target at once (slow axes; no ramp worth modelling) and stop on
    their travel limits, where ``at_limit`` is reported.

Outriggers
    A position fraction 0 (retracted) ... 1 (deployed) moving at 1 / ``outrigger_travel_s``
    toward the commanded end; reported as retracted, deployed or moving.

Pure: dt arrives as an argument; no clock, no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.sim_follower.world import Footprint, Pose2D

OutriggerCommand = Literal["hold", "retract", "deploy"]
OutriggerReport = Literal["retracted", "deployed", "moving"]


class RobotError(ValueError):
    """Base class of this module's errors."""


class StepError(RobotError):
    """A step that cannot be integrated (negative or non-finite dt)."""


class RobotParams(BaseModel):
    """Dimensions and actuator limits of the simulated follower."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width_m: float = Field(default=0.200, gt=0, description="Footprint width (Table 1) [m]")
    depth_m: float = Field(default=0.250, gt=0, description="Footprint depth (Table 1) [m]")
    track_m: float = Field(default=0.200, gt=0, description="Distance between the wheels [m]")
    max_wheel_mps: float = Field(default=0.5, gt=0, description="Wheel speed limit [m/s]")
    wheel_accel_mps2: float = Field(
        default=1.0, gt=0, description="Wheel acceleration and deceleration limit [m/s^2]"
    )
    lift_travel_m: float = Field(default=0.300, gt=0, description="Lift travel [m]")
    max_lift_mps: float = Field(default=0.050, gt=0, description="Lift speed limit [m/s]")
    arm_travel_m: float = Field(default=0.250, gt=0, description="Arm extension travel [m]")
    max_arm_mps: float = Field(default=0.050, gt=0, description="Arm speed limit [m/s]")
    outrigger_travel_s: float = Field(
        default=1.0, gt=0, description="Time to deploy or retract the outriggers [s]"
    )

    @property
    def footprint(self) -> Footprint:
        """The footprint rectangle used for collisions and sensor mounts."""
        return Footprint(width_m=self.width_m, depth_m=self.depth_m)


@dataclass(frozen=True, slots=True)
class ActuatorTargets:
    """Speed set-points the firmware hands to the motor drivers."""

    left_mps: float = 0.0
    right_mps: float = 0.0
    lift_mps: float = 0.0
    arm_mps: float = 0.0
    outrigger: OutriggerCommand = "hold"


STOPPED = ActuatorTargets()


@dataclass(frozen=True, slots=True)
class RobotState:
    """Everything that moves, in SI units."""

    pose: Pose2D
    left_mps: float = 0.0
    right_mps: float = 0.0
    lift_m: float = 0.0
    lift_mps: float = 0.0
    arm_m: float = 0.0
    arm_mps: float = 0.0
    outrigger_fraction: float = 0.0
    outrigger_target: float = 0.0
    at_limit: bool = False

    @property
    def outrigger(self) -> OutriggerReport:
        """Retracted at 0, deployed at 1, moving in between."""
        if self.outrigger_fraction <= 0.0:
            return "retracted"
        if self.outrigger_fraction >= 1.0:
            return "deployed"
        return "moving"


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _toward(current: float, target: float, max_change: float) -> float:
    return current + max(-max_change, min(max_change, target - current))


def integrate_pose(
    pose: Pose2D, left_mps: float, right_mps: float, track_m: float, dt_s: float
) -> Pose2D:
    """Exact differential-drive arc over ``dt_s`` at constant wheel speeds."""
    v = (left_mps + right_mps) / 2.0
    dtheta = (right_mps - left_mps) / track_m * dt_s
    half = dtheta / 2.0
    chord = v * dt_s * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
    mid = pose.heading_rad + half
    heading = math.remainder(pose.heading_rad + dtheta, math.tau)
    return Pose2D(pose.x_m + chord * math.cos(mid), pose.y_m + chord * math.sin(mid), heading)


def _axis(
    position_m: float, speed_mps: float, travel_m: float, dt_s: float
) -> tuple[float, float, bool]:
    """Position, actual speed and whether the axis sits on a limit after the step."""
    new = position_m + speed_mps * dt_s
    if new <= 0.0 and speed_mps < 0.0:
        return 0.0, 0.0, True
    if new >= travel_m and speed_mps > 0.0:
        return travel_m, 0.0, True
    return min(max(new, 0.0), travel_m), speed_mps, False


def _outrigger_target(state: RobotState, command: OutriggerCommand) -> float:
    if command == "deploy":
        return 1.0
    if command == "retract":
        return 0.0
    return state.outrigger_target


def step_robot(
    state: RobotState,
    targets: ActuatorTargets,
    dt_s: float,
    params: RobotParams,
    hard_stop: bool = False,
) -> RobotState:
    """Advance the body by ``dt_s`` [s] toward ``targets``; ``hard_stop`` zeroes every speed
    at the start of the step (the watchdog and STOP path)."""
    if not math.isfinite(dt_s) or dt_s < 0.0:
        raise StepError(f"dt_s={dt_s!r}")
    if hard_stop:
        # Every motor stops where it is, the outriggers included.
        state = replace(
            state,
            left_mps=0.0,
            right_mps=0.0,
            lift_mps=0.0,
            arm_mps=0.0,
            outrigger_target=state.outrigger_fraction,
        )
        targets = STOPPED
    dv = params.wheel_accel_mps2 * dt_s
    left = _toward(state.left_mps, _clip(targets.left_mps, params.max_wheel_mps), dv)
    right = _toward(state.right_mps, _clip(targets.right_mps, params.max_wheel_mps), dv)
    pose = integrate_pose(state.pose, left, right, params.track_m, dt_s)
    lift, lift_v, lift_lim = _axis(
        state.lift_m, _clip(targets.lift_mps, params.max_lift_mps), params.lift_travel_m, dt_s
    )
    arm, arm_v, arm_lim = _axis(
        state.arm_m, _clip(targets.arm_mps, params.max_arm_mps), params.arm_travel_m, dt_s
    )
    goal = _outrigger_target(state, targets.outrigger)
    fraction = _toward(state.outrigger_fraction, goal, dt_s / params.outrigger_travel_s)
    return RobotState(
        pose, left, right, lift, lift_v, arm, arm_v, fraction, goal, lift_lim or arm_lim
    )
