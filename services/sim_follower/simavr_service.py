"""sim_follower with ``firmware: simavr``: the real firmware's ELF behind the same TCP port.

The shell around :class:`~services.sim_follower.simavr_process.Harness` (the simulated MCU
and its board) and :class:`~services.sim_follower.simavr_bridge.Bridge` (every step: the
host's bytes into the MCU's UART and back, the body stepped, sensors fed, a new TCP
connection a reset held for the bootloader's time); it publishes sim/truth.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, Publisher
from services.common.runner import DeviceUnavailable
from services.common.socket_device import SocketDevice
from services.scenario import Scenario, World
from services.sim_follower.launch import since_start_ns
from services.sim_follower.service import SimFollowerSettings, listen, pacing
from services.sim_follower.simavr_body import SimavrBody
from services.sim_follower.simavr_bridge import MAX_READ, Bridge, simavr_truth, start_harness
from services.sim_follower.simavr_process import Harness, HarnessError

log = logging.getLogger("lfr.sim_follower.simavr")


def run(
    body: SimavrBody,
    harness: Harness,
    tcp: SocketDevice,
    pub: Publisher[SimTruth],
    stop: threading.Event,
    step_ns: int,
    truth_every: int,
    boot_hold_us: int,
) -> None:
    """The loop: fixed rate on the monotonic clock, as the model path's."""
    bridge = Bridge(body, harness, boot_hold_us)
    next_ns = time.monotonic_ns()
    ticks = 0
    while not stop.is_set():
        mono = time.monotonic_ns()
        if tcp.accept():
            bridge.connected()
        try:
            tcp.write(bridge.step(tcp.read(MAX_READ), mono))
        except HarnessError as exc:
            raise DeviceUnavailable(f"simavr harness died: {exc}") from exc
        if ticks % truth_every == 0:
            pub.put(simavr_truth(body, bridge.monitor, pub.header(), mono))
        ticks += 1
        next_ns = max(next_ns + step_ns, time.monotonic_ns())
        stop.wait(max(0, next_ns - time.monotonic_ns()) / 1e9)


def serve_simavr(
    settings: SimFollowerSettings, scenario: Scenario, bus: Bus, stop: threading.Event
) -> None:
    """serve() for ``firmware: simavr``."""
    world = scenario.world if scenario.world is not None else World()
    mono_ns = time.monotonic_ns()
    period = scenario.duration_s if scenario.loop else None
    rng = np.random.default_rng(settings.seed)
    body = SimavrBody(world, settings.sim, rng, start_ns=mono_ns, period_s=period)
    body.start_ns = mono_ns - since_start_ns(scenario, settings.scenario_start_ns, time.time_ns())
    s = settings.simavr
    try:
        harness = start_harness(s)
    except HarnessError as exc:
        raise DeviceUnavailable(str(exc)) from exc
    try:
        tcp = listen(settings.host, settings.port)
    except BaseException:
        harness.close()
        raise
    log.info("follower on simavr (%s), scenario %s", tcp.url, scenario.name)
    step_ns, truth_every = pacing(settings)
    try:
        pub = bus.publisher(SIM_TRUTH)
        run(body, harness, tcp, pub, stop, step_ns, truth_every, s.boot_hold_ms * 1000)
    finally:
        tcp.close()
        harness.close()
