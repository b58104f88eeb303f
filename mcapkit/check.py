"""Check a possibly crashed MCAP file and recover every complete message from it.

The MCAP data section is a sequence of records ``<opcode u8><length u64><body>`` after an
8-byte magic (MCAP spec, mcap.dev/spec). A recorder killed with SIGKILL leaves a file that
stops somewhere inside a record: no DataEnd, summary or footer, so ``make_reader`` (which seeks
to the footer first) reads nothing. This module therefore walks
the records itself, front to back, trusting no declared length beyond the bytes actually
present, and:

- counts what is *complete*: chunks whose bytes are all there and whose CRC (when non-zero)
  matches, and the messages, per channel, inside them;
- says what was *lost*: the bytes after the last complete record (the truncated tail),
  chunks skipped as corrupt, and whether DataEnd / summary / footer are missing;
- :func:`recover` rewrites every complete message, with its schemas, channels, metadata and
  header profile, into a new file with a fresh summary and index (what the MCAP CLI's
  ``recover`` does).

Completeness against the *publishers* (sequence numbers) is the caller's job: a chunk that never
left the writer's memory is invisible here.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

MAGIC = bytes([0x89, 0x4D, 0x43, 0x41, 0x50, 0x30, 0x0D, 0x0A])
_RECORD_PREFIX = struct.Struct("<BQ")
# Decompressing a chunk allocates its declared uncompressed size: cap it (decompression bombs,
# MCAP's IANA registration) far above any chunk our recorder writes (≈1 MiB).
MAX_CHUNK_UNCOMPRESSED_BYTES = 512 * 1024 * 1024
# What malformed record bodies raise inside the mcap library and the codecs; struct.error is
# not an McapError.
_DECODE_ERRORS = (McapError, ValueError, struct.error, RuntimeError, zstandard.ZstdError)


class CheckError(Exception):
    """Base of every error raised by check and recover."""


class UnreadableFileError(CheckError):
    """The file cannot be opened or read at all."""


class NotMcapError(CheckError):
    """The file does not start with the MCAP magic."""


class OutputExistsError(CheckError):
    """:func:`recover` was asked to write over an existing file."""


class NothingToRecoverError(CheckError):
    """The file ends before its header is complete: there is nothing to rewrite."""


@dataclass(frozen=True)
class ChannelReport:
    """Complete messages found on one channel."""

    channel_id: int
    topic: str
    schema_name: str
    message_count: int
    first_log_ns: int | None
    last_log_ns: int | None


@dataclass(frozen=True)
class CheckReport:
    """What a file holds and what it lost.

    ``complete`` is True only for a file that ends with DataEnd, summary, footer and magic, with
    no skipped record and a summary message count equal to the messages actually found.
    """

    path: Path
    size_bytes: int
    readable: bool
    profile: str
    library: str
    has_data_end: bool
    has_summary: bool
    has_footer: bool
    complete: bool
    chunk_count: int
    chunks_skipped: int
    message_count: int
    channels: tuple[ChannelReport, ...]
    metadata: tuple[tuple[str, dict[str, str]], ...]
    start_ns: int | None
    end_ns: int | None
    valid_bytes: int
    lost_bytes: int
    summary_message_count: int | None
    problems: tuple[str, ...]


RecordVisitor = Callable[[McapRecord], None]
"""Receives, in file order, the Header, Schema, Channel, Message and Metadata records that are
complete (records in the summary section are not passed on: they repeat the data section)."""


@dataclass
class _ChannelTally:
    topic: str
    schema_id: int
    count: int = 0
    first_log_ns: int | None = None
    last_log_ns: int | None = None


@dataclass
class _Scan:
    """Mutable state of one front-to-back walk."""

    size_bytes: int
    visit: RecordVisitor
    header: Header | None = None
    offset: int = 0
    data_end: bool = False
    footer: Footer | None = None
    trailing_magic: bool = False
    chunks: int = 0
    chunks_skipped: int = 0
    messages: int = 0
    schemas: dict[int, str] = field(default_factory=dict)
    channels: dict[int, _ChannelTally] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    statistics: Statistics | None = None
    problems: list[str] = field(default_factory=list)


def unreadable_reason(report: CheckReport) -> str:
    """One line on why the file of ``report`` cannot be read as an indexed recording, and
    whether ``lfr recordings check --recover`` would help (only when a message survived)."""
    path = report.path
    if report.size_bytes == 0:
        return f"{path}: empty file (0 B), not a recording"
    problem = report.problems[0] if report.problems else "no summary section"
    if report.message_count == 0:
        return f"{path}: no complete message in it ({problem}); nothing to recover"
    return (
        f"{path}: not indexed, {problem} (a crashed recorder or a truncated copy); "
        f"`lfr recordings check {path} --recover OUT` saves its {report.message_count} "
        "complete messages"
    )


def why_unreadable(path: Path) -> str:
    """:func:`unreadable_reason` for ``path``, or why it is no MCAP file or cannot be opened."""
    try:
        return unreadable_reason(check(path))
    except CheckError as error:
        return str(error)


def check(path: Path) -> CheckReport:
    """Walk ``path`` and report what is complete and what was lost; never modifies the file."""
    return _walk(path, lambda _record: None)


def recover(path: Path, out_path: Path) -> CheckReport:
    """Rewrite every complete message of ``path`` into a new, valid MCAP file ``out_path``.

    Returns the report on the *input*: its messages and channels are exactly what was written.
    Raises :class:`NothingToRecoverError` when not even the header survived, and
    :class:`OutputExistsError` rather than overwrite ``out_path``.
    """
    try:
        stream = out_path.open("xb")
    except FileExistsError as error:
        raise OutputExistsError(f"{out_path} exists; not overwriting it") from error
    except OSError as error:
        raise UnreadableFileError(f"{out_path}: {error.strerror or error}") from error
    with stream:
        rewriter = _Rewriter(stream)
        try:
            report = _walk(path, rewriter.visit)
        except CheckError:
            out_path.unlink()
            raise
        if not report.readable:
            out_path.unlink()
            raise NothingToRecoverError(f"{path}: the file ends before its header is complete")
        rewriter.finish()
    return report


def _walk(path: Path, visit: RecordVisitor) -> CheckReport:
    try:
        with path.open("rb") as stream:
            scan = _Scan(size_bytes=path.stat().st_size, visit=visit)
            _read_magic(stream, scan, path)
            _read_records(stream, scan)
    except OSError as error:
        raise UnreadableFileError(f"{path}: {error.strerror or error}") from error
    return _report(path, scan)


def _read_magic(stream: BinaryIO, scan: _Scan, path: Path) -> None:
    magic = stream.read(len(MAGIC))
    if magic != MAGIC[: len(magic)]:
        raise NotMcapError(f"{path}: not an MCAP file (bad magic)")
    if len(magic) < len(MAGIC):
        scan.problems.append("file ends inside the leading magic")
        return
    scan.offset = len(MAGIC)


def _read_records(stream: BinaryIO, scan: _Scan) -> None:
    while scan.offset and scan.footer is None:
        framed = _next_record(stream, scan)
        if framed is None:
            return
        opcode, body = framed
        _handle(opcode, body, scan)
    if scan.footer is not None:
        scan.trailing_magic = stream.read(len(MAGIC)) == MAGIC
        if scan.trailing_magic:
            scan.offset += len(MAGIC)
        else:
            scan.problems.append("footer is not followed by the closing magic")


def _next_record(stream: BinaryIO, scan: _Scan) -> tuple[int, bytes] | None:
    """The next complete record, or None at the (possibly truncated) end of the file."""
    prefix = stream.read(_RECORD_PREFIX.size)
    if len(prefix) < _RECORD_PREFIX.size:
        if prefix:
            scan.problems.append(f"truncated record prefix at byte {scan.offset}")
        else:
            scan.problems.append(f"file ends at byte {scan.offset} without a footer")
        return None
    opcode, length = _RECORD_PREFIX.unpack(prefix)
    available = scan.size_bytes - scan.offset - _RECORD_PREFIX.size
    if length > available:
        # Never allocate a declared length the file cannot hold: it is a cut record or garbage.
        name = _opcode_name(opcode)
        scan.problems.append(f"truncated {name} record at byte {scan.offset}")
        return None
    body = stream.read(length)
    scan.offset += _RECORD_PREFIX.size + length
    return opcode, body


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"unknown (opcode {opcode:#04x})"


def _handle(opcode: int, body: bytes, scan: _Scan) -> None:
    data = ReadDataStream(BytesIO(body))
    try:
        if scan.header is None:
            _handle_header(opcode, data, scan)
        elif scan.data_end:
            _handle_summary(opcode, data, scan)
        else:
            _handle_data(opcode, data, len(body), scan)
    except _DECODE_ERRORS as error:
        scan.problems.append(f"skipped a malformed {_opcode_name(opcode)} record: {error}")


def _handle_header(opcode: int, data: ReadDataStream, scan: _Scan) -> None:
    if opcode != Opcode.HEADER:
        raise McapError("the first record is not a Header")
    scan.header = Header.read(data)
    scan.visit(scan.header)


def _handle_data(opcode: int, data: ReadDataStream, length: int, scan: _Scan) -> None:
    if opcode == Opcode.CHUNK:
        _handle_chunk(Chunk.read(data), scan)
    elif opcode == Opcode.MESSAGE:
        _handle_inner(Message.read(data, length), scan)
    elif opcode == Opcode.SCHEMA:
        _handle_inner(Schema.read(data), scan)
    elif opcode == Opcode.CHANNEL:
        _handle_inner(Channel.read(data), scan)
    elif opcode == Opcode.METADATA:
        metadata = Metadata.read(data)
        scan.metadata.append((metadata.name, dict(metadata.metadata)))
        scan.visit(metadata)
    elif opcode == Opcode.DATA_END:
        DataEnd.read(data)
        scan.data_end = True
    elif opcode == Opcode.FOOTER:
        scan.footer = Footer.read(data)
    # Message indexes and attachments are rebuilt or not carried over: nothing to do.


def _handle_summary(opcode: int, data: ReadDataStream, scan: _Scan) -> None:
    if opcode == Opcode.STATISTICS:
        scan.statistics = Statistics.read(data)
    elif opcode == Opcode.FOOTER:
        scan.footer = Footer.read(data)


def _handle_chunk(chunk: Chunk, scan: _Scan) -> None:
    if chunk.uncompressed_size > MAX_CHUNK_UNCOMPRESSED_BYTES:
        scan.chunks_skipped += 1
        scan.problems.append(f"skipped a chunk declaring {chunk.uncompressed_size} B")
        return
    try:
        # Decode the whole chunk before passing anything on: a chunk counts all or nothing.
        records = breakup_chunk(chunk, validate_crc=True)
    except _DECODE_ERRORS as error:
        scan.chunks_skipped += 1
        scan.problems.append(f"skipped a corrupt chunk: {error}")
        return
    scan.chunks += 1
    for record in records:
        _handle_inner(record, scan)


def _handle_inner(record: McapRecord, scan: _Scan) -> None:
    if isinstance(record, Schema):
        scan.schemas[record.id] = record.name
    elif isinstance(record, Channel):
        scan.channels.setdefault(record.id, _ChannelTally(record.topic, record.schema_id))
    elif isinstance(record, Message) and not _count_message(record, scan):
        return
    scan.visit(record)


def _count_message(message: Message, scan: _Scan) -> bool:
    tally = scan.channels.get(message.channel_id)
    if tally is None:
        scan.problems.append(f"message on unknown channel {message.channel_id} dropped")
        return False
    tally.count += 1
    log_ns = message.log_time
    tally.first_log_ns = log_ns if tally.first_log_ns is None else min(tally.first_log_ns, log_ns)
    tally.last_log_ns = log_ns if tally.last_log_ns is None else max(tally.last_log_ns, log_ns)
    scan.messages += 1
    return True


def _report(path: Path, scan: _Scan) -> CheckReport:
    channels = tuple(
        _channel_report(channel_id, tally, scan)
        for channel_id, tally in sorted(scan.channels.items())
    )
    firsts = [c.first_log_ns for c in channels if c.first_log_ns is not None]
    lasts = [c.last_log_ns for c in channels if c.last_log_ns is not None]
    summary_count = None if scan.statistics is None else scan.statistics.message_count
    problems = list(scan.problems)
    if summary_count is not None and summary_count != scan.messages:
        problems.append(f"summary counts {summary_count} messages, found {scan.messages}")
    complete = scan.trailing_magic and scan.data_end and not problems and scan.chunks_skipped == 0
    return CheckReport(
        path=path,
        size_bytes=scan.size_bytes,
        readable=scan.header is not None,
        profile="" if scan.header is None else scan.header.profile,
        library="" if scan.header is None else scan.header.library,
        has_data_end=scan.data_end,
        has_summary=scan.footer is not None and scan.footer.summary_start != 0,
        has_footer=scan.footer is not None,
        complete=complete,
        chunk_count=scan.chunks,
        chunks_skipped=scan.chunks_skipped,
        message_count=scan.messages,
        channels=channels,
        metadata=tuple(scan.metadata),
        start_ns=min(firsts) if firsts else None,
        end_ns=max(lasts) if lasts else None,
        valid_bytes=scan.offset,
        lost_bytes=scan.size_bytes - scan.offset,
        summary_message_count=summary_count,
        problems=tuple(problems),
    )


def _channel_report(channel_id: int, tally: _ChannelTally, scan: _Scan) -> ChannelReport:
    return ChannelReport(
        channel_id=channel_id,
        topic=tally.topic,
        schema_name=scan.schemas.get(tally.schema_id, ""),
        message_count=tally.count,
        first_log_ns=tally.first_log_ns,
        last_log_ns=tally.last_log_ns,
    )


class _Rewriter:
    """Visitor writing what the walk finds into a fresh, fully indexed MCAP file."""

    def __init__(self, stream: BinaryIO) -> None:
        self._writer = Writer(stream, compression=CompressionType.ZSTD)
        self._started = False
        self._schemas: dict[int, Schema] = {}
        self._schema_ids: dict[int, int] = {0: 0}
        self._channels: dict[int, Channel] = {}
        self._channel_ids: dict[int, int] = {}

    def visit(self, record: McapRecord) -> None:
        if isinstance(record, Header):
            self._writer.start(profile=record.profile, library=record.library)
            self._started = True
        elif isinstance(record, Schema):
            self._schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self._channels.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            self._writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Message):
            self._message(record)

    def _message(self, message: Message) -> None:
        self._writer.add_message(
            self._channel_id(message.channel_id),
            log_time=message.log_time,
            data=message.data,
            publish_time=message.publish_time,
            sequence=message.sequence,
        )

    def _channel_id(self, old_id: int) -> int:
        # Register lazily so a channel without a surviving message is not carried over.
        new_id = self._channel_ids.get(old_id)
        if new_id is None:
            channel = self._channels[old_id]
            new_id = self._writer.register_channel(
                channel.topic,
                channel.message_encoding,
                self._schema_id(channel.schema_id),
                dict(channel.metadata),
            )
            self._channel_ids[old_id] = new_id
        return new_id

    def _schema_id(self, old_id: int) -> int:
        new_id = self._schema_ids.get(old_id)
        if new_id is None:
            schema = self._schemas.get(old_id)
            if schema is None:
                # The schema record was lost: keep the messages, as schemaless JSON.
                return 0
            new_id = self._writer.register_schema(schema.name, schema.encoding, schema.data)
            self._schema_ids[old_id] = new_id
        return new_id

    def finish(self) -> None:
        if self._started:
            self._writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
