"""Gateway decisions as pure state machines: command forwarding and serial-link health.

Time arrives as ``now_ns`` (the gateway's clock, same epoch as message deadlines); every
function returns a new frozen state, so the shell only performs the I/O it is told to.

Forwarding (docs/reliability.md):

* A MotionCommand is forwarded only while it is fresh by its stamp (at most
  ``command_max_age_s`` old, at most ``clock_tolerance_s`` ahead of the gateway's clock:
  ``dropped_stale``, ``dropped_future``) and ``now_ns <= deadline_ns`` (``dropped_late``), so
  a stale command with a far deadline moves nothing. One stamped before the last
  forwarded one is out of order and dropped too (``dropped_reordered``): a late duplicate
  must never undo a newer command. The order is kept against ``min(stamp, now)`` of the last
  forwarded command, so a stamp from the future cannot lock fresh commands out.
* When nothing has been forwarded for ``stale_after_s`` (default 0.06 s, three periods at
  50 Hz, so the wheels rest within 0.1 s of the last command), the stream is stale: send
  STOP, and repeat it every ``stop_repeat_s`` while it stays stale, so one lost STOP does not
  matter. The follower's own 250 ms watchdog stays the guarantee; STOP is the fast path.

Link (the shared supervisor, services/supervisor.py: reconnecting -> starting -> running ->
lost -> reconnecting ...; here "starting" is waiting for READY):

* After the port opens, READY must arrive within ``ready_timeout_s`` (3 s: a Mega's bootloader
  waits ~1 s after the DTR reset, then the sketch initialises four ToF sensors).
* While running, TELEMETRY must keep arriving: silence longer than ``telemetry_timeout_s``
  means the link is lost, as does a port error or a READY with the wrong protocol version.
* A lost link is closed, then reopened after an exponential back-off:
  ``backoff_initial_s * 2**(failures - 1)``, capped at ``backoff_max_s``; a READY resets it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from schemas.freshness import DEFAULT_CLOCK_TOLERANCE_S, Freshness, Verdict
from services import supervisor as sv
from services.gateway.protocol import PROTOCOL_VERSION

NS_PER_S = 1_000_000_000


class LinkError(Exception):
    """Base of this module's errors."""


class ParamsError(LinkError, ValueError):
    """Inconsistent timing parameters (a ValueError, so settings validation reports it)."""


@dataclass(frozen=True, slots=True)
class LinkParams:
    """Timing of forwarding and link supervision [s]."""

    stale_after_s: float = 0.06
    stop_repeat_s: float = 0.1
    command_max_age_s: float = 0.25
    clock_tolerance_s: float = DEFAULT_CLOCK_TOLERANCE_S
    ready_timeout_s: float = 3.0
    telemetry_timeout_s: float = 0.5
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 8.0

    def __post_init__(self) -> None:
        values = (
            self.stale_after_s,
            self.stop_repeat_s,
            self.ready_timeout_s,
            self.telemetry_timeout_s,
            self.backoff_initial_s,
            self.command_max_age_s,
        )
        if min(values) <= 0 or self.backoff_max_s < self.backoff_initial_s:
            raise ParamsError(f"timings must be > 0 and max >= initial back-off: {self}")
        if self.clock_tolerance_s < 0:
            raise ParamsError(f"clock_tolerance_s must be >= 0: {self}")

    @property
    def freshness(self) -> Freshness:
        return Freshness(self.command_max_age_s, self.clock_tolerance_s)

    @property
    def backoff(self) -> sv.Backoff:
        return sv.Backoff(self.backoff_initial_s, self.backoff_max_s)


def _ns(seconds: float) -> int:
    return round(seconds * NS_PER_S)


# --- forwarding -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Forwarder:
    """What has been forwarded and when; counters for the link status message."""

    last_forward_ns: int | None = None
    last_stamp_ns: int | None = None
    last_stop_ns: int | None = None
    forwarded: int = 0
    dropped_late: int = 0
    dropped_stale: int = 0
    dropped_future: int = 0
    dropped_reordered: int = 0
    stops_sent: int = 0


def on_command(
    fw: Forwarder, stamp_ns: int, deadline_ns: int, now_ns: int, params: LinkParams
) -> tuple[Forwarder, bool]:
    """Decide one command: ``(new state, True to forward it now)``."""
    verdict = params.freshness.judge(stamp_ns, now_ns)
    if verdict is Verdict.STALE:
        return replace(fw, dropped_stale=fw.dropped_stale + 1), False
    if verdict is Verdict.FUTURE:
        return replace(fw, dropped_future=fw.dropped_future + 1), False
    if now_ns > deadline_ns:
        return replace(fw, dropped_late=fw.dropped_late + 1), False
    if fw.last_stamp_ns is not None and stamp_ns < fw.last_stamp_ns:
        return replace(fw, dropped_reordered=fw.dropped_reordered + 1), False
    # A stamp up to the tolerance ahead is accepted, but the order is kept from "now": a
    # fresh command stamped after this moment must never be taken for an old one.
    new = replace(
        fw,
        last_forward_ns=now_ns,
        last_stamp_ns=min(stamp_ns, now_ns),
        last_stop_ns=None,
        forwarded=fw.forwarded + 1,
    )
    return new, True


def is_stale(fw: Forwarder, now_ns: int, params: LinkParams) -> bool:
    """True when no command was forwarded within ``stale_after_s`` (or none ever)."""
    return fw.last_forward_ns is None or now_ns - fw.last_forward_ns > _ns(params.stale_after_s)


def on_tick(fw: Forwarder, now_ns: int, params: LinkParams) -> tuple[Forwarder, bool]:
    """Periodic check: ``(new state, True to send STOP now)``."""
    if not is_stale(fw, now_ns, params):
        return fw, False
    if fw.last_stop_ns is not None and now_ns - fw.last_stop_ns < _ns(params.stop_repeat_s):
        return fw, False
    return replace(fw, last_stop_ns=now_ns, stops_sent=fw.stops_sent + 1), True


def next_tick_ns(fw: Forwarder, now_ns: int, params: LinkParams) -> int:
    """The earliest time ``on_tick`` could next ask for a STOP (for the shell's wait)."""
    if fw.last_forward_ns is not None and not is_stale(fw, now_ns, params):
        return fw.last_forward_ns + _ns(params.stale_after_s) + 1
    if fw.last_stop_ns is None:
        return now_ns
    return fw.last_stop_ns + _ns(params.stop_repeat_s)


# --- link supervision -------------------------------------------------------------------


def on_ready(link: sv.Link, now_ns: int, protocol_version: int) -> sv.Link:
    """READY received: run if the version matches, otherwise the link is lost."""
    if protocol_version != PROTOCOL_VERSION:
        reason = f"follower speaks protocol {protocol_version}, gateway {PROTOCOL_VERSION}"
        return sv.on_lost(link, now_ns, reason)
    return sv.on_running(link, now_ns)


def on_check(link: sv.Link, now_ns: int, params: LinkParams) -> sv.Link:
    """Apply the READY and TELEMETRY timeouts."""
    if link.phase is sv.Phase.STARTING and now_ns - link.since_ns > _ns(params.ready_timeout_s):
        return sv.on_lost(link, now_ns, f"no READY within {params.ready_timeout_s} s")
    if link.phase is sv.Phase.RUNNING and now_ns - link.last_rx_ns > _ns(
        params.telemetry_timeout_s
    ):
        return sv.on_lost(link, now_ns, f"no TELEMETRY for {params.telemetry_timeout_s} s")
    return link
