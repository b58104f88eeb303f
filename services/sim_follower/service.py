"""sim_follower: the follower robot in software, behind the serial protocol on a TCP port.

Serves docs/protocol.md on ``tcp://host:port`` (the gateway opens ``socket://host:port``;
the shell kit's SocketDevice). One client at a time, a newer connection replacing an older
one; each is a Mega reset (a port open): firmware state cleared, motors stopped, READY after
the boot (services/sim_follower/launch.py). The world steps at ``step_hz`` on the monotonic
clock whether or not a client is connected, so with no host the watchdog keeps the motors
stopped. Subscribes: nothing. Publishes: sim/truth (SimTruth) at ``truth_hz``: pose, wheel
speeds, lift/arm, outriggers, watchdog, collisions, clearance, obstacles.
Config: config/sim_follower.yaml (``scenario`` relative to the config dir: its ``world`` and
``loop``; ``host``, ``port``, ``step_hz``, ``truth_hz``, ``seed``, ``sim``;
``scenario_start_ns``: Unix time [ns] of world time 0, shared with the simulated leader
devices, default the loop phase; ``firmware``: ``model`` (services/sim_follower/firmware.py)
or ``simavr``, the real ELF on the simavr harness (simavr_service.py), env
SIM_FOLLOWER_FIRMWARE; ``simavr``: the harness's paths and rates).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Literal

from pydantic import Field

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, Publisher
from services.common.clock import now_ns
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ConfigError, ServiceSettings, resolve_config_file
from services.common.socket_device import SocketDevice
from services.scenario import Scenario, ScenarioError, load_scenario
from services.sim_follower.launch import PortOpenReset, make_simulator, model_truth, since_start_ns
from services.sim_follower.simavr_process import SimavrSettings
from services.sim_follower.simulator import SimParams, Simulator

NAME = "sim_follower"
SUBSCRIBES = ()
PUBLISHES = (SIM_TRUTH,)

log = logging.getLogger("lfr.sim_follower")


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


def load_world(settings: SimFollowerSettings) -> Scenario:
    try:
        return load_scenario(resolve_config_file(settings.scenario))
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from exc


def listen(host: str, port: int) -> SocketDevice:
    """The follower's TCP end: lossy, as a UART whose host does not read loses frames."""
    try:
        return SocketDevice(host, port)
    except OSError as exc:
        raise DeviceUnavailable(f"cannot listen on {host}:{port}: {exc}") from exc


def pacing(settings: SimFollowerSettings) -> tuple[int, int]:
    """The world step [ns] and the steps per sim/truth message."""
    return round(1e9 / settings.step_hz), max(1, round(settings.step_hz / settings.truth_hz))


def serve(settings: SimFollowerSettings, bus: Bus, stop: threading.Event) -> None:
    scenario = load_world(settings)
    if settings.firmware == "simavr":
        from services.sim_follower.simavr_service import serve_simavr

        return serve_simavr(settings, scenario, bus, stop)
    mono_ns = time.monotonic_ns()
    since = since_start_ns(scenario, settings.scenario_start_ns, time.time_ns())
    s = settings
    sim = make_simulator(scenario, s.sim, s.seed, s.step_hz, mono_ns, since)
    tcp = listen(settings.host, settings.port)
    log.info("follower simulator on %s, scenario %s", tcp.url, scenario.name)
    try:
        _loop(sim, tcp, bus.publisher(SIM_TRUTH), stop, *pacing(settings))
    finally:
        tcp.close()


def _loop(
    sim: Simulator,
    tcp: SocketDevice,
    pub: Publisher[SimTruth],
    stop: threading.Event,
    step_ns: int,
    truth_every: int,
) -> None:
    next_ns = time.monotonic_ns()
    ticks = 0
    reset = PortOpenReset()
    while not stop.is_set():
        mono = time.monotonic_ns()
        if tcp.accept():
            reset.opened(mono, sim.connect(mono))
        tcp.write(reset.due(mono))
        if reset.booting:  # the world moves on, the board neither listens nor talks
            tcp.read()
            sim.advance(b"", mono)
        else:
            tcp.write(sim.advance(tcp.read(), mono))
        if ticks % truth_every == 0:
            pub.put(model_truth(sim, sim.truth(now_ns()), pub.header(), mono))
        ticks += 1
        # Fixed rate on the monotonic clock; after a stall, continue from now.
        next_ns = max(next_ns + step_ns, time.monotonic_ns())
        stop.wait(max(0, next_ns - time.monotonic_ns()) / 1e9)


main = main_for(NAME, SimFollowerSettings, serve)

if __name__ == "__main__":
    main()
