"""Bus motion set-points [m/s] to the follower's MOTION_COMMAND frame [mm/s].

Pure; the gateway shell converts each forwarded MotionCommand with it, and the offline
closed loop (tools/quality/closed_loop.py) each generator set-point, so both send the
follower the same bytes.
"""

from __future__ import annotations

from schemas.messages import OutriggerCommand
from services.gateway import protocol as pr

_OUTRIGGER: dict[OutriggerCommand, pr.Outrigger] = {
    "hold": pr.Outrigger.HOLD,
    "retract": pr.Outrigger.RETRACT,
    "deploy": pr.Outrigger.DEPLOY,
}
_MM_PER_M = 1000.0


def motion_frame(
    left_mps: float,
    right_mps: float,
    lift_mps: float,
    arm_mps: float,
    outrigger: OutriggerCommand,
    emergency_stop: bool,
) -> pr.MotionFrame:
    """The MOTION_COMMAND frame for these set-points [m/s]; the frame carries mm/s."""
    flags = pr.CommandFlags.EMERGENCY_STOP if emergency_stop else pr.CommandFlags.NONE
    return pr.MotionFrame(
        left_mps * _MM_PER_M,
        right_mps * _MM_PER_M,
        lift_mps * _MM_PER_M,
        arm_mps * _MM_PER_M,
        _OUTRIGGER[outrigger],
        flags,
    )
