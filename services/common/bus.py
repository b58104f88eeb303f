"""The bus: typed publishers and subscribers over one Zenoh session.

This module is the only code in the project that talks to zenoh. zenoh-python runs
subscriber callbacks on its own threads and forbids blocking or calling zenoh there, so a
callback here only appends the raw bytes to a bounded inbox and wakes the service thread.
Decoding and validation happen in the service thread when it polls: a payload that fails
validation is counted, logged (rate-limited) and dropped, and the service carries on.

Publishers take priority, congestion control and express from the topic registry
(:class:`schemas.topics.Qos`). A BLOCK put waits while the transmission queue towards a peer is
full; zenoh waits at most ``transport/link/tx/queue/congestion_control/block/wait_before_close``
and then closes that peer's transport ("Unable to push non droppable network message ...
Closing transport!") and the put returns. Zenoh's default is 5 s; every session here sets
:data:`BLOCK_WAIT_BEFORE_CLOSE_US`, so a service loop stalls at most that long per frozen
subscriber (a killed one closes its socket and costs nothing).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import zenoh
from pydantic import ValidationError

from schemas.messages import Header, Message
from schemas.topics import DEFAULT_ROBOT_ID, Qos, Topic, alive_key
from services.common.clock import now_ns
from services.common.settings import ZenohSettings

M = TypeVar("M", bound=Message)
T = TypeVar("T")

log = logging.getLogger(__name__)

# The longest a BLOCK put may wait for room before zenoh gives that peer up [µs]. A peer's
# socket buffers take seconds of our traffic, so the queue stays full only behind a reader
# stopped for seconds (or briefly, while our own sending thread waits for a CPU); a frozen
# reader then stalls the loop once for this long, and the robot stops meanwhile (the gateway's
# 100 ms stream watchdog, the firmware's 250 ms one). Long enough that a starved but live host
# does not trip it: see docs/reliability.md, "QoS per key", for the puts measured under load.
BLOCK_WAIT_BEFORE_CLOSE_US = 1_000_000


class BusError(Exception):
    """The Zenoh session could not be opened or used."""


@dataclass(frozen=True, slots=True)
class RawSample:
    """Bytes as they arrived, before any decoding."""

    key: str
    payload: bytes
    encoding: str
    recv_ns: int


@dataclass(frozen=True, slots=True)
class Received(Generic[M]):
    """A validated message with the key it came on and when it arrived."""

    msg: M
    key: str
    recv_ns: int


class RateLimitedLog:
    """Log the first occurrence, then at most one summary line per ``interval_s``."""

    def __init__(self, logger: logging.Logger, interval_s: float = 5.0) -> None:
        self._logger = logger
        self._interval_s = interval_s
        self._last_s = -float("inf")
        self._suppressed = 0

    def warning(self, text: str) -> None:
        now_s = time.monotonic()
        if now_s - self._last_s < self._interval_s:
            self._suppressed += 1
            return
        extra = f" ({self._suppressed} more since last report)" if self._suppressed else ""
        self._logger.warning("%s%s", text, extra)
        self._last_s, self._suppressed = now_s, 0


class _Inbox(Generic[T]):
    """A bounded queue filled by a zenoh callback and drained by the service thread."""

    def __init__(self, capacity: int, wake: threading.Condition) -> None:
        # deque(maxlen) drops the oldest on overflow; one lock (the bus's wake condition)
        # guards every inbox, so a callback costs one acquire and one notify.
        self._items: deque[RawSample] = deque(maxlen=capacity)
        self._wake = wake
        self.received = 0
        self.dropped = 0
        self.subscriber: Any = None
        self.closed = False  # set by Bus.unsubscribe: late callbacks are ignored

    def _on_sample(self, sample: zenoh.Sample) -> None:
        raw = RawSample(
            key=str(sample.key_expr),
            payload=sample.payload.to_bytes(),
            encoding=str(sample.encoding),
            recv_ns=now_ns(),
        )
        with self._wake:
            if self.closed:
                return
            self.received += 1
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(raw)
            self._wake.notify_all()

    def pending(self) -> int:
        return len(self._items)

    def _take(self) -> list[RawSample]:
        with self._wake:
            items = list(self._items)
            self._items.clear()
        return items

    def poll(self) -> list[T]:
        raise NotImplementedError


class RawInbox(_Inbox[RawSample]):
    """Undecoded samples, for the recorder and bridges."""

    def poll(self) -> list[RawSample]:
        return self._take()


class Inbox(_Inbox[Received[M]]):
    """Validated messages of one topic; ``last`` keeps the newest valid one."""

    def __init__(self, topic: Topic[M], capacity: int, wake: threading.Condition) -> None:
        super().__init__(capacity, wake)
        self.topic = topic
        self.invalid = 0
        self.last: Received[M] | None = None
        self._bad_log = RateLimitedLog(log)

    def _decode(self, raw: RawSample) -> Received[M] | None:
        try:
            msg = self.topic.model.model_validate_json(raw.payload)
        except ValidationError as exc:
            self.invalid += 1
            first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": str(exc)}
            where = ".".join(str(p) for p in first["loc"]) or "(payload)"
            self._bad_log.warning(
                f"dropped invalid {self.topic.schema_name} on {raw.key}: {where}: "
                f"{first['msg']} (invalid so far: {self.invalid})"
            )
            return None
        return Received(msg=msg, key=raw.key, recv_ns=raw.recv_ns)

    def poll(self) -> list[Received[M]]:
        """Every valid message that arrived since the last poll, oldest first."""
        out = [r for r in map(self._decode, self._take()) if r is not None]
        if out:
            self.last = out[-1]
        return out

    def latest(self) -> Received[M] | None:
        """Poll, then return the newest valid message ever received (or None)."""
        self.poll()
        return self.last


def sleep_decoding(
    inboxes: Sequence[Inbox[Any]], stop: threading.Event, until_s: float, poll_s: float
) -> None:
    """Sleep until ``until_s`` (monotonic), decoding what reaches ``inboxes`` every ``poll_s``.

    For a fixed-rate loop that reads its inboxes with :meth:`Inbox.latest`: its tick then
    finds a few messages queued instead of a whole period's (24 forces at 50 Hz), so the time
    from the tick to its output is the loop's work, not the decoding of a backlog. Every
    message is still validated, and an invalid one counted.
    """
    while (left_s := until_s - time.monotonic()) > 0 and not stop.wait(min(left_s, poll_s)):
        for inbox in inboxes:
            inbox.poll()


class Publisher(Generic[M]):
    """Publishes one topic's messages as JSON; stamps headers with a running sequence."""

    def __init__(self, topic: Topic[M], key: str, zpub: zenoh.Publisher, source: str) -> None:
        self.topic = topic
        self.key = key
        self._zpub = zpub
        self._source = source
        self._seq = 0
        self.sent = 0
        self.last_seq: int | None = None  # of the last message put
        self.longest_put_ns = 0  # a BLOCK put waits while the queue is full

    def header(self, stamp_ns: int | None = None) -> Header:
        """A header with the next sequence number; ``stamp_ns`` defaults to now."""
        header = Header(
            stamp_ns=now_ns() if stamp_ns is None else stamp_ns,
            seq=self._seq,
            source=self._source,
        )
        self._seq += 1
        return header

    def put(self, msg: M) -> None:
        if not isinstance(msg, self.topic.model):
            raise TypeError(
                f"{self.key} carries {self.topic.schema_name}, not {type(msg).__name__}"
            )
        payload = msg.model_dump_json().encode()
        start_ns = time.monotonic_ns()
        self._zpub.put(payload)
        self.longest_put_ns = max(self.longest_put_ns, time.monotonic_ns() - start_ns)
        self.sent += 1
        header = getattr(msg, "header", None)  # every wire model has one; Message does not say so
        self.last_seq = header.seq if isinstance(header, Header) else None


