"""Sans-IO start-up and streaming state machine for a Leptrino sensor (h11-style: no I/O here).

Start-up sequence (docs/sources.md §1.8, following the katayama-ki and aky-u drivers):

1. ``STOPPING``: send STOP (0x33) and discard input until the line has been quiet for
   ``drain_quiet_s`` — the sensor may still be streaming from an earlier run, and stale data
   frames must not be taken for replies. If it keeps talking for ``drain_max_s`` the STOP is
   resent (it counts as an attempt).
2. ``PRODUCT_INFO`` (0x2A), then ``RATED_VALUES`` (0x2B): each reply is matched by cmd echo,
   result and exact length (KATAYAMA ``validate()``); anything else is counted and ignored.
3. ``STARTING``: send START (0x32); the 4-byte ack or a first data frame moves to
   ``STREAMING``.

Per request: a NAK (bad BCC at the sensor, SPEC113 §2.4.3) resends at once; result 04
(bad state) resends after ``bad_state_retry_s`` (KATAYAMA retries on 04); any other error
result is fatal; no reply within ``reply_timeout_s`` resends. After ``max_attempts`` sends
the start-up fails. While streaming, no data frame for ``stall_timeout_s`` raises
:class:`StreamStalled`, which the shell treats like a lost port.

Time arrives as ``now_ns`` (monotonic); outgoing bytes are collected with
:meth:`SensorSession.data_to_send`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from pydantic import BaseModel, ConfigDict, Field

from services.leader_sensor import leptrino as lp


class SessionError(Exception):
    """Base of errors raised by the session machine."""


class StartupFailed(SessionError):
    """The sensor did not complete start-up (fatal result code or too many attempts)."""


class StreamStalled(SessionError):
    """Streaming stopped: no data frame within the stall timeout."""


class Phase(Enum):
    """Where the session is in the start-up sequence."""

    IDLE = "idle"
    STOPPING = "stopping"
    PRODUCT_INFO = "product_info"
    RATED_VALUES = "rated_values"
    STARTING = "starting"
    STREAMING = "streaming"


class SessionParams(BaseModel):
    """Timing and retry limits of the start-up sequence."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    reply_timeout_s: float = Field(default=0.5, gt=0, description="Wait for a reply [s]")
    drain_quiet_s: float = Field(default=0.05, gt=0, description="Silence that ends drain [s]")
    drain_max_s: float = Field(default=1.0, gt=0, description="Drain before resending STOP [s]")
    bad_state_retry_s: float = Field(default=0.05, ge=0, description="Delay after result 04 [s]")
    max_attempts: int = Field(default=5, ge=1, description="Sends per request before failing")
    stall_timeout_s: float = Field(default=0.5, gt=0, description="No data while streaming [s]")


@dataclass(slots=True)
class SessionStats:
    """What the session saw besides the replies it wanted."""

    ignored_frames: int = 0
    naks: int = 0
    resends: int = 0
    bad_state: int = 0
    drained_bytes: int = 0
    data_frames: int = 0


_REQUEST = {
    Phase.STOPPING: lp.Command.STOP,
    Phase.PRODUCT_INFO: lp.Command.PRODUCT_INFO,
    Phase.RATED_VALUES: lp.Command.RATED_VALUES,
    Phase.STARTING: lp.Command.START,
}


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


