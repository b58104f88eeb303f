"""The sim profile with the real firmware: sim_follower runs the follower's ELF on simavr.

``LFR_SIM_FIRMWARE=simavr`` makes compose give sim_follower ``SIM_FOLLOWER_FIRMWARE=simavr``:
the image's harness (/usr/local/bin/lfr-simavr) runs the ELF built in the image's firmware
stage. The test waits until sim/truth shows the wheels turning on the pipeline's commands,
SIGKILLs the gateway (no STOP frame: only the firmware's watchdog can stop the wheels), and
judges from sim/truth, whose command ages run on the simulated MCU's clock:

* the wheels are at rest within 250 ms + 20 ms (sim/truth and bridge steps) of the last
  command;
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

    def watch(seconds: float, until=None) -> bool:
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
        down = [t for t in truths if t.header.stamp_ns > kill_ns]
        speed = [max(abs(t.left_wheel_mps), abs(t.right_wheel_mps)) for t in down]
        ages = [t.last_command_age_s if t.last_command_age_s is not None else 0.0 for t in down]
        # The sample right after the last command (docker kill takes a moment, so commands
        # still arrive after kill_ns): where the age drops for the last time.
        last = max((i for i in range(1, len(down)) if ages[i] < ages[i - 1]), default=0)
        v0 = speed[last]
        settle_s = WATCHDOG_S + SLACK_S
        trace = [(round(ages[i] * 1000), round(speed[i], 3)) for i in range(0, len(down), 10)]
        slowing = next((i for i in range(last, len(down)) if speed[i] < v0 - 0.001), None)
        rest = next(
            (i for i in range(last, len(down)) if not any(_moving(t) for t in down[i:])), None
        )
        assert rest is not None, f"the wheels never came to rest after the kill: {trace}"
        still = [t for t, age in zip(down, ages, strict=True) if age > settle_s]
        restart_ns = time.time_ns()
        _docker("start", gateway)
        truths.clear()
        assert watch(30.0, lambda: any(_moving(t) for t in truths)), "no motion after restart"
        first = next(t for t in truths if _moving(t))
        logs = simavr_stack.logs("sim_follower")
    finally:
        bus.close()
    slow_ms = "-" if slowing is None else f"{ages[slowing] * 1000:.0f} ms"
    announce(
        pytestconfig,
        f"\nsimavr under compose: gateway SIGKILL at {v0 * 1000:.0f} mm/s: stop commanded "
        f"{slow_ms}, wheels at rest {ages[rest] * 1000:.0f} ms after the last command "
        f"(sim/truth, simulated MCU time); moving again "
        f"{(first.header.stamp_ns - restart_ns) / 1e9:.1f} s after docker start",
    )
    assert "simavr harness up" in logs  # it really is the ELF, not the Python model
    if v0 > MOVING_MPS:  # the pipeline's last command was a moving one
        assert slowing is not None and ages[slowing] <= WATCHDOG_S + SLACK_S, trace
    # At rest within 250 + 20 ms: no sample shows the wheels turning on an older command (a
    # sample is the state at its own cycle, so the first still one may come a step later).
    moving_ages = [ages[i] for i in range(last, len(down)) if _moving(down[i])]
    assert not moving_ages or max(moving_ages) <= settle_s, trace
    assert still and not any(_moving(t) for t in still)  # and stay at rest while it is down
    assert all(t.watchdog_tripped for t in still)
    # The first motion after the restart is on a command younger than the restart.
    age = first.last_command_age_s
    assert age is not None
    assert first.header.stamp_ns - round(age * 1e9) > restart_ns
