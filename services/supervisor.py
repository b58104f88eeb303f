"""Device link supervision as a pure state machine: open, run, lose, back off, reopen.

One home for what the device drivers (gateway's serial link, leader_sensor's force sensor,
vision's camera) share: a link starts ``reconnecting`` with an open due at once; an open
that fails, or a link that is lost and closed, schedules the next open after an exponential
back-off (``initial_s * 2**(failures - 1)``, capped at ``max_s``); the link running again
resets it. Time arrives as ``now_ns``; every function returns a new frozen state, so a shell
only performs the I/O it is told to. What counts as running (a handshake, a first frame) and
as lost (a timeout, a read error) is the driver's own: it calls these functions then.

Phases: reconnecting -> starting -> running -> lost -> reconnecting ... (the shell closes a
lost device, then calls :func:`on_closed`); a failed open goes from reconnecting or starting
straight back to reconnecting.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from schemas.messages import DeviceState

NS_PER_S = 1_000_000_000


class BackoffError(ValueError):
    """Back-off limits that are not positive (a ValueError, so settings validation names it)."""


@dataclass(frozen=True, slots=True)
class Backoff:
    """Exponential reopen delay [s]: ``initial_s``, doubling per failure up to ``max_s``."""

    initial_s: float
    max_s: float

    def __post_init__(self) -> None:
        if self.initial_s <= 0 or self.max_s <= 0:
            raise BackoffError(f"back-off delays must be > 0: {self}")

    def delay_s(self, failures: int) -> float:
        """Delay before the next open after ``failures`` consecutive failures (>= 1)."""
        exponent = min(max(failures - 1, 0), 30)  # 2**30 already beats any cap
        return min(self.max_s, self.initial_s * 2.0**exponent)


class Phase(StrEnum):
    """Where a device link is."""

    RECONNECTING = "reconnecting"  # closed; the next open is due at ``retry_at_ns``
    STARTING = "starting"  # open, not yet running (a handshake, a first frame)
    RUNNING = "running"
    LOST = "lost"  # a fault was seen; the shell closes the device next


# The DeviceStatus state of each phase, for a driver that publishes its phase as it is.
DEVICE_STATE: dict[Phase, DeviceState] = {
    Phase.RECONNECTING: "reconnecting",
    Phase.STARTING: "starting",
    Phase.RUNNING: "ok",
    Phase.LOST: "fault",
}


@dataclass(frozen=True, slots=True)
class Link:
    """One device link's state. Starts reconnecting with an open due at once."""

    phase: Phase = Phase.RECONNECTING
    since_ns: int = 0  # when the phase was entered
    retry_at_ns: int = 0
    failures: int = 0  # consecutive failed opens or losses since the link last ran
    last_rx_ns: int = 0  # the device's last sign of life (set by on_opened, on_running, on_rx)
    reason: str = ""  # why the link is not running, for the status message
    reconnects: int = 0  # times the link was lost


def should_open(link: Link, now_ns: int) -> bool:
    """True when the shell should try to open the device now."""
    return link.phase is Phase.RECONNECTING and now_ns >= link.retry_at_ns


def retry_in_s(link: Link, now_ns: int) -> float:
    """Seconds until the next open is due (0 when due, or when not reconnecting)."""
    if link.phase is not Phase.RECONNECTING:
        return 0.0
    return max(0, link.retry_at_ns - now_ns) / NS_PER_S


def _retry(link: Link, now_ns: int, backoff: Backoff, reason: str) -> Link:
    failures = link.failures + 1
    return replace(
        link,
        phase=Phase.RECONNECTING,
        since_ns=now_ns,
        retry_at_ns=now_ns + round(backoff.delay_s(failures) * NS_PER_S),
        failures=failures,
        reason=reason,
    )


def on_opened(link: Link, now_ns: int) -> Link:
    """The device opened: starting, its silence timer from now."""
    return replace(link, phase=Phase.STARTING, since_ns=now_ns, last_rx_ns=now_ns, reason="")


def on_open_failed(link: Link, now_ns: int, backoff: Backoff, reason: str) -> Link:
    """The device would not open (or start): schedule the next attempt."""
    return _retry(link, now_ns, backoff, reason)


def on_running(link: Link, now_ns: int) -> Link:
    """The device runs: the back-off starts over."""
    return replace(
        link, phase=Phase.RUNNING, since_ns=now_ns, last_rx_ns=now_ns, failures=0, reason=""
    )


def on_rx(link: Link, now_ns: int) -> Link:
    """A sign of life from the device (refreshes its silence timer)."""
    return replace(link, last_rx_ns=now_ns)


def on_lost(link: Link, now_ns: int, reason: str) -> Link:
    """A fault on an open link; one already lost or closed is not lost (or counted) again."""
    if link.phase in (Phase.LOST, Phase.RECONNECTING):
        return link
    return replace(
        link, phase=Phase.LOST, since_ns=now_ns, reason=reason, reconnects=link.reconnects + 1
    )


def on_closed(link: Link, now_ns: int, backoff: Backoff, reason: str | None = None) -> Link:
    """The shell closed a lost device: reopen after the back-off (``reason`` replaces why)."""
    return _retry(link, now_ns, backoff, link.reason if reason is None else reason)
