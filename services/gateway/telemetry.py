"""Follower TELEMETRY [mm, mm/s] to the bus messages [m, m/s]; bus commands to frames (pure).

The gateway shell stamps each message (a :class:`~schemas.messages.Header` from its
publisher) and puts it; everything else about the conversion lives here.
"""

from __future__ import annotations

from typing import cast

from schemas.messages import (
    FollowerState,
    Header,
    MotionCommand,
    ObstacleReading,
    ObstacleState,
    RangeReading,
    RangeReadings,
    SensorPosition,
)
from services.gateway import obstacle as ob
from services.gateway import protocol as pr
from services.gateway.command import motion_frame


def frame_from_command(msg: MotionCommand) -> pr.MotionFrame:
    """Bus set-points [m/s] to the wire frame [mm/s]."""
    return motion_frame(
        msg.left_wheel_mps,
        msg.right_wheel_mps,
        msg.lift_mps,
        msg.arm_mps,
        msg.outrigger,
        msg.emergency_stop,
    )


def range_readings(t: pr.TelemetryFrame) -> tuple[RangeReading, ...]:
    return tuple(
        RangeReading(
            position=cast(SensorPosition, pos),
            range_mm=r,
            range_status=s,
            distance_m=r / 1000.0 if ob.is_valid_range(r, s) else None,
        )
        for pos, r, s in zip(pr.SENSOR_POSITIONS, t.ranges_mm, t.range_status, strict=True)
    )


def ranges_message(t: pr.TelemetryFrame, header: Header) -> RangeReadings:
    return RangeReadings(header=header, sensors=range_readings(t))


def follower_state(t: pr.TelemetryFrame, header: Header) -> FollowerState:
    """TELEMETRY [mm, mm/s] to the bus state [m, m/s], fault bits also by name."""
    names = tuple(f.name for f in pr.Fault if f and f in t.faults and f.name)
    return FollowerState(
        header=header,
        left_wheel_mps=t.left_wheel_mm_s / 1000.0,
        right_wheel_mps=t.right_wheel_mm_s / 1000.0,
        lift_position_m=t.lift_position_mm / 1000.0,
        arm_position_m=t.arm_position_mm / 1000.0,
        outriggers_deployed=t.outrigger is pr.OutriggerState.DEPLOYED,
        watchdog_tripped=pr.Fault.WATCHDOG_TRIPPED in t.faults,
        fault_bits=int(t.faults),
        faults=names,
        uptime_ms=t.uptime_ms,
    )


def obstacle_readings(est: tuple[ob.SensorEstimate, ...]) -> tuple[ObstacleReading, ...]:
    return tuple(
        ObstacleReading(
            position=cast(SensorPosition, e.position),
            distance_m=e.distance_m,
            approach_velocity_mps=e.approach_velocity_mps,
        )
        for e in est
    )


def obstacle_message(est: tuple[ob.SensorEstimate, ...], header: Header) -> ObstacleState:
    return ObstacleState(header=header, sensors=obstacle_readings(est))
