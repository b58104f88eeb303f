"""Reading an indexed recording: its summary, its metadata, and its messages in log-time order.

Order. The recorder (:mod:`mcapkit.sink`) writes chunks whose log-time ranges follow one
another, so sorting each chunk on its own gives the global order (ties in file order); that is
several times faster than the library's merge of every message through a Python-level heap.
Chunks that overlap in log time (another writer) or a file without chunks fall back to that
merge.

Chunks. Each chunk record is read and decompressed by the mcap library (``Chunk.read``,
``get_chunk_data_stream``, which also checks the CRC when asked). The records inside are then
walked here, keeping only the wanted channels' messages as ``MessageRecord`` tuples: the
library's ``breakup_chunk`` builds a ``Message`` dataclass through six stream reads per record,
which measured five times slower over a recording at the sim rates (1.2 kHz force), and a
re-estimation or a replay reads every one of those messages.

A crashed file (no summary or chunk index) is refused with a pointer to
``lfr recordings check FILE --recover OUT``. Functions take an open binary stream; they never
open files.
"""

from __future__ import annotations

import itertools
import operator
import struct
from collections.abc import Collection, Iterator, Sequence
from typing import IO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.records import Chunk, ChunkIndex
from mcap.stream_reader import get_chunk_data_stream
from mcap.summary import Summary

# Inside a chunk: opcode u8 and length u64, then for a Message record channel_id u16,
# sequence u32, log_time u64, publish_time u64 and the data (MCAP spec, "Message").
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")
_MESSAGE_DATA_OFFSET = _RECORD_HEAD.size + _MESSAGE_HEAD.size
_MESSAGE = int(Opcode.MESSAGE)
_COMPRESSIONS = ("", "zstd", "lz4")
_BY_LOG_TIME = operator.itemgetter(0)
# What a malformed chunk raises inside the library and the codecs (struct.error is no McapError).
_CHUNK_ERRORS = (McapError, ValueError, RuntimeError, struct.error, zstandard.ZstdError)


class ReaderError(Exception):
    """Base of every error raised while reading a recording."""


class NotIndexedError(ReaderError):
    """No summary or chunk index (a crashed recorder), or an unreadable chunk: recover it."""


MessageRecord = tuple[int, int, int, int, bytes]
"""One message as recorded: ``(log_time_ns, channel_id, publish_time_ns, sequence, data)``.

A plain tuple, unpacked by the callers: an hour at the sim rates is 4.6 million messages, and
a NamedTuple's Python-level constructor alone added about a second to reading them."""


def read_summary(stream: IO[bytes]) -> Summary:
    """The recording's summary; :class:`NotIndexedError` when it has none."""
    try:
        summary = _reader(stream).get_summary()
    except (McapError, OSError, ValueError, struct.error) as error:
        raise NotIndexedError(
            f"recording is not indexed ({error}); run `lfr recordings check FILE --recover OUT`"
        ) from error
    if summary is None:
        raise NotIndexedError(
            "recording has no summary (recorder killed?); "
            "run `lfr recordings check FILE --recover OUT` first"
        )
    return summary


def read_metadata(stream: IO[bytes]) -> dict[str, dict[str, str]]:
    """Every metadata record, by name (later records of the same name win)."""
    try:
        return {m.name: dict(m.metadata) for m in _reader(stream).iter_metadata()}
    except (McapError, ValueError, struct.error) as error:
        raise NotIndexedError(f"metadata unreadable: {error}") from error


def _reader(stream: IO[bytes]) -> McapReader:
    # make_reader expects the magic at the stream's position: start from the top every time.
    stream.seek(0)
    return make_reader(stream)


