"""The gateway's state and decisions, sans-IO: the shell only moves bytes and messages.

:class:`GatewaySession` holds the codec, the link supervisor (services/supervisor.py with the
gateway's READY/TELEMETRY rules in services/gateway/link.py), the command forwarder and the
obstacle tracker. The shell tells it what happened to the port (opened, failed, closed, a
read or write error) and hands it received bytes and bus commands; it answers with the wire
bytes to write, the telemetry to publish, and whether the link status changed. Time arrives
as ``now_ns``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from schemas.messages import DeviceState, MotionCommand
from services import supervisor as sv
from services.gateway import link as lk
from services.gateway import obstacle as ob
from services.gateway import protocol as pr
from services.gateway.telemetry import frame_from_command

log = logging.getLogger("lfr.gateway")

# One TELEMETRY frame and the obstacle estimates it gave, for the shell to publish.
Telemetry = tuple[pr.TelemetryFrame, tuple[ob.SensorEstimate, ...]]


@dataclass
class GatewaySession:
    """One gateway's link, forwarding and obstacle state; see the module docstring."""

    params: lk.LinkParams = field(default_factory=lk.LinkParams)
    obstacle: ob.ObstacleParams = field(default_factory=ob.ObstacleParams)
    decoder: pr.Decoder = field(default_factory=pr.Decoder)
    link: sv.Link = field(default_factory=sv.Link)
    fw: lk.Forwarder = field(default_factory=lk.Forwarder)
    tracker: ob.ObstacleTracker = field(default_factory=ob.ObstacleTracker)
    seq: int = 0
    telemetry: int = 0
    write_errors: int = 0
    dropped_link_down: int = 0  # commands that came while the link was not running

    @property
    def running(self) -> bool:
        return self.link.phase is sv.Phase.RUNNING

    @property
    def state(self) -> DeviceState:
        return sv.DEVICE_STATE[self.link.phase]

    # --- what happened to the port --------------------------------------------------

    def opened(self, now_ns: int) -> None:
        """A fresh port: a fresh codec and obstacle filter, then wait for READY."""
        self.decoder, self.tracker = pr.Decoder(), ob.ObstacleTracker()
        self.link = sv.on_opened(self.link, now_ns)

    def open_failed(self, now_ns: int, reason: str) -> None:
        self.link = sv.on_open_failed(self.link, now_ns, self.params.backoff, reason)

    def closed(self, now_ns: int) -> None:
        self.link = sv.on_closed(self.link, now_ns, self.params.backoff)

    def lost(self, now_ns: int, reason: str) -> None:
        """A read or write error (or the peer gone)."""
        if self.link.phase is not sv.Phase.LOST:
            log.warning("follower link lost: %s", reason)
        self.link = sv.on_lost(self.link, now_ns, reason)

    def write_failed(self, now_ns: int, reason: str) -> None:
        self.write_errors += 1
        self.lost(now_ns, reason)

    # --- bytes and commands ---------------------------------------------------------

    def wire(self, frame: pr.Frame) -> bytes | None:
        """``frame`` encoded with the next sequence number, or None unless running. The
        number is spent by :meth:`wrote`, once the bytes are out."""
        return pr.encode(frame, self.seq) if self.running else None

    def wrote(self) -> None:
        self.seq = pr.next_seq(self.seq)

    def receive(self, data: bytes, now_ns: int) -> tuple[list[Telemetry], bool]:
        """Decode received bytes: the telemetry to publish, and True if READY changed the link."""
        out: list[Telemetry] = []
        changed = False
        for decoded in self.decoder.feed(data) if data else ():
            frame = decoded.frame
            if isinstance(frame, pr.ReadyFrame):
                self.link = lk.on_ready(self.link, now_ns, frame.protocol_version)
                changed = True
            elif isinstance(frame, pr.TelemetryFrame) and self.running:
                self.link = sv.on_rx(self.link, now_ns)
                out.append((frame, self._track(frame)))
        return out, changed

    def _track(self, t: pr.TelemetryFrame) -> tuple[ob.SensorEstimate, ...]:
        self.telemetry += 1
        self.tracker, est = ob.update(
            self.tracker, t.ranges_mm, t.range_status, t.uptime_ms, self.obstacle
        )
        return est

    def command(self, msg: MotionCommand, now_ns: int) -> pr.MotionFrame | None:
        """The frame to forward for a bus command, or None (late, stale, link down...)."""
        if not self.running:
            # Not "forwarded": nothing is written before READY, and the count must say so.
            self.dropped_link_down += 1
            return None
        self.fw, forward = lk.on_command(
            self.fw, msg.header.stamp_ns, msg.deadline_ns, now_ns, self.params
        )
        return frame_from_command(msg) if forward else None

    # --- the clock ------------------------------------------------------------------

    def check(self, now_ns: int) -> tuple[bool, bool]:
        """Apply the link timeouts: ``(close the port now, say so first)``. The loss is
        announced before closing (closing a socket:// port can sleep for 0.3 s) unless a read
        or write error already did."""
        was = self.link.phase
        self.link = lk.on_check(self.link, now_ns, self.params)
        lost = self.link.phase is sv.Phase.LOST
        return lost, lost and was is not sv.Phase.LOST

    def stale_stop(self, now_ns: int) -> pr.StopFrame | None:
        """STOP when the command stream went stale (repeated every ``stop_repeat_s``)."""
        if not self.running:
            return None
        self.fw, stop = lk.on_tick(self.fw, now_ns, self.params)
        return pr.StopFrame(pr.StopReason.STREAM_STALE) if stop else None

    def counters(self) -> dict[str, int]:
        """follower/link's counters: decoder rejections, forwarding, reconnects, I/O."""
        c = {f"rejected_{r.value}": n for r, n in self.decoder.rejected.items()}
        return c | {
            "frames_accepted": self.decoder.accepted,
            "telemetry": self.telemetry,
            "forwarded": self.fw.forwarded,
            "dropped_late": self.fw.dropped_late,
            "dropped_stale": self.fw.dropped_stale,
            "dropped_future": self.fw.dropped_future,
            "dropped_reordered": self.fw.dropped_reordered,
            "stops_sent": self.fw.stops_sent,
            "reconnects": self.link.reconnects,
            "write_errors": self.write_errors,
            "dropped_link_down": self.dropped_link_down,
        }
