"""The m/s -> mm/s command conversion and the hard-stop rule shared by live and offline."""

from __future__ import annotations

import dataclasses

import pytest

from schemas.messages import OutriggerCommand
from services.gateway import protocol as pr
from services.gateway.command import motion_frame
from services.motion import generator as gen


def test_motion_frame_converts_every_axis_to_mm_per_s() -> None:
    frame = motion_frame(0.25, -0.125, 0.02, -0.03, "deploy", False)
    assert frame.left_wheel_mm_s == pytest.approx(250.0)
    assert frame.right_wheel_mm_s == pytest.approx(-125.0)
    assert frame.lift_mm_s == pytest.approx(20.0)
    assert frame.arm_mm_s == pytest.approx(-30.0)
    assert frame.outrigger is pr.Outrigger.DEPLOY
    assert frame.flags is pr.CommandFlags.NONE


@pytest.mark.parametrize(
    ("name", "code"),
    [
        ("hold", pr.Outrigger.HOLD),
        ("retract", pr.Outrigger.RETRACT),
        ("deploy", pr.Outrigger.DEPLOY),
    ],
)
def test_motion_frame_maps_each_outrigger_command(
    name: OutriggerCommand, code: pr.Outrigger
) -> None:
    assert motion_frame(0.0, 0.0, 0.0, 0.0, name, False).outrigger is code


def test_motion_frame_sets_the_emergency_flag_and_encodes() -> None:
    frame = motion_frame(0.0, 0.0, 0.0, 0.0, "hold", True)
    assert frame.flags is pr.CommandFlags.EMERGENCY_STOP
    decoded = pr.Decoder().feed(pr.encode(frame, 7))
    assert [d.frame for d in decoded] == [frame]


def _setpoint(**changes: object) -> gen.MotionSetpoint:
    _, sp = gen.step(gen.GeneratorState(), None, None, None, 0, gen.MotionParams())
    return dataclasses.replace(sp, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("behavior", "stale", "ttc", "hard"),
    [
        ("move", False, False, False),
        ("stop", False, False, False),  # a plain stop brakes on the ramp, no hard stop
        ("stop", True, False, True),
        ("move", False, True, True),
    ],
)
def test_setpoint_emergency_stop_is_a_stale_estimate_or_a_ttc_stop(
    behavior: str, stale: bool, ttc: bool, hard: bool
) -> None:
    sp = _setpoint(behavior=behavior, estimate_stale=stale, ttc_stop=ttc)
    assert sp.emergency_stop is hard
