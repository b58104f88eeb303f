"""Replay source: a recording's messages in log-time order, filtered, re-keyed and scheduled.

Selection. Keys are matched against Zenoh-style patterns: chunks are separated by ``/``; ``*``
matches exactly one chunk, ``**`` any number of chunks including none; any other chunk matches
itself (zenoh key-expression spec; the ``$*`` sub-chunk wildcard is not supported). The time
window is ``[first + start_offset_ns, first + start_offset_ns + duration_ns)`` in log time, where
``first`` is the log time of the recording's first message (from the MCAP summary statistics).

Re-keying. ``lfr/<old>/<rest>`` becomes ``lfr/<robot_id>/<rest>``, so a recording drives a second
pipeline side by side; keys outside ``lfr/<id>/`` are passed on unchanged.

Pacing. Message ``i`` of loop iteration ``k`` is due at the wall-clock offset (from the start of
the replay) ``(k * period_ns + offset_ns_i) / rate``, where ``offset_ns_i`` is its log time minus
the window start and ``period_ns`` is the window length; ``rate=None`` means as fast as possible
(everything due at 0). Sleeping until then is the shell's job.

The source reads an indexed file: a crashed one (no summary) is refused with a pointer to
``lfr recordings check FILE --recover OUT``. It takes an open binary stream; it never opens files.
"""

from __future__ import annotations

import itertools
import json
import re
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import IO, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Message
from mcap.stream_reader import breakup_chunk
from mcap.summary import Summary

_ROBOT_KEY = re.compile(r"^lfr/[^/]+/")
_ROBOT_ID = re.compile(r"^[a-z0-9_]+$")


class SourceError(Exception):
    """Base of every error raised by the replay source."""


class NotIndexedError(SourceError):
    """The recording has no summary (a crashed recorder): recover it first."""


class BadPatternError(SourceError):
    """A key pattern that is not a supported Zenoh key expression."""


class BadSelectionError(SourceError):
    """A robot id, offset, duration or rate that cannot be used."""


def _check_pattern(pattern: str) -> tuple[str, ...]:
    chunks = tuple(pattern.split("/"))
    if not pattern or any(not chunk for chunk in chunks):
        raise BadPatternError(f"empty chunk in key pattern {pattern!r}")
    if any("$" in chunk or ("*" in chunk and chunk not in ("*", "**")) for chunk in chunks):
        raise BadPatternError(f"only whole-chunk '*' and '**' wildcards: {pattern!r}")
    return chunks


def key_matches(pattern: str, key: str) -> bool:
    """True when the concrete ``key`` is matched by the Zenoh-style ``pattern``."""
    return _chunks_match(_check_pattern(pattern), tuple(key.split("/")))


@lru_cache(maxsize=4096)
def _chunks_match(pattern: tuple[str, ...], key: tuple[str, ...]) -> bool:
    if not pattern:
        return not key
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        # Zero chunks, or swallow one and stay on '**'.
        return _chunks_match(rest, key) or (bool(key) and _chunks_match(pattern, key[1:]))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _chunks_match(rest, key[1:])


def rewrite_robot(key: str, robot_id: str | None) -> str:
    """``lfr/<old>/<rest>`` → ``lfr/<robot_id>/<rest>``; unchanged when ``robot_id`` is None."""
    if robot_id is None:
        return key
    if not _ROBOT_ID.match(robot_id):
        raise BadSelectionError(f"robot id must match {_ROBOT_ID.pattern}: {robot_id!r}")
    return _ROBOT_KEY.sub(f"lfr/{robot_id}/", key, count=1)


@dataclass(frozen=True)
class Selection:
    """What to replay: key patterns (empty: all), a start offset and a duration [ns]."""

    patterns: tuple[str, ...] = ()
    start_offset_ns: int = 0
    duration_ns: int | None = None
    robot_id: str | None = None

    def __post_init__(self) -> None:
        for pattern in self.patterns:
            _check_pattern(pattern)
        if self.start_offset_ns < 0:
            raise BadSelectionError("start offset must be ≥ 0")
        if self.duration_ns is not None and self.duration_ns <= 0:
            raise BadSelectionError("duration must be > 0")
        rewrite_robot("lfr/x/y", self.robot_id)  # validates the id

    def wants(self, key: str) -> bool:
        return not self.patterns or any(key_matches(p, key) for p in self.patterns)


@dataclass(frozen=True)
class Window:
    """The log-time window ``[start_ns, end_ns)`` a selection covers in one recording."""

    start_ns: int
    end_ns: int

    @property
    def period_ns(self) -> int:
        return self.end_ns - self.start_ns


class RecordedMessage(NamedTuple):
    """One message to republish, with its key already re-keyed (a tuple: millions per hour)."""

    key: str
    payload: bytes
    schema_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    offset_ns: int


def _summary(stream: IO[bytes]) -> Summary:
    try:
        summary = make_reader(stream).get_summary()
    except (McapError, OSError, ValueError) as error:
        raise NotIndexedError(
            f"recording is not indexed ({error}); run `lfr recordings check FILE --recover OUT`"
        ) from error
    if summary is None or summary.statistics is None:
        raise NotIndexedError("recording has no summary statistics; recover it first")
    return summary


def window(stream: IO[bytes], selection: Selection) -> Window:
    """The log-time window ``selection`` covers in the recording on ``stream``."""
    stats = _summary(stream).statistics
    assert stats is not None  # _summary guarantees it
    start_ns = stats.message_start_time + selection.start_offset_ns
    last_end_ns = max(start_ns, stats.message_end_time + 1)
    if selection.duration_ns is None:
        return Window(start_ns, last_end_ns)
    return Window(start_ns, min(last_end_ns, start_ns + selection.duration_ns))