def _cc(block: bool) -> zenoh.CongestionControl:
    return zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP


def _priority(qos: Qos) -> zenoh.Priority:
    # Same names and numbers in both enums; zenoh.Priority has no constructor from an int.
    found: zenoh.Priority = getattr(zenoh.Priority, qos.priority.name)
    return found


def zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """A zenoh.Config from our settings (a JSON5 file first, then our keys on top)."""
    config = (
        zenoh.Config.from_file(settings.config_file) if settings.config_file else zenoh.Config()
    )
    config.insert_json5("mode", json.dumps(settings.mode))
    config.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    if settings.mode == "peer":
        config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    config.insert_json5(
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        json.dumps(BLOCK_WAIT_BEFORE_CLOSE_US),
    )
    return config


class Bus:
    """One Zenoh session for one service, with typed publishers and subscriber inboxes."""

    def __init__(
        self, session: zenoh.Session, robot_id: str, source: str, mode: str = "peer"
    ) -> None:
        self.session = session
        self.mode = mode
        self.robot_id = robot_id
        self.source = source
        self._wake = threading.Condition()
        self._inboxes: list[_Inbox[Any]] = []
        self._publishers: list[Publisher[Any]] = []
        self._tokens: list[Any] = []

    @classmethod
    def open(
        cls, settings: ZenohSettings, robot_id: str = DEFAULT_ROBOT_ID, source: str = "lfr"
    ) -> Bus:
        try:
            session = zenoh.open(zenoh_config(settings))
        except zenoh.ZError as exc:
            raise BusError(f"cannot open zenoh session ({settings.mode}): {exc}") from exc
        return cls(session, robot_id, source, settings.mode)

    def key(self, topic: Topic[Any]) -> str:
        return topic.key(self.robot_id)

    def publisher(self, topic: Topic[M], *, qos: Qos | None = None) -> Publisher[M]:
        """A publisher with the topic's QoS, or ``qos`` instead (e.g. ``topic.qos.blocking()``
        for a replay or soak where every message counts)."""
        qos = qos or topic.qos
        encoding = zenoh.Encoding.APPLICATION_JSON.with_schema(topic.schema_name)
        zpub = self.session.declare_publisher(
            self.key(topic),
            encoding=encoding,
            priority=_priority(qos),
            congestion_control=_cc(qos.block),
            express=qos.express,
        )
        publisher = Publisher(topic, self.key(topic), zpub, self.source)
        self._publishers.append(publisher)
        return publisher

    def subscribe(
        self, topic: Topic[M], *, capacity: int = 1024, key: str | None = None
    ) -> Inbox[M]:
        """Inbox for ``topic`` (or an explicit ``key`` expression carrying that model)."""
        inbox: Inbox[M] = Inbox(topic, capacity, self._wake)
        inbox.subscriber = self.session.declare_subscriber(key or self.key(topic), inbox._on_sample)
        self._inboxes.append(inbox)
        return inbox

    def subscribe_raw(self, key_expr: str, *, capacity: int = 65536) -> RawInbox:
        inbox = RawInbox(capacity, self._wake)
        inbox.subscriber = self.session.declare_subscriber(key_expr, inbox._on_sample)
        self._inboxes.append(inbox)
        return inbox

    def unsubscribe(self, inbox: _Inbox[Any]) -> None:
        """Undeclare an inbox's subscriber; it receives nothing more once this returns.

        A callback already under way may still run after ``undeclare``; the closed flag,
        set under the inbox lock, makes it a no-op, so a last ``poll`` takes everything the
        inbox counted as received.
        """
        if inbox in self._inboxes:
            self._inboxes.remove(inbox)
            inbox.subscriber.undeclare()
            with self._wake:
                inbox.closed = True

    def put_raw(self, key: str, payload: bytes, encoding: str, *, block: bool = False) -> None:
        self.session.put(
            key, payload, encoding=zenoh.Encoding(encoding), congestion_control=_cc(block)
        )

    def declare_alive(self, service: str) -> None:
        """Liveliness token ``lfr/<robot>/alive/<service>``, gone when the process is."""
        self._tokens.append(
            self.session.liveliness().declare_token(alive_key(service, self.robot_id))
        )

    def connected(self) -> bool:
        """In client mode, whether a router is reachable; a peer is always connected."""
        if self.session.is_closed():
            return False
        return self.mode != "client" or bool(self.session.info.routers_zid())

    def wait(self, timeout_s: float) -> bool:
        """Block until any inbox has data or ``timeout_s`` passes; True if data is pending."""
        with self._wake:
            if self._any_pending():
                return True
            self._wake.wait(timeout_s)
            return self._any_pending()

    def _any_pending(self) -> bool:
        return any(inbox.pending() for inbox in self._inboxes)

    def counters(self) -> dict[str, int]:
        """Received, invalid and dropped totals over every inbox."""
        totals = {"received": 0, "invalid": 0, "dropped": 0}
        for inbox in self._inboxes:
            totals["received"] += inbox.received
            totals["dropped"] += inbox.dropped
            totals["invalid"] += getattr(inbox, "invalid", 0)
        return totals

    def published(self) -> list[tuple[str, int, int | None, float]]:
        """Per publisher that sent: key, messages sent, the last seq sent, the longest put [ms]."""
        return [
            (p.key, p.sent, p.last_seq, p.longest_put_ns / 1e6) for p in self._publishers if p.sent
        ]

    def close(self) -> None:
        # The publishers' own account, for checking a recording against what was sent.
        for key, sent, last_seq, longest_ms in self.published():
            log.info(
                "published %s: %d messages, last seq %s, longest put %.1f ms",
                key,
                sent,
                last_seq,
                longest_ms,
            )
        for inbox in self._inboxes:
            if inbox.subscriber is not None:
                inbox.subscriber.undeclare()
        self._inboxes.clear()
        self._tokens.clear()
        self.session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
