"""Builders of valid schema messages, for the tests and the benches: one per model.

Each takes the header (or, for :func:`header`, its parts) and has a plausible default for
every other field; a caller passes as keywords only the values it depends on.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from schemas.messages import (
    Behavior,
    FollowerState,
    ForceSample,
    Header,
    IntentionEstimate,
    Message,
    MotionCommand,
    ObstaclePose,
    ObstacleReading,
    ObstacleState,
    OutriggerCommand,
    RangeReading,
    RangeReadings,
    SensorPosition,
    SensorStatus,
    SimTruth,
    StepLength,
    ZeroRequest,
)
from services.common.clock import now_ns

M = TypeVar("M", bound=Message)

OUT_OF_RANGE_MM = 8190  # VL53L0X: nothing in range
OUT_OF_RANGE_STATUS = 4  # VL53L0X phase fail: the reading is not a distance
NO_STATUS_BITS = SensorStatus()  # Leptrino: no calibration error, sensor error or over-load


def header(stamp_ns: int | None = None, *, seq: int = 0, source: str = "test") -> Header:
    """A header stamped ``stamp_ns`` (now if None)."""
    return Header(stamp_ns=now_ns() if stamp_ns is None else stamp_ns, seq=seq, source=source)


def force_sample(
    header: Header,
    *,
    fx_n: float = 0.0,
    fy_n: float = 0.0,
    fz_n: float = 0.0,
    mx_nm: float = 0.0,
    my_nm: float = 0.0,
    mz_nm: float = 0.0,
    status: SensorStatus = NO_STATUS_BITS,
    valid: bool = True,
) -> ForceSample:
    return ForceSample(
        header=header,
        fx_n=fx_n,
        fy_n=fy_n,
        fz_n=fz_n,
        mx_nm=mx_nm,
        my_nm=my_nm,
        mz_nm=mz_nm,
        status=status,
        valid=valid,
    )


def step_length(
    header: Header,
    *,
    step_length_mm: float | None = 450.0,
    markers_found: int = 2,
    valid: bool = True,
) -> StepLength:
    return StepLength(
        header=header, step_length_mm=step_length_mm, markers_found=markers_found, valid=valid
    )


def range_reading(position: SensorPosition, distance_m: float | None) -> RangeReading:
    """As the gateway reports it: in range, the distance in mm with status 0; out of range
    (``distance_m`` None), :data:`OUT_OF_RANGE_MM` with :data:`OUT_OF_RANGE_STATUS`."""
    if distance_m is None:
        return RangeReading(
            position=position,
            range_mm=OUT_OF_RANGE_MM,
            range_status=OUT_OF_RANGE_STATUS,
            distance_m=None,
        )
    return RangeReading(
        position=position, range_mm=round(distance_m * 1000), range_status=0, distance_m=distance_m
    )


def range_readings(header: Header, *, sensors: tuple[RangeReading, ...] = ()) -> RangeReadings:
    return RangeReadings(header=header, sensors=sensors)


def obstacle_reading(
    position: SensorPosition, distance_m: float | None = None, *, approach_velocity_mps: float = 0.0
) -> ObstacleReading:
    return ObstacleReading(
        position=position, distance_m=distance_m, approach_velocity_mps=approach_velocity_mps
    )


def obstacle_state(
    header: Header, *, sensors: tuple[ObstacleReading, ...] = (obstacle_reading("front"),)
) -> ObstacleState:
    """By default the front sensor alone, with nothing in range."""
    return ObstacleState(header=header, sensors=sensors)


def follower_state(
    header: Header,
    *,
    left_wheel_mps: float = 0.0,
    right_wheel_mps: float = 0.0,
    lift_position_m: float = 0.0,
    arm_position_m: float = 0.0,
    outriggers_deployed: bool = False,
    watchdog_tripped: bool = False,
    fault_bits: int = 0,
    uptime_ms: int = 1,
) -> FollowerState:
    return FollowerState(
        header=header,
        left_wheel_mps=left_wheel_mps,
        right_wheel_mps=right_wheel_mps,
        lift_position_m=lift_position_m,
        arm_position_m=arm_position_m,
        outriggers_deployed=outriggers_deployed,
        watchdog_tripped=watchdog_tripped,
        fault_bits=fault_bits,
        uptime_ms=uptime_ms,
    )


def motion_command(
    header: Header,
    *,
    left_wheel_mps: float = 0.1,
    right_wheel_mps: float = 0.1,
    lift_mps: float = 0.0,
    arm_mps: float = 0.0,
    outrigger: OutriggerCommand = "hold",
    behavior: Behavior = Behavior.MOVE,
    deadline_in_ns: int = 200_000_000,
    estimate_seq: int | None = None,
) -> MotionCommand:
    """A command whose deadline is ``deadline_in_ns`` after its header's stamp."""
    return MotionCommand(
        header=header,
        left_wheel_mps=left_wheel_mps,
        right_wheel_mps=right_wheel_mps,
        lift_mps=lift_mps,
        arm_mps=arm_mps,
        outrigger=outrigger,
        behavior=behavior,
        deadline_ns=header.stamp_ns + deadline_in_ns,
        estimate_seq=estimate_seq,
    )


