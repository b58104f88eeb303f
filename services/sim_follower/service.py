"""sim_follower: the follower robot in software, behind the serial protocol on a TCP port.

Serves docs/protocol.md on ``tcp://host:port`` (the gateway opens it as the pyserial URL
``socket://host:port``). One client at a time; every new connection is a Mega reset (what a
port open does): firmware state cleared, motors stopped, READY sent; a newer connection
replaces an older one. The world (services/sim_follower/simulator.py) steps at ``step_hz``
on the monotonic clock whether or not a client is connected, so with no host the watchdog
simply keeps the motors stopped.

Subscribes: nothing (commands arrive over TCP).
Publishes:  sim/truth (SimTruth) at ``truth_hz``: pose, wheel speeds, lift/arm, outriggers,
            watchdog, collisions, clearance, obstacles.
Config:     config/sim_follower.yaml (``scenario`` relative to the config dir: its ``world``
            and ``loop``; ``host``, ``port``, ``step_hz``, ``truth_hz``, ``seed``, ``sim``;
            ``scenario_start_ns``: Unix time [ns] of world time 0, shared with the simulated
            leader devices, default the loop phase on the wall clock; ``firmware``: ``model``,
            the Python model of services/sim_follower/firmware.py, or ``simavr``, the real
            firmware's ELF on the simavr harness (services/sim_follower/simavr_service.py),
            env SIM_FOLLOWER_FIRMWARE; ``simavr``: the harness's paths and rates).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, Publisher
from services.common.clock import now_ns
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ConfigError, ServiceSettings, resolve_config_file
from services.scenario import Scenario, ScenarioError, World, load_scenario, loop_phase_s
from services.sim_follower import truth as tr
from services.sim_follower.simulator import SimParams, Simulator, Truth

# The real board's bootloader takes about 1 s; a short delay keeps reconnects quick.
BOOT_DELAY_NS = 200_000_000
NAME = "sim_follower"
SUBSCRIBES = ()
PUBLISHES = (SIM_TRUTH,)

log = logging.getLogger("lfr.sim_follower")


class SimavrSettings(BaseModel):
    """Where the simavr harness and the firmware ELF are, and how the harness reports."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    harness: str | None = Field(
        default=None,
        description="lfr-simavr binary; None: firmware/sim/build/, then /usr/local/bin",
    )
    elf: str | None = Field(
        default=None,
        description="Firmware ELF; None: firmware/build/lfr-follower.elf, /usr/local/share/lfr",
    )
    report_us: int = Field(
        default=2000, ge=100, le=100_000, description="Driver report period [simulated us]"
    )
    speed: float = Field(
        default=1.0, ge=0, description="Simulated seconds per wall second (0: unpaced)"
    )
    boot_hold_ms: int = Field(
        default=200,
        ge=0,
        le=5000,
        description="MCU held in reset after a connection (the bootloader's time) [ms]",
    )


class SimFollowerSettings(ServiceSettings):
    scenario: str = Field(
        default="scenarios/sim_default.yaml",
        description="Scenario YAML (its world and loop), relative to the config dir",
    )
    host: str = Field(default="127.0.0.1", description="Listen address (0.0.0.0 under compose)")
    port: int = Field(default=5770, ge=0, le=65535, description="TCP port of the serial link")
    step_hz: float = Field(default=100.0, gt=0, le=2000, description="World step rate [Hz]")
    truth_hz: float = Field(default=20.0, gt=0, le=1000, description="sim/truth rate [Hz]")
    seed: int = Field(default=0, ge=0, description="Sensor noise seed")
    scenario_start_ns: int | None = Field(
        default=None,
        ge=0,
        description="Unix time [ns] of world time 0, shared by the simulators; None: loop phase",
    )
    sim: SimParams = Field(default_factory=SimParams, description="Robot and sensor models")
    firmware: Literal["model", "simavr"] = Field(
        default="model",
        description="model: the Python firmware model; simavr: the real ELF on simavr",
    )
    simavr: SimavrSettings = Field(
        default_factory=SimavrSettings, description="The simavr harness (firmware: simavr)"
    )


