"""SimavrBody and LinkMonitor (services/sim_follower/simavr_body.py): the body stepped on
driver step rates at report cycles, the end switches, and command ages on the MCU clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.gateway import protocol as pr
from services.scenario import World
from services.sim_follower import mechanics as mech
from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_body import LinkMonitor, SimavrBody
from services.sim_follower.simulator import SimParams

FREQ = 16_000_000


def status(cycle: int, mm_s: tuple[float, ...], fed: int = 0) -> link.Status:
    drivers = tuple(link.Driver(mech.STEPS_PER_MM[i] * v, 0, 0x7E03, 0) for i, v in enumerate(mm_s))
    tofs = tuple(link.Tof(0x30 + i, True, True, True, False, 0) for i in range(4))
    return link.Status(cycle, fed, 0, 0, 1, True, False, 0, 0, drivers, tofs, 3, 15, 31, 0)


def body() -> SimavrBody:
    return SimavrBody(World(), SimParams(), np.random.default_rng(0), start_ns=0)


def test_wheels_drive_the_pose_over_simulated_time() -> None:
    b = body()
    x0 = b.robot.pose.x_m
    b.on_status(status(0, (200.0, 200.0, 0, 0, 0)), now_ns=0)
    b.on_status(status(FREQ, (200.0, 200.0, 0, 0, 0)), now_ns=10)  # 1 s simulated
    assert b.robot.pose.x_m - x0 == pytest.approx(0.2, rel=1e-6)
    assert b.robot.left_mps == pytest.approx(0.2)
    b.on_status(status(2 * FREQ, (-100.0, 100.0, 0, 0, 0)), now_ns=20)
    b.on_status(status(3 * FREQ, (-100.0, 100.0, 0, 0, 0)), now_ns=30)
    turned = 0.2 / b.params.robot.track_m  # (r - l) / track for 1 s
    assert b.robot.pose.heading_rad == pytest.approx(math.remainder(turned, math.tau))


def test_lift_stops_at_its_travel_and_outrigger_switches_close_at_the_ends() -> None:
    b = body()
    assert b.switches() == (True, False)  # starts retracted
    b.on_status(status(0, (0, 0, 40.0, 0, 10.0)), now_ns=0)
    b.on_status(status(2 * FREQ, (0, 0, 40.0, 0, 10.0)), now_ns=1)
    assert b.robot.lift_m == pytest.approx(0.080)
    assert b.switches() == (False, False) and b.robot.outrigger == "moving"
    b.on_status(status(10 * FREQ, (0, 0, 40.0, 0, 10.0)), now_ns=2)
    assert b.robot.lift_m == b.params.robot.lift_travel_m and b.robot.at_limit
    outrigger: str = b.robot.outrigger  # on_status moved it on; mypy still narrows it to "moving"
    assert b.switches() == (False, True) and outrigger == "deployed"


def test_command_age_counts_from_the_report_that_fed_its_last_byte() -> None:
    m = LinkMonitor()
    frame = pr.encode(pr.MotionFrame(100.0, 100.0, 0.0, 0.0), 1)
    m.from_host(b"\x01\x02\x03\x00" + frame, now_ns=5)  # noise, then a command
    assert m.commands_received == 1
    end = 4 + len(frame)
    m.on_status(status(1000, (0,) * 5, fed=end - 1))
    assert m.command_age_s(1000, FREQ) is None  # its last byte not in the UART yet
    m.on_status(status(2000, (0,) * 5, fed=end))
    assert m.command_age_s(2000 + FREQ // 4, FREQ) == pytest.approx(0.25)
    m.from_mcu(
        pr.encode(
            pr.TelemetryFrame(
                (1, 2, 3, 4),
                (0, 0, 0, 0),
                0.0,
                0.0,
                0.0,
                0.0,
                pr.OutriggerState.RETRACTED,
                pr.Fault.WATCHDOG_TRIPPED,
                5,
                1,
            ),
            3,
        )
    )
    assert m.faults == pr.Fault.WATCHDOG_TRIPPED and m.telemetry == 1


def test_backlog_counts_bytes_the_uart_has_not_taken() -> None:
    m = LinkMonitor()
    m.from_host(bytes(100), now_ns=0)
    assert m.backlog(None) == 100
    assert m.backlog(status(1, (0,) * 5, fed=60)) == 40
    assert m.backlog(status(2, (0,) * 5, fed=100)) == 0
