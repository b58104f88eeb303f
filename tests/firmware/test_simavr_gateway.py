"""The gateway against sim_follower with ``firmware: simavr``: the real ELF behind socket://.

Real zenoh on loopback; the gateway runs as its own process so that it can be SIGKILLed (no
STOP frame, no goodbye: the firmware watchdog alone must stop the wheels), and sim_follower's
simavr loop runs in a thread with a harness the test holds, so it can reset the MCU in the
middle of the command stream. sim/truth ages run on the simulated MCU clock.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from schemas.messages import Behavior, MotionCommand
from schemas.topics import FOLLOWER_LINK, MOTION_COMMAND, SIM_TRUTH
from services.common.bus import Bus
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.common.socket_device import SocketDevice
from services.scenario import load_scenario
from services.sim_follower import simavr_link as link
from services.sim_follower.service import SimFollowerSettings, serve
from services.sim_follower.simavr_body import SimavrBody
from services.sim_follower.simavr_process import Harness
from services.sim_follower.simavr_service import run
from tests.firmware.simavr_helpers import (
    HARNESS,
    REPO,
    build_firmware,
    build_harness,
)
from tests.helpers import free_tcp_port, peer_settings, running, wait_for, write_open_world

WATCHDOG_S = 0.25
SLACK_S = 0.02  # sim/truth at 100 Hz and the 10 ms bridge step


@pytest.fixture(scope="module")
def elf() -> Path:
    build_harness()
    return build_firmware()


@pytest.fixture
def hub() -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    bus = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), source="hub")
    try:
        yield endpoint
    finally:
        bus.close()


@pytest.fixture
def robot_id() -> str:
    return f"s{os.getpid()}{int(time.time() * 1000) % 100000}"


@pytest.fixture
def open_world(tmp_path: Path) -> Path:
    return write_open_world(tmp_path)


def gateway(hub: str, robot_id: str, port: int) -> subprocess.Popen[bytes]:
    env = dict(
        os.environ,
        LFR_ROBOT_ID=robot_id,
        LFR_ZENOH__MODE="peer",
        LFR_ZENOH__CONNECT=json.dumps([hub]),
        LFR_ZENOH__LISTEN=json.dumps(["tcp/127.0.0.1:0"]),
        GATEWAY_PORT_URL=f"socket://127.0.0.1:{port}",
    )
    return subprocess.Popen(
        [sys.executable, "-m", "services.gateway"],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Commander:
    """MotionCommands at 50 Hz on the bus, as the motion service sends them."""

    def __init__(self, bus: Bus, mps: float = 0.2) -> None:
        self.pub = bus.publisher(MOTION_COMMAND)
        self.mps = mps
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            t = now_ns()
            self.pub.put(
                MotionCommand(
                    header=self.pub.header(t),
                    left_wheel_mps=self.mps,
                    right_wheel_mps=self.mps,
                    lift_mps=0.0,
                    arm_mps=0.0,
                    outrigger="hold",
                    behavior=Behavior.MOVE,
                    deadline_ns=t + 100_000_000,
                    estimate_seq=None,
                )
            )
            self.stop.wait(0.02)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)


def moving(inbox: Any) -> bool:
    r = inbox.latest()
    return r is not None and r.msg.left_wheel_mps > 0.15


def collect(inbox: Any, seconds: float) -> list[Any]:
    out: list[Any] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.extend(r.msg for r in inbox.poll())
        time.sleep(0.005)
    return out


def test_gateway_drives_the_real_firmware_and_sigkill_stops_the_wheels(
    elf: Path, hub: str, robot_id: str, open_world: Path
) -> None:
    zs = peer_settings(hub)
    port = free_tcp_port()
    settings = SimFollowerSettings(
        robot_id=robot_id,
        zenoh=zs,
        scenario=str(open_world),
        port=port,
        truth_hz=100.0,
        firmware="simavr",
        simavr={"elf": str(elf), "harness": str(HARNESS)},
    )
    listener = Bus.open(zs, robot_id, source="listener")
    sim_bus = Bus.open(zs, robot_id, source="sim_follower")
    cmd_bus = Bus.open(zs, robot_id, source="motion")
    truth = listener.subscribe(SIM_TRUTH)
    gw = gateway(hub, robot_id, port)
    commander = Commander(cmd_bus)
    try:
        with running(serve, settings, sim_bus):
            wait_for(lambda: moving(truth), timeout_s=30.0)
            # at speed
            wait_for(lambda: (t := truth.latest()) is not None and t.msg.left_wheel_mps >= 0.199)
            gw.kill()  # SIGKILL: no STOP, the TCP connection just goes
            gw.wait(5)
            after = collect(truth, 0.8)
    finally:
        commander.close()
        if gw.poll() is None:
            gw.kill()
        for b in (listener, sim_bus, cmd_bus):
            b.close()
    top = max(t.left_wheel_mps for t in after)
    peak = next(i for i, t in enumerate(after) if t.left_wheel_mps == top)
    slowing = next(t for t in after[peak:] if t.left_wheel_mps < top - 0.001)
    rest = next(t for t in after if t.left_wheel_mps == 0.0 and t.right_wheel_mps == 0.0)
    print(
        f"\ngateway SIGKILL (sim/truth, simulated time, from {top * 1000:.0f} mm/s): wheels "
        f"slowing {slowing.last_command_age_s * 1000:.0f} ms and at rest "
        f"{rest.last_command_age_s * 1000:.0f} ms after the last command reached the MCU"
    )
    # No sample shows the wheels turning on a command older than 250 + 20 ms.
    turning = [t.last_command_age_s for t in after if t.left_wheel_mps != 0.0]
    assert max(a for a in turning if a is not None) <= WATCHDOG_S + SLACK_S
    assert rest.last_command_age_s <= WATCHDOG_S + 2 * SLACK_S  # the first still sample
    assert after[-1].watchdog_tripped
    assert after[-1].left_wheel_mps == 0.0


def test_mcu_reset_mid_stream_the_gateway_resynchronises(
    elf: Path, hub: str, robot_id: str, open_world: Path
) -> None:
    zs = peer_settings(hub)
    port = free_tcp_port()
    settings = SimFollowerSettings(
        robot_id=robot_id, zenoh=zs, scenario=str(open_world), port=port, truth_hz=100.0
    )
    scenario = load_scenario(open_world)
    assert scenario.world is not None
    body = SimavrBody(scenario.world, settings.sim, np.random.default_rng(0), time.monotonic_ns())
    harness = Harness(elf, HARNESS, speed=1.0, report_us=2000)
    tcp = SocketDevice("127.0.0.1", port)
    sim_bus = Bus.open(zs, robot_id, source="sim_follower")
    listener = Bus.open(zs, robot_id, source="listener")
    cmd_bus = Bus.open(zs, robot_id, source="motion")
    truth, status = listener.subscribe(SIM_TRUTH), listener.subscribe(FOLLOWER_LINK)
    stop = threading.Event()
    loop = threading.Thread(
        target=run,
        args=(body, harness, tcp, sim_bus.publisher(SIM_TRUTH), stop, 10_000_000, 1, 200_000),
        daemon=True,
    )
    loop.start()
    gw = gateway(hub, robot_id, port)
    commander = Commander(cmd_bus)
    try:
        wait_for(lambda: moving(truth), timeout_s=30.0)
        harness.send(link.reset())  # a brown-out or a watchdog reset, mid-stream
        wait_for(
            lambda: (r := truth.latest()) is not None and r.msg.left_wheel_mps == 0.0,
            timeout_s=2.0,
            period_s=0.002,
        )
        t_reset = time.monotonic()
        wait_for(lambda: moving(truth), timeout_s=10.0)  # READY again, commands flow again
        back_s = time.monotonic() - t_reset
        st = wait_for(lambda: status.latest()).msg
    finally:
        commander.close()
        gw.kill()
        gw.wait(5)
        stop.set()
        loop.join(5)
        tcp.close()
        harness.close()
        for b in (listener, sim_bus, cmd_bus):
            b.close()
    print(f"\nMCU reset mid-stream: wheels driven again {back_s * 1000:.0f} ms later")
    assert st.state == "ok"
    assert back_s < 3.0
