"""The sim profile with the real firmware: sim_follower runs the follower's ELF on simavr.

``LFR_SIM_FIRMWARE=simavr`` makes compose give sim_follower ``SIM_FOLLOWER_FIRMWARE=simavr``:
the image's harness (/usr/local/bin/lfr-simavr) runs the ELF built in the image's firmware
stage. The test waits until sim/truth shows the wheels turning on the pipeline's commands,
SIGKILLs the gateway (no STOP frame: only the firmware's watchdog can stop the wheels), and
judges from sim/truth, whose command ages run on the simulated MCU's clock:

* the stop is commanded within 250 ms + 20 ms (sim/truth and bridge steps) of the last
  command, and the wheels are at rest after that within their deceleration (the firmware's
  watchdog stop is a SoftStop at DEC, docs/protocol.md §5.3);
* they stay at rest while the gateway is down, although motion keeps publishing;
* once the gateway is back, they move only on commands forwarded after the restart: the ones
  made while it was down are late and never reach the firmware.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator

import pytest

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus
from services.common.settings import ZenohSettings
from services.sim_follower import mechanics as mech
from tests.compose.conftest import Compose, announce

ROBOT = "r1"
WATCHDOG_S = 0.25
SLACK_S = 0.02
MOVING_MPS = 0.02


@pytest.fixture
def simavr_stack(compose: Compose) -> Iterator[Compose]:
    compose.env["LFR_SIM_FIRMWARE"] = "simavr"
    try:
        compose.up(profiles=["sim"], timeout_s=120)
        yield compose
    finally:
        compose.env.pop("LFR_SIM_FIRMWARE", None)


def _moving(t: SimTruth) -> bool:
    return abs(t.left_wheel_mps) + abs(t.right_wheel_mps) > MOVING_MPS


def _docker(*args: str) -> None:
    subprocess.run(["docker", *args], check=True, capture_output=True, timeout=60)


def test_gateway_sigkill_stops_the_real_firmware(
    simavr_stack: Compose, pytestconfig: pytest.Config
) -> None:
    endpoint = f"tcp/127.0.0.1:{simavr_stack.port('router', 7447)}"
    bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), ROBOT, "compose-simavr")
    truths: list[SimTruth] = []
    inbox = bus.subscribe(SIM_TRUTH, capacity=100_000)

    def watch(seconds: float, until=None) -> bool:  # type: ignore[no-untyped-def]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            bus.wait(0.02)
            truths.extend(r.msg for r in inbox.poll())
            if until is not None and until():
                return True
        return False

    try:

        def fresh_moving() -> bool:
            tail = truths[-5:]
            return len(tail) == 5 and all(
                _moving(t) and (t.last_command_age_s or 1.0) < 0.1 for t in tail
            )

        gateway = simavr_stack.container_id("gateway")
        assert watch(90.0, fresh_moving), "the wheels never turned on the real firmware"
        kill_ns = time.time_ns()
        _docker("kill", "-s", "KILL", gateway)
        watch(1.5)
        before = [t for t in truths if t.header.stamp_ns <= kill_ns][-1:]
        down = before + [t for t in truths if t.header.stamp_ns > kill_ns]
        speed = [max(abs(t.left_wheel_mps), abs(t.right_wheel_mps)) for t in down]
        peak = max(range(len(down)), key=lambda i: speed[i])
        top = speed[peak]
        assert top > MOVING_MPS, f"not moving at the kill: {down[:3]}"
        slowing = next(t for t, v in zip(down[peak:], speed[peak:], strict=True) if v < top - 0.001)
        rest = next(t for t in down[peak:] if not _moving(t))
        assert slowing.last_command_age_s is not None and rest.last_command_age_s is not None
        still = [t for t in down if t.header.stamp_ns >= rest.header.stamp_ns]
        restart_ns = time.time_ns()
        _docker("start", gateway)
        truths.clear()
        assert watch(30.0, lambda: any(_moving(t) for t in truths)), "no motion after restart"
        first = next(t for t in truths if _moving(t))
        logs = simavr_stack.logs("sim_follower")
    finally:
        bus.close()
    announce(
        pytestconfig,
        f"\nsimavr under compose: gateway SIGKILL from {top * 1000:.0f} mm/s: stop commanded "
        f"{slowing.last_command_age_s * 1000:.0f} ms, wheels at rest "
        f"{rest.last_command_age_s * 1000:.0f} ms after the last command (sim/truth, "
        f"simulated MCU time); moving again {(first.header.stamp_ns - restart_ns) / 1e9:.1f} s "
        f"after docker start",
    )
    assert "simavr harness up" in logs  # it really is the ELF, not the Python model
    assert slowing.last_command_age_s <= WATCHDOG_S + SLACK_S
    decel_s = top * 1000.0 / mech.WHEEL_DEC_MM_S2
    assert rest.last_command_age_s <= WATCHDOG_S + SLACK_S + decel_s
    assert not any(_moving(t) for t in still)  # at rest while the gateway is down
    assert all(t.watchdog_tripped for t in still[5:])
    # The first motion after the restart is on a command younger than the restart.
    age = first.last_command_age_s
    assert age is not None
    assert first.header.stamp_ns - round(age * 1e9) > restart_ns
