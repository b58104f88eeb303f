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

The source reads an indexed file through :mod:`mcapkit.reader`: a crashed one (no summary) is
refused with a pointer to ``lfr recordings check FILE --recover OUT``. It takes an open binary
stream; it never opens files.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import IO, NamedTuple

from mcap.summary import Summary

from mcapkit.reader import NotIndexedError, iter_messages, read_summary

_ROBOT_KEY = re.compile(r"^lfr/[^/]+/")
_ROBOT_ID = re.compile(r"^[a-z0-9_]+$")


class SourceError(Exception):
    """Base of the selection errors of the replay source (reading raises ``ReaderError``)."""


class BadPatternError(SourceError):
    """A key pattern that is not a supported Zenoh key expression."""


class BadSelectionError(SourceError):
    """A robot id, offset, duration or rate that cannot be used."""


class StartPastEndError(BadSelectionError):
    """A start offset beyond the recording's last message."""

    def __init__(self, start_s: float, length_s: float) -> None:
        super().__init__(f"start {start_s:g} s is past the end of the recording ({length_s:.1f} s)")
        self.start_s = start_s
        self.length_s = length_s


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


def absolute_pattern(pattern: str) -> str:
    """A pattern as given when it starts with ``lfr/`` or ``**``, else under any robot:
    ``leader/force`` is ``lfr/*/leader/force``, as ``lfr watch`` reads a relative key."""
    if pattern.startswith(("lfr/", "**")):
        return pattern
    return f"lfr/*/{pattern}"


def rewrite_robot(key: str, robot_id: str | None) -> str:
    """``lfr/<old>/<rest>`` → ``lfr/<robot_id>/<rest>``; unchanged when ``robot_id`` is None."""
    if robot_id is None:
        return key
    if not _ROBOT_ID.match(robot_id):
        raise BadSelectionError(f"robot id must match {_ROBOT_ID.pattern}: {robot_id!r}")
    return _ROBOT_KEY.sub(f"lfr/{robot_id}/", key, count=1)


@dataclass(frozen=True)
class Selection:
    """What to replay: key patterns (empty: all; relative ones under any robot, see
    :func:`absolute_pattern`), a start offset and a duration [ns]."""

    patterns: tuple[str, ...] = ()
    start_offset_ns: int = 0
    duration_ns: int | None = None
    robot_id: str | None = None

    def __post_init__(self) -> None:
        for pattern in self.patterns:
            _check_pattern(pattern)
        # Frozen: the absolute form replaces the given one once, here.
        object.__setattr__(self, "patterns", tuple(absolute_pattern(p) for p in self.patterns))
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
    summary = read_summary(stream)
    if summary.statistics is None:
        raise NotIndexedError("recording has no summary statistics; recover it first")
    return summary


def window(stream: IO[bytes], selection: Selection) -> Window:
    """The log-time window ``selection`` covers in the recording on ``stream``; raises
    :class:`StartPastEndError` when the start offset is beyond the last message."""
    stats = _summary(stream).statistics
    assert stats is not None  # _summary guarantees it
    start_ns = stats.message_start_time + selection.start_offset_ns
    if stats.message_count and start_ns > stats.message_end_time:
        length_ns = stats.message_end_time - stats.message_start_time
        raise StartPastEndError(selection.start_offset_ns / 1e9, length_ns / 1e9)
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
    messages = iter_messages(stream, summary, keys.keys(), span.start_ns, span.end_ns)
    for log_ns, channel_id, publish_ns, sequence, data in messages:
        yield RecordedMessage(
            keys[channel_id],
            data,
            schema_names[channel_id],
            log_ns,
            publish_ns,
            sequence,
            log_ns - span.start_ns,
        )


def recorded_keys(stream: IO[bytes]) -> tuple[str, ...]:
    """Every key (channel topic) of the recording on ``stream``, sorted."""
    return tuple(sorted({channel.topic for channel in _summary(stream).channels.values()}))


def stamp_shift_ns(run_shift_ns: int, iteration: int, period_ns: int) -> int:
    """How far restamping moves a message's stamps: one offset for the whole run (the replay's
    start minus the window's first log time), plus one window length per completed loop pass.

    One offset, not each message's own (now - log time), so the stamps keep their recorded
    spacing at any rate while the pacing follows the rate, and rise from one pass to the next.
    """
    return run_shift_ns + iteration * period_ns


def _schema_name(summary: Summary, schema_id: int) -> str:
    schema = summary.schemas.get(schema_id)
    return "" if schema is None else schema.name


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


@dataclass
class Progress:
    """Where a replay is: messages sent, recording time covered, loop iteration."""

    sent: int
    offset_ns: int
    period_ns: int
    iteration: int


ProgressCallback = Callable[[Progress], None]


def encoding_of(message: RecordedMessage) -> str:
    """The zenoh encoding a replayed payload is put with: JSON with its schema's name."""
    return f"application/json;{message.schema_name}" if message.schema_name else "application/json"


def opener(path: Path, selection: Selection) -> Callable[[], Iterator[RecordedMessage]]:
    """A fresh pass over the file's selection per call (one per loop iteration)."""

    def open_once() -> Iterator[RecordedMessage]:
        with path.open("rb") as stream:
            yield from iter_recording(stream, selection)

    return open_once


def span_of(path: Path, selection: Selection) -> Window:
    """The selection's time window in the file at ``path``."""
    with path.open("rb") as stream:
        return window(stream, selection)
