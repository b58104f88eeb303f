"""The TCP <-> simulated-MCU bridge of ``firmware: simavr``, one step at a time (I/O passed in).

Every step moves the host's bytes into the MCU's UART and the MCU's bytes back, steps the
body (services/sim_follower/simavr_body.py) on the drivers' reported step rates, and sends the
ToF ranges and end switches back to the harness. A port open resets the MCU (as DTR resets a
Mega) and holds it in reset for the bootloader's time. :func:`simavr_truth` is this path's
SimTruth, the last command's age on the simulated MCU's clock.
"""

from __future__ import annotations

import logging

from schemas.messages import Header, SimTruth
from services.sim_follower import simavr_link as link
from services.sim_follower import truth as tr
from services.sim_follower.simavr_body import LinkMonitor, SimavrBody
from services.sim_follower.simavr_process import (
    ELF_CANDIDATES,
    HARNESS_CANDIDATES,
    Harness,
    SimavrSettings,
    find,
)

log = logging.getLogger("lfr.sim_follower.simavr")
# Host bytes waiting for the MCU's UART, at most (about 1.4 s of the line): a USB-serial
# bridge's buffers. More would block the bridge loop on the harness's pipe.
MAX_BACKLOG = 16_384
MAX_READ = 65_536  # host bytes taken per step: the rest of a flood waits in TCP


def simavr_truth(body: SimavrBody, monitor: LinkMonitor, header: Header, mono_ns: int) -> SimTruth:
    """Ground truth on the wire, the last command's age on the simulated MCU's clock: the
    firmware's watchdog runs on it, and a simulator that falls behind the wall clock must
    not look like a slow watchdog (or hide one)."""
    return tr.truth_message(
        body.truth(mono_ns, monitor),
        header,
        world=body.world,
        segments=body.segments,
        footprint=body.params.robot.footprint,
        last_command_age_s=monitor.command_age_s(body.last_cycle, body.frequency_hz),
        commands_received=monitor.commands_received,
    )


def start_harness(s: SimavrSettings) -> Harness:
    """Spawn the harness on the firmware ELF; raises HarnessError when it will not start."""
    h = Harness(
        find(s.elf, ELF_CANDIDATES, "firmware ELF"),
        find(s.harness, HARNESS_CANDIDATES, "simavr harness"),
        speed=s.speed,
        report_us=s.report_us,
    )
    for rec in h.poll(5.0):
        if isinstance(rec, link.Hello):
            log.info(
                "simavr harness up: %d Hz, report every %d us", rec.frequency_hz, rec.report_us
            )
    return h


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
            log.log(
                logging.WARNING if ratio < 0.95 else logging.INFO,
                "simulated MCU time runs at %.2f x the wall clock",
                ratio,
            )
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
                log.warning(
                    "host writes faster than the line: %d bytes dropped so far",
                    self.host_dropped + len(rx),
                )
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