def iter_messages(
    stream: IO[bytes],
    summary: Summary,
    channel_ids: Collection[int] | None = None,
    start_ns: int = 0,
    end_ns: int | None = None,
) -> Iterator[MessageRecord]:
    """Messages with log time in ``[start_ns, end_ns)`` in log-time order (ties in file order).

    ``channel_ids``: only these channels (None: all). See the module docstring for the order.
    """
    wanted = None if channel_ids is None else frozenset(channel_ids)
    chunks = _chunks_in(summary.chunk_indexes, start_ns, end_ns)
    overlap = any(b.message_start_time < a.message_end_time for a, b in itertools.pairwise(chunks))
    unchunked = not chunks and summary.statistics is not None and summary.statistics.message_count
    if overlap or unchunked:
        yield from _merged(stream, wanted, start_ns, end_ns)
        return
    for index in chunks:
        offsets = index.message_index_offsets
        if wanted is not None and offsets and not offsets.keys() & wanted:
            continue  # the chunk's message index says it holds none of the wanted channels
        yield from chunk_messages(stream, index, wanted, start_ns, end_ns)


def _chunks_in(
    indexes: Sequence[ChunkIndex], start_ns: int, end_ns: int | None
) -> list[ChunkIndex]:
    return sorted(
        (
            c
            for c in indexes
            if c.message_end_time >= start_ns and (end_ns is None or c.message_start_time < end_ns)
        ),
        key=lambda c: (c.message_start_time, c.chunk_start_offset),
    )


def chunk_messages(
    stream: IO[bytes],
    index: ChunkIndex,
    channel_ids: Collection[int] | None = None,
    start_ns: int = 0,
    end_ns: int | None = None,
) -> list[MessageRecord]:
    """The wanted messages of one chunk, sorted by log time (stable: ties in file order)."""
    # Skip the chunk record's opcode (1 B) and length (8 B), as mcap's SeekingReader does.
    stream.seek(index.chunk_start_offset + _RECORD_HEAD.size)
    where = f"chunk at byte {index.chunk_start_offset}"
    try:
        chunk = Chunk.read(ReadDataStream(stream))
        if chunk.compression not in _COMPRESSIONS:
            raise NotIndexedError(f"{where}: unsupported chunk compression {chunk.compression!r}")
        records, size = get_chunk_data_stream(chunk)
        messages = _walk(records.read(size) if size else b"", channel_ids)
    except _CHUNK_ERRORS as error:
        raise NotIndexedError(f"{where}: {error}") from error
    if start_ns > index.message_start_time or (
        end_ns is not None and end_ns <= index.message_end_time
    ):
        messages = [m for m in messages if _within(m[0], start_ns, end_ns)]
    messages.sort(key=_BY_LOG_TIME)  # stable: equal times stay in file order
    return messages


def _within(log_ns: int, start_ns: int, end_ns: int | None) -> bool:
    return start_ns <= log_ns and (end_ns is None or log_ns < end_ns)


def _walk(records: bytes, channel_ids: Collection[int] | None) -> list[MessageRecord]:
    """The Message records of a decompressed chunk on the wanted channels, in file order."""
    out: list[MessageRecord] = []
    append = out.append
    pos, end = 0, len(records)
    # Locals, not attribute lookups: this loop runs once per record of every chunk.
    head, message = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    head_size, data_offset, opcode_message = _RECORD_HEAD.size, _MESSAGE_DATA_OFFSET, _MESSAGE
    every = channel_ids is None
    wanted = () if channel_ids is None else channel_ids
    while pos < end:
        opcode, length = head(records, pos)
        if opcode == opcode_message:
            channel_id, sequence, log_ns, publish_ns = message(records, pos + head_size)
            if every or channel_id in wanted:
                data = records[pos + data_offset : pos + head_size + length]
                append((log_ns, channel_id, publish_ns, sequence, data))
        pos += head_size + length
    if pos != end:
        raise struct.error(f"record runs {pos - end} B past the end of the chunk")
    return out


def _merged(
    stream: IO[bytes], channel_ids: Collection[int] | None, start_ns: int, end_ns: int | None
) -> Iterator[MessageRecord]:
    reader = _reader(stream)
    try:
        for _schema, channel, m in reader.iter_messages(
            log_time_order=True, starting_at=start_ns, ending_before=end_ns
        ):
            if channel_ids is None or channel.id in channel_ids:
                yield (m.log_time, channel.id, m.publish_time, m.sequence, m.data)
    except (McapError, ValueError, struct.error) as error:
        raise NotIndexedError(f"recording unreadable: {error}") from error
