"""sim_follower with ``firmware: simavr``: the real firmware's ELF behind the same TCP port.

The shell around :class:`~services.sim_follower.simavr_process.Harness` (the simulated MCU
and its board) and :class:`~services.sim_follower.simavr_body.SimavrBody` (robot and world):
every step it moves the host's bytes into the MCU's UART and the MCU's bytes back to the
host, steps the body on the drivers' reported step rates, sends the ToF ranges and end
switches back, and publishes sim/truth. A new TCP connection resets the MCU, as a port open
resets a Mega (DTR), and holds it in reset for the bootloader's time.
"""

from __future__ import annotations

import logging
import threading
import time

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, Publisher
from services.common.runner import DeviceUnavailable
from services.sim_follower import simavr_link as link
from services.sim_follower import truth as tr
from services.sim_follower.simavr_body import LinkMonitor, SimavrBody
from services.sim_follower.simavr_process import (
    ELF_CANDIDATES,
    HARNESS_CANDIDATES,
    Harness,
    HarnessError,
    find,
)

log = logging.getLogger("lfr.sim_follower.simavr")
# Host bytes waiting for the MCU's UART, at most (about 1.4 s of the line): a USB-serial
# bridge's buffers. More would block the bridge loop on the harness's pipe.
MAX_BACKLOG = 16_384
MAX_READ = 65_536  # host bytes taken per step: the rest of a flood waits in TCP


def truth_message(
    body: SimavrBody, monitor: LinkMonitor, pub: Publisher[SimTruth], mono_ns: int
) -> SimTruth:
    """Ground truth on the wire, the last command's age on the simulated MCU's clock: the
    firmware's watchdog runs on it, and a simulator that falls behind the wall clock must
    not look like a slow watchdog (or hide one)."""
    return tr.truth_message(
        body.truth(mono_ns, monitor),
        pub.header(),
        world=body.world,
        segments=body.segments,
        footprint=body.params.robot.footprint,
        last_command_age_s=monitor.command_age_s(body.last_cycle, body.frequency_hz),
        commands_received=monitor.commands_received,
    )


def start_harness(harness: str | None, elf: str | None, report_us: int, speed: float) -> Harness:
    try:
        h = Harness(
            find(elf, ELF_CANDIDATES, "firmware ELF"),
            find(harness, HARNESS_CANDIDATES, "simavr harness"),
            speed=speed,
            report_us=report_us,
        )
        for rec in h.poll(5.0):
            if isinstance(rec, link.Hello):
                log.info(
                    "simavr harness up: %d Hz, report every %d us", rec.frequency_hz, rec.report_us
                )
        return h
    except HarnessError as exc:
        raise DeviceUnavailable(str(exc)) from exc