@dataclass(slots=True)
class SensorSession:
    """Drives one connection from STOP to streaming; feed bytes and clock ticks."""

    params: SessionParams = field(default_factory=SessionParams)
    decoder: lp.FrameDecoder = field(default_factory=lp.FrameDecoder)
    stats: SessionStats = field(default_factory=SessionStats)
    phase: Phase = Phase.IDLE
    product_info: lp.ProductInfo | None = None
    rated_values: lp.RatedValues | None = None
    _out: bytearray = field(default_factory=bytearray)
    _attempts: int = 0
    _sent_ns: int = 0
    _resend_at_ns: int | None = None
    _last_rx_ns: int = 0
    _last_data_ns: int = 0

    def begin(self, now_ns: int) -> None:
        """Start the sequence: queue STOP and begin draining."""
        self._enter(Phase.STOPPING, now_ns)
        self._last_rx_ns = now_ns

    def stop(self) -> None:
        """Queue a STOP for an orderly shutdown."""
        self._out += lp.request(lp.Command.STOP)

    def data_to_send(self) -> bytes:
        """Bytes queued for the sensor since the last call."""
        out = bytes(self._out)
        self._out.clear()
        return out

    def receive(self, data: bytes, now_ns: int) -> list[lp.DataFrame]:
        """Feed received bytes; the data frames they carry once streaming."""
        if self.phase == Phase.STOPPING:
            # Stale stream bytes are discarded unparsed: they are not line faults.
            if data:
                self._last_rx_ns = now_ns
            self.stats.drained_bytes += len(data)
            return []
        frames = self.decoder.feed(data)
        samples: list[lp.DataFrame] = []
        for frame in frames:
            self._on_frame(frame, now_ns, samples)
        return samples

    def poll(self, now_ns: int) -> None:
        """Advance timers: drain end, scheduled resends, reply timeouts, stream stall."""
        if self.phase == Phase.STOPPING:
            self._poll_drain(now_ns)
        elif self.phase == Phase.STREAMING:
            if now_ns - self._last_data_ns > _ns(self.params.stall_timeout_s):
                raise StreamStalled(f"no data for {self.params.stall_timeout_s} s")
        elif self._resend_due(now_ns):
            self._send(now_ns)

    def _resend_due(self, now_ns: int) -> bool:
        if self._resend_at_ns is not None:
            return now_ns >= self._resend_at_ns
        return now_ns - self._sent_ns > _ns(self.params.reply_timeout_s)

    # ------------------------------------------------------------------ internals

    def _enter(self, phase: Phase, now_ns: int) -> None:
        self.phase = phase
        self._attempts = 0
        self._send(now_ns)

    def _send(self, now_ns: int) -> None:
        if self._attempts >= self.params.max_attempts:
            raise StartupFailed(f"{self.phase.value}: no valid reply after {self._attempts} sends")
        if self._attempts:
            self.stats.resends += 1
        self._attempts += 1
        self._sent_ns = now_ns
        self._resend_at_ns = None
        self._out += lp.request(_REQUEST[self.phase])

    def _poll_drain(self, now_ns: int) -> None:
        quiet = now_ns - self._last_rx_ns >= _ns(self.params.drain_quiet_s)
        if quiet and now_ns - self._sent_ns >= _ns(self.params.drain_quiet_s):
            self.decoder = lp.FrameDecoder()
            self._enter(Phase.PRODUCT_INFO, now_ns)
        elif now_ns - self._sent_ns > _ns(self.params.drain_max_s):
            self._send(now_ns)

    def _on_frame(self, frame: lp.Frame, now_ns: int, samples: list[lp.DataFrame]) -> None:
        if isinstance(frame, lp.Nak):
            self.stats.naks += 1
            if self.phase != Phase.STREAMING:
                self._send(now_ns)
            return
        if self.phase == Phase.STREAMING:
            data = lp.parse_data_body(frame.body)
            if data is None:
                self.stats.ignored_frames += 1
            else:
                self._accept_data(data, now_ns, samples)
            return
        try:
            reply = lp.parse_reply(frame.body)
        except lp.ParseError:
            self.stats.ignored_frames += 1
            return
        self._on_reply(reply, now_ns, samples)

    def _on_reply(self, reply: lp.Reply, now_ns: int, samples: list[lp.DataFrame]) -> None:
        cmd = _REQUEST[self.phase]
        if isinstance(reply, lp.ErrorReply) and reply.cmd == cmd:
            self._on_error(reply, now_ns)
        elif self.phase == Phase.PRODUCT_INFO and isinstance(reply, lp.ProductInfo):
            self.product_info = reply
            self._enter(Phase.RATED_VALUES, now_ns)
        elif self.phase == Phase.RATED_VALUES and isinstance(reply, lp.RatedValues):
            self._accept_rated(reply, now_ns)
        elif self.phase == Phase.STARTING and self._is_start_reply(reply):
            self.phase = Phase.STREAMING
            self._last_data_ns = now_ns
            if isinstance(reply, lp.DataFrame):
                self._accept_data(reply, now_ns, samples)
        else:
            self.stats.ignored_frames += 1

    def _accept_data(self, data: lp.DataFrame, now_ns: int, out: list[lp.DataFrame]) -> None:
        self.stats.data_frames += 1
        self._last_data_ns = now_ns
        out.append(data)

    def _on_error(self, reply: lp.ErrorReply, now_ns: int) -> None:
        if reply.result != lp.Result.BAD_STATE:
            raise StartupFailed(f"{self.phase.value}: sensor result 0x{reply.result:02X}")
        self.stats.bad_state += 1
        self._resend_at_ns = now_ns + _ns(self.params.bad_state_retry_s)

    def _accept_rated(self, rated: lp.RatedValues, now_ns: int) -> None:
        if not all(v > 0 for v in rated.all):
            # SPEC113: rated values are always positive; zero would make scaling meaningless.
            raise StartupFailed(f"rated values not positive: {rated.all}")
        self.rated_values = rated
        self._enter(Phase.STARTING, now_ns)

    @staticmethod
    def _is_start_reply(reply: lp.Reply) -> bool:
        if isinstance(reply, lp.Ack):
            return reply.cmd == lp.Command.START
        return isinstance(reply, lp.DataFrame) and reply.cmd == lp.Command.START