def iter_recording(stream: IO[bytes], selection: Selection) -> Iterator[RecordedMessage]:
    """The selected messages of the recording on ``stream``, in log-time order."""
    summary = _summary(stream)
    span = window(stream, selection)
    keys = {
        channel_id: rewrite_robot(channel.topic, selection.robot_id)
        for channel_id, channel in summary.channels.items()
        if selection.wants(channel.topic)
    }
    schema_names = {
        channel_id: _schema_name(summary, channel.schema_id)
        for channel_id, channel in summary.channels.items()
    }
    for message in _messages_in_log_order(stream, summary, span):
        key = keys.get(message.channel_id)
        if key is None:
            continue
        yield RecordedMessage(
            key,
            message.data,
            schema_names[message.channel_id],
            message.log_time,
            message.publish_time,
            message.sequence,
            message.log_time - span.start_ns,
        )


def _schema_name(summary: Summary, schema_id: int) -> str:
    schema = summary.schemas.get(schema_id)
    return "" if schema is None else schema.name


def _messages_in_log_order(stream: IO[bytes], summary: Summary, span: Window) -> Iterator[Message]:
    """Messages in ``span``, in log-time order (ties in file order).

    The recorder writes chunks whose log-time ranges follow one another, so sorting each chunk
    on its own gives the global order; that is several times faster than the library's
    merge of every message through a Python-level heap. Overlapping chunks (another writer)
    fall back to that merge.
    """
    chunks = sorted(
        (c for c in summary.chunk_indexes
         if c.message_end_time >= span.start_ns and c.message_start_time < span.end_ns),
        key=lambda c: (c.message_start_time, c.chunk_start_offset),
    )
    if any(b.message_start_time < a.message_end_time for a, b in itertools.pairwise(chunks)):
        reader = make_reader(stream)
        for _schema, _channel, message in reader.iter_messages(
            log_time_order=True, starting_at=span.start_ns, ending_before=span.end_ns
        ):
            yield message
        return
    for index in chunks:
        yield from _chunk_in_log_order(stream, index, span)


def _chunk_in_log_order(stream: IO[bytes], index: ChunkIndex, span: Window) -> list[Message]:
    # Skip the chunk record's opcode (1 B) and length (8 B), as mcap's SeekingReader does.
    stream.seek(index.chunk_start_offset + 1 + 8)
    try:
        records = breakup_chunk(Chunk.read(ReadDataStream(stream)))
    except (McapError, ValueError, struct.error) as error:
        raise NotIndexedError(f"chunk at byte {index.chunk_start_offset}: {error}") from error
    messages = [
        r for r in records
        if isinstance(r, Message) and span.start_ns <= r.log_time < span.end_ns
    ]
    messages.sort(key=_log_time)  # stable: equal times stay in file order
    return messages


def _log_time(message: Message) -> int:
    return message.log_time


@dataclass(frozen=True)
class Pacing:
    """Replay speed (``rate`` × real time; None: as fast as possible) and looping."""

    rate: float | None = 1.0
    loop: bool = False

    def __post_init__(self) -> None:
        if self.rate is not None and not self.rate > 0:
            raise BadSelectionError(f"rate must be > 0, got {self.rate}")

    def due_ns(self, offset_ns: int, iteration: int, period_ns: int) -> int:
        """Wall-clock offset [ns] from the replay's start at which a message is due."""
        if self.rate is None:
            return 0
        return round((iteration * period_ns + offset_ns) / self.rate)


class Scheduled(NamedTuple):
    """A message with the wall-clock offset it is due at and its loop iteration."""

    due_ns: int
    iteration: int
    message: RecordedMessage


def schedule(
    open_messages: Callable[[], Iterable[RecordedMessage]],
    pacing: Pacing,
    period_ns: int,
) -> Iterator[Scheduled]:
    """Due times for every message, iteration after iteration when looping.

    ``open_messages`` is called once per iteration (the shell re-reads the file); an iteration
    that yields nothing ends the schedule, so an empty selection never spins.
    """
    iteration = 0
    while True:
        empty = True
        for message in open_messages():
            empty = False
            due_ns = pacing.due_ns(message.offset_ns, iteration, period_ns)
            yield Scheduled(due_ns, iteration, message)
        if empty or not pacing.loop:
            return
        iteration += 1


def restamp(payload: bytes, shift_ns: int) -> bytes:
    """The payload with its time stamps moved ``shift_ns`` later.

    Live consumers judge inputs by their age, so a recording replayed into a live pipeline
    must carry stamps of now: ``header.stamp_ns`` and every top-level ``*_stamp_ns`` and
    ``deadline_ns`` integer move together, keeping their recorded spacing. A payload that is
    not a JSON object (the recorder keeps malformed ones) passes through unchanged.
    """
    try:
        message = json.loads(payload)
    except (ValueError, RecursionError):
        return payload
    if not isinstance(message, dict):
        return payload
    header = message.get("header")
    if isinstance(header, dict):
        _shift(header, "stamp_ns", shift_ns)
    for name in [k for k in message if k.endswith("_stamp_ns") or k == "deadline_ns"]:
        _shift(message, name, shift_ns)
    return json.dumps(message, separators=(",", ":")).encode()


def _shift(record: dict[str, object], name: str, shift_ns: int) -> None:
    value = record.get(name)
    if isinstance(value, int) and not isinstance(value, bool):
        record[name] = value + shift_ns