class Bridge:
    """One step of the TCP <-> MCU bridge; the I/O objects are passed in."""

    def __init__(self, body: SimavrBody, harness: Harness, boot_hold_us: int) -> None:
        self.body = body
        self.harness = harness
        self.monitor = LinkMonitor()
        self.boot_hold_us = boot_hold_us
        self.switches: tuple[bool, bool] | None = None
        self.events = 0
        self.status: link.Status | None = None
        self.host_dropped = 0  # host bytes beyond MAX_BACKLOG, lost
        self._pace_mark: tuple[int, int] | None = None  # (cycle, mono ns)

    def _pace(self, cycle: int, mono_ns: int) -> None:
        """Log how fast simulated time runs against the wall clock, every 10 s."""
        if self._pace_mark is None:
            self._pace_mark = (cycle, mono_ns)
            return
        c0, m0 = self._pace_mark
        if mono_ns - m0 >= 10_000_000_000:
            ratio = (cycle - c0) / self.body.frequency_hz / ((mono_ns - m0) / 1e9)
            log.log(logging.WARNING if ratio < 0.95 else logging.INFO,
                    "simulated MCU time runs at %.2f x the wall clock", ratio)  # fmt: skip
            self._pace_mark = (cycle, mono_ns)

    def connected(self) -> None:
        """A port open: the MCU resets and sits in its bootloader for a while."""
        self.monitor.reset()
        self.harness.send(link.reset(self.boot_hold_us))

    def step(self, rx: bytes, mono_ns: int) -> bytes:
        """Host bytes in; MCU bytes out. Raises HarnessError if the harness died."""
        if rx and self.monitor.backlog(self.status) + len(rx) > MAX_BACKLOG:
            # A host writing faster than 115200 bd can carry (TCP has no baud rate): beyond
            # what a USB-serial bridge buffers, bytes are lost, as they would be on the board.
            if self.host_dropped // 1_000_000 != (self.host_dropped + len(rx)) // 1_000_000 or (
                self.host_dropped == 0
            ):
                log.warning("host writes faster than the line: %d bytes dropped so far",
                            self.host_dropped + len(rx))  # fmt: skip
            self.host_dropped += len(rx)
            rx = b""
        if rx:
            self.monitor.from_host(rx, mono_ns)
            self.harness.send(link.uart(rx))
        out = bytearray()
        for rec in self.harness.poll():
            if isinstance(rec, link.UartOut):
                out += rec.data
            elif isinstance(rec, link.Status):
                self.status = rec
                self.body.on_status(rec, mono_ns)
                self.monitor.on_status(rec)
                self._pace(rec.cycle, mono_ns)
            elif isinstance(rec, link.Event):
                self.events += 1
                log.info("simavr: %s (cycle %d)", rec.text, rec.cycle)
        self.monitor.from_mcu(bytes(out))
        sw = self.body.switches()
        cmds = self.body.sense(mono_ns)
        if sw != self.switches:
            self.switches = sw
            cmds += link.switches(*sw)
        self.harness.send(cmds)
        return bytes(out)


def run(
    body: SimavrBody,
    harness: Harness,
    tcp: object,
    pub: Publisher[SimTruth],
    stop: threading.Event,
    step_ns: int,
    truth_every: int,
    boot_hold_us: int,
) -> None:
    """The loop: fixed rate on the monotonic clock, as the model path's."""
    from services.sim_follower.service import Link

    assert isinstance(tcp, Link)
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
            pub.put(truth_message(body, bridge.monitor, pub, mono))
        ticks += 1
        next_ns = max(next_ns + step_ns, time.monotonic_ns())
        stop.wait(max(0, next_ns - time.monotonic_ns()) / 1e9)


def serve_simavr(settings: object, bus: Bus, stop: threading.Event) -> None:
    """serve() for ``firmware: simavr`` (settings: SimFollowerSettings)."""
    import numpy as np

    from services.scenario import World
    from services.sim_follower import service as svc

    assert isinstance(settings, svc.SimFollowerSettings)
    scenario = svc.load_world(settings)
    world = scenario.world if scenario.world is not None else World()
    mono_ns = time.monotonic_ns()
    body = SimavrBody(
        world,
        settings.sim,
        np.random.default_rng(settings.seed),
        start_ns=mono_ns,
        period_s=scenario.duration_s if scenario.loop else None,
    )
    body.start_ns = mono_ns - svc._since_start_ns(
        scenario, settings.scenario_start_ns, time.time_ns()
    )
    s = settings.simavr
    harness = start_harness(s.harness, s.elf, s.report_us, s.speed)
    try:
        tcp = svc.Link(settings.host, settings.port)
    except BaseException:
        harness.close()
        raise
    log.info(
        "follower on simavr (tcp://%s:%d), scenario %s", settings.host, tcp.port, scenario.name
    )
    pub = bus.publisher(SIM_TRUTH)
    step_ns = round(1e9 / settings.step_hz)
    truth_every = max(1, round(settings.step_hz / settings.truth_hz))
    try:
        run(body, harness, tcp, pub, stop, step_ns, truth_every, s.boot_hold_ms * 1000)
    finally:
        tcp.close()
        harness.close()