class Link:
    """A listening socket and at most one client, all non-blocking."""

    def __init__(self, host: str, port: int) -> None:
        try:
            self.listener = socket.create_server((host, port), reuse_port=False)
        except OSError as exc:
            raise DeviceUnavailable(f"cannot listen on {host}:{port}: {exc}") from exc
        self.listener.setblocking(False)
        self.client: socket.socket | None = None
        self.tx_dropped = 0
        self.connections = 0

    @property
    def port(self) -> int:
        return int(self.listener.getsockname()[1])

    def accept(self) -> bool:
        """Take a waiting connection (replacing the current one); True if there was one."""
        try:
            conn, peer = self.listener.accept()
        except BlockingIOError:
            return False
        self.drop()
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = conn
        self.connections += 1
        log.info("host connected from %s:%s (connection %d)", *peer[:2], self.connections)
        return True

    def read(self, max_bytes: int | None = None) -> bytes:
        """What the client sent since the last read (at most ``max_bytes``: a host flooding
        the port must not hold the loop in this read); a closed client is dropped."""
        if self.client is None:
            return b""
        chunks = []
        total = 0
        while max_bytes is None or total < max_bytes:
            try:
                data = self.client.recv(4096)
            except BlockingIOError:
                break
            except OSError:
                data = b""
            if not data:
                log.info("host disconnected")
                self.drop()
                break
            chunks.append(data)
            total += len(data)
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        """Send or drop: a host that does not read loses frames, like a full UART buffer."""
        if self.client is None or not data:
            return
        try:
            sent = self.client.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            self.drop()
            return
        if sent < len(data):
            self.tx_dropped += 1

    def drop(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def close(self) -> None:
        self.drop()
        self.listener.close()


def truth_message(sim: Simulator, truth: Truth, pub: Publisher[SimTruth], mono_ns: int) -> SimTruth:
    """Ground truth on the wire; stamped with the wall clock, ages from the sim clock."""
    last = sim.firmware.last_command_ns
    return tr.truth_message(
        truth,
        pub.header(),
        world=sim.world,
        segments=sim.segments,
        footprint=sim.params.robot.footprint,
        last_command_age_s=None if last is None else max(0, mono_ns - last) / 1e9,
        commands_received=sim.firmware.commands_received,
    )


def load_world(settings: SimFollowerSettings) -> Scenario:
    try:
        return load_scenario(resolve_config_file(settings.scenario))
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from exc


def make_simulator(settings: SimFollowerSettings, scenario: Scenario, start_ns: int) -> Simulator:
    world = scenario.world if scenario.world is not None else World()
    period = scenario.duration_s if scenario.loop else None
    rng = np.random.default_rng(settings.seed)
    # The firmware checks its watchdog once per world step.
    params = settings.sim.model_copy(update={"control_period_s": 1.0 / settings.step_hz})
    return Simulator(world, params, rng, start_ns=start_ns, period_s=period)


def _since_start_ns(scenario: Scenario, start_ns: int | None, wall_ns: int) -> int:
    """How long [ns] world time 0 lies before ``wall_ns`` (negative: still to come)."""
    if start_ns is None:
        return round(loop_phase_s(scenario, wall_ns) * 1e9)
    return wall_ns - start_ns


def serve(settings: SimFollowerSettings, bus: Bus, stop: threading.Event) -> None:
    if settings.firmware == "simavr":
        from services.sim_follower.simavr_service import serve_simavr

        serve_simavr(settings, bus, stop)
        return
    scenario = load_world(settings)
    mono_ns = time.monotonic_ns()
    sim = make_simulator(settings, scenario, mono_ns)
    # World time 0 on the wall clock: the loop phase, or the shared start the simulated leader
    # devices also count from. Set after construction: a start still in the future would put
    # the simulator's first step before its boot (world time is negative until then).
    sim.start_ns = mono_ns - _since_start_ns(scenario, settings.scenario_start_ns, time.time_ns())
    link = Link(settings.host, settings.port)
    log.info(
        "follower simulator on tcp://%s:%d, scenario %s", settings.host, link.port, scenario.name
    )
    pub = bus.publisher(SIM_TRUTH)
    step_ns = round(1e9 / settings.step_hz)
    truth_every = max(1, round(settings.step_hz / settings.truth_hz))
    try:
        _loop(sim, link, pub, stop, step_ns, truth_every)
    finally:
        link.close()


def _loop(
    sim: Simulator,
    link: Link,
    pub: Publisher[SimTruth],
    stop: threading.Event,
    step_ns: int,
    truth_every: int,
) -> None:
    next_ns = time.monotonic_ns()
    ticks = 0
    ready: tuple[int, bytes] | None = None  # (due, bytes) of the READY after a reset
    while not stop.is_set():
        mono = time.monotonic_ns()
        if link.accept():
            # A port open resets the Mega and READY comes after its boot; sent at once it
            # could arrive while the host's serial open still flushes its input, and be lost.
            ready = (mono + BOOT_DELAY_NS, b"\x00" + sim.connect(mono))  # 0x00 flushes noise
        if ready is not None and mono >= ready[0]:
            link.write(ready[1])
            ready = None
        if ready is None:
            link.write(sim.advance(link.read(), mono))
        else:  # still booting: the world moves on, the board neither listens nor talks
            link.read()
            sim.advance(b"", mono)
        if ticks % truth_every == 0:
            pub.put(truth_message(sim, sim.truth(now_ns()), pub, mono))
        ticks += 1
        # Fixed rate on the monotonic clock; after a stall, continue from now.
        next_ns = max(next_ns + step_ns, time.monotonic_ns())
        stop.wait(max(0, next_ns - time.monotonic_ns()) / 1e9)


main = main_for(NAME, SimFollowerSettings, serve)

if __name__ == "__main__":
    main()