def intention_estimate(
    header: Header,
    *,
    movement: float | None = 0.5,
    arm: float | None = 0.0,
    risk: float | None = 0.1,
    movement_corrected: float | None = 0.5,
    arm_corrected: float | None = 0.0,
    risk_corrected: float | None = 0.1,
    behavior: Behavior = Behavior.MOVE,
    raw_behavior: Behavior = Behavior.MOVE,
    stale: bool = False,
    force_stamp_ns: int | None = None,
    step_length_stamp_ns: int | None = None,
    obstacle_stamp_ns: int | None = None,
    oldest_input_age_s: float | None = 0.0,
) -> IntentionEstimate:
    """By default a fresh "move" estimate."""
    return IntentionEstimate(
        header=header,
        movement=movement,
        arm=arm,
        risk=risk,
        movement_corrected=movement_corrected,
        arm_corrected=arm_corrected,
        risk_corrected=risk_corrected,
        behavior=behavior,
        raw_behavior=raw_behavior,
        stale=stale,
        force_stamp_ns=force_stamp_ns,
        step_length_stamp_ns=step_length_stamp_ns,
        obstacle_stamp_ns=obstacle_stamp_ns,
        oldest_input_age_s=oldest_input_age_s,
    )


def sim_truth(
    header: Header,
    *,
    x_m: float = 0.0,
    y_m: float = 0.0,
    heading_rad: float = 0.0,
    left_wheel_mps: float = 0.0,
    right_wheel_mps: float = 0.0,
    lift_position_m: float = 0.0,
    arm_position_m: float = 0.0,
    outriggers_deployed: bool = False,
    watchdog_tripped: bool = False,
    collisions: int = 0,
    in_collision: bool = False,
    nearest_obstacle_m: float | None = None,
    last_command_age_s: float | None = None,
    commands_received: int = 0,
    obstacles: tuple[ObstaclePose, ...] = (),
) -> SimTruth:
    return SimTruth(
        header=header,
        x_m=x_m,
        y_m=y_m,
        heading_rad=heading_rad,
        left_wheel_mps=left_wheel_mps,
        right_wheel_mps=right_wheel_mps,
        lift_position_m=lift_position_m,
        arm_position_m=arm_position_m,
        outriggers_deployed=outriggers_deployed,
        watchdog_tripped=watchdog_tripped,
        collisions=collisions,
        in_collision=in_collision,
        nearest_obstacle_m=nearest_obstacle_m,
        last_command_age_s=last_command_age_s,
        commands_received=commands_received,
        obstacles=obstacles,
    )


def zero_request(header: Header, *, samples: int = 200) -> ZeroRequest:
    return ZeroRequest(header=header, samples=samples)


BUILDERS: dict[type[Message], Callable[[Header], Message]] = {
    ForceSample: force_sample,
    StepLength: step_length,
    RangeReadings: range_readings,
    ObstacleState: obstacle_state,
    FollowerState: follower_state,
    MotionCommand: motion_command,
    IntentionEstimate: intention_estimate,
    SimTruth: sim_truth,
    ZeroRequest: zero_request,
}


def message(model: type[M], header: Header) -> M:
    """A ``model`` message with its builder's defaults (``message(topic.model, pub.header())``)."""
    msg = BUILDERS[model](header)
    assert isinstance(msg, model), msg
    return msg
