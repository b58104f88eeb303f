"""MCAP sink: messages in, rotated, chunk-compressed MCAP files out.

Layout of each file (MCAP spec, mcap.dev/spec; foxglove/mcap ``python/mcap/mcap/writer.py``)::

    <magic><header><metadata…><chunk><message index…><chunk>…<data end><summary><footer><magic>

- One *channel* per Zenoh key (topic = the full key, e.g. ``lfr/r1/leader/force``), message
  encoding ``"json"``; its schema has encoding ``"jsonschema"`` and the caller's schema name and
  JSON Schema text (Foxglove plots any numeric field of such a channel). A key without a schema
  gets schema id 0, which MCAP defines as schemaless JSON.
- ``log_time`` = receive time [ns], ``publish_time`` = the message header's ``stamp_ns`` [ns],
  ``sequence`` = the header's ``seq`` modulo 2**32 (the MCAP field is a uint32).
- Metadata records (name → ``dict[str, str]``) are written at the start of *every* file, so each
  rotated file is self-describing.

Crash window. The ``mcap`` writer keeps the open chunk in memory and writes it only when it
exceeds ``chunk_size`` or at ``finish()``: with the default 1 MiB chunk a SIGKILL loses every
message of the chunk. This sink therefore closes the open chunk
itself, through ``Writer.flush()`` (mcap ≥ 1.6: finishes the chunk and flushes the stream to the
OS): after a message that brings the uncompressed chunk to ``chunk_size_bytes``, and before a
message — or at a :meth:`McapSink.tick` — ``chunk_max_age_ns`` or more of *log time* after the
chunk's first message. The library's own size trigger is disabled so the rules live in one
place. A crash thus loses at most the open chunk: about
``chunk_max_age_ns`` of data (1 s by default), or less at high data rates.

Rotation: a new file starts when the current one has run ``rotate_duration_ns`` of log time, or
has reached ``rotate_size_bytes`` on disk (checked when a chunk closes, so a file may exceed the
limit by at most one chunk). Files are named ``<label>_<UTC start, YYYY-MM-DDTHH-MM-SS.mmmZ>.mcap``
(ISO 8601 with ``-`` instead of ``:`` so names are valid everywhere).

Time arrives only as arguments (``log_time_ns``, ``now_ns``); the wall clock lives in the shell.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import BinaryIO

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel, ConfigDict, Field

# Larger than any chunk we will ever build: the sink, not the library, decides when to close.
_LIBRARY_CHUNK_SIZE_NEVER = 2**62
# Bytes a Message record adds to its payload: opcode(1) + length(8) + channel(2) + seq(4)
# + log_time(8) + publish_time(8) (MCAP spec, "Message").
_MESSAGE_RECORD_OVERHEAD_BYTES = 31
_SEQUENCE_MODULUS = 2**32
_LABEL_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
LIBRARY_NAME = "lfr-recorder"


class SinkError(Exception):
    """Base of every error raised by the MCAP sink."""


class SinkClosedError(SinkError):
    """A write or tick after :meth:`McapSink.close`."""


class SchemaConflictError(SinkError):
    """The same schema name arrived with two different JSON Schema texts in one file."""


class InvalidMessageError(SinkError):
    """A message that MCAP cannot hold (negative time, empty key)."""


class Compression(StrEnum):
    """Chunk compression; both keep the file indexed (rosbag2_storage_mcap README)."""

    ZSTD = "zstd"
    LZ4 = "lz4"
    NONE = "none"


_COMPRESSION_TYPES = {
    Compression.ZSTD: CompressionType.ZSTD,
    Compression.LZ4: CompressionType.LZ4,
    Compression.NONE: CompressionType.NONE,
}


class SinkParams(BaseModel):
    """Where and how the sink writes; embedded in the recorder's settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    directory: Path = Field(description="Directory the MCAP files are written into.")
    label: str = Field(
        default="lfr",
        pattern=_LABEL_PATTERN.pattern,
        description="File name prefix; letters, digits, '_', '.', '-'.",
    )
    compression: Compression = Field(
        default=Compression.ZSTD, description="Chunk compression: zstd, lz4 or none."
    )
    chunk_size_bytes: int = Field(
        default=1024 * 1024, gt=0, description="Close a chunk at this uncompressed size [B]."
    )
    chunk_max_age_ns: int = Field(
        default=1_000_000_000,
        gt=0,
        description="Close a chunk this long [ns] after its first message's log time.",
    )
    rotate_size_bytes: int | None = Field(
        default=None, gt=0, description="Start a new file at this size on disk [B]; None: never."
    )
    rotate_duration_ns: int | None = Field(
        default=None,
        gt=0,
        description="Start a new file after this much log time [ns]; None: never.",
    )
    mcap_profile: str = Field(
        default="",
        description="MCAP header profile; custom profiles must start with 'x-' (MCAP spec).",
    )


@dataclass(frozen=True)
class SchemaSpec:
    """A message schema as the channel carries it: name and JSON Schema text."""

    name: str
    text: str


@dataclass
class SinkStats:
    """Counters over the sink's whole life (all files)."""

    messages: int = 0
    chunks: int = 0
    files: list[Path] = field(default_factory=list)
    messages_per_key: dict[str, int] = field(default_factory=dict)


def file_name(label: str, start_ns: int) -> str:
    """``<label>_<YYYY-MM-DDTHH-MM-SS.mmmZ>.mcap`` for a start time in ns since the Unix epoch."""
    stamp = datetime.fromtimestamp(start_ns // 1_000_000 / 1000, tz=UTC)
    text = stamp.strftime("%Y-%m-%dT%H-%M-%S") + f".{stamp.microsecond // 1000:03d}Z"
    return f"{label}_{text}.mcap"


def _unique_path(directory: Path, name: str) -> Path:
    # Two rotations within one millisecond (a tiny size limit) must not overwrite each other.
    path = directory / name
    suffix = 1
    while path.exists():
        path = directory / f"{name.removesuffix('.mcap')}-{suffix}.mcap"
        suffix += 1
    return path


class _OpenFile:
    """One MCAP file being written: its writer, its id maps and its open chunk's bookkeeping."""

    def __init__(
        self,
        path: Path,
        params: SinkParams,
        start_ns: int,
        metadata: Mapping[str, Mapping[str, str]],
    ) -> None:
        self.path = path
        self.start_ns = start_ns
        self.stream: BinaryIO = path.open("xb")
        self.writer = Writer(
            self.stream,
            chunk_size=_LIBRARY_CHUNK_SIZE_NEVER,
            compression=_COMPRESSION_TYPES[params.compression],
        )
        self.writer.start(profile=params.mcap_profile, library=LIBRARY_NAME)
        for name, record in metadata.items():
            self.writer.add_metadata(name, dict(record))
        self.stream.flush()
        self.schema_ids: dict[str, tuple[int, str]] = {}
        self.channel_ids: dict[tuple[str, str], int] = {}
        self.chunk_bytes = 0
        self.chunk_first_log_ns: int | None = None

    def channel_id(self, key: str, schema: SchemaSpec | None) -> int:
        """The channel for ``key`` (and schema), registering schema and channel on first use."""
        schema_name = "" if schema is None else schema.name
        found = self.channel_ids.get((key, schema_name))
        if found is not None:
            return found
        schema_id = 0 if schema is None else self._schema_id(schema)
        channel_id: int = self.writer.register_channel(key, MessageEncoding.JSON, schema_id)
        self.channel_ids[(key, schema_name)] = channel_id
        # Channel and schema records travel inside the open chunk; count them toward its size.
        self.chunk_bytes += len(key) + 64 + (0 if schema is None else len(schema.text))
        return channel_id

    def _schema_id(self, schema: SchemaSpec) -> int:
        found = self.schema_ids.get(schema.name)
        if found is not None:
            schema_id, text = found
            if text != schema.text:
                raise SchemaConflictError(f"schema {schema.name!r} changed within {self.path}")
            return schema_id
        new_id: int = self.writer.register_schema(
            schema.name, SchemaEncoding.JSONSchema, schema.text.encode()
        )
        self.schema_ids[schema.name] = (new_id, schema.text)
        return new_id

    def chunk_is_open(self) -> bool:
        return self.chunk_first_log_ns is not None

    def close_chunk(self) -> None:
        """Finish the open chunk and hand it to the OS (a process crash can no longer lose it)."""
        # mcap ships these two methods without annotations.
        self.writer.flush()  # type: ignore[no-untyped-call]
        self.chunk_bytes = 0
        self.chunk_first_log_ns = None

    def size_bytes(self) -> int:
        return self.stream.tell()

    def finish(self) -> None:
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.close()


class McapSink:
    """Writes messages into rotated MCAP files; see the module docstring for the rules."""

    def __init__(
        self,
        params: SinkParams,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        """``metadata``: name → record, e.g. ``{"lfr": {"version": …, "profile": "sim"}}``."""
        self._params = params
        self._metadata = {name: dict(record) for name, record in (metadata or {}).items()}
        self._file: _OpenFile | None = None
        self._closed = False
        self.stats = SinkStats()

    @property
    def current_path(self) -> Path | None:
        """The file being written, or None before the first message and after close."""
        return None if self._file is None else self._file.path

    def write(
        self,
        key: str,
        payload: bytes,
        *,
        log_time_ns: int,
        publish_time_ns: int,
        sequence: int,
        schema: SchemaSpec | None = None,
    ) -> None:
        """Append one message; may close a chunk or rotate to a new file first."""
        self._check_message(key, log_time_ns, publish_time_ns)
        current = self._file_for(log_time_ns)
        # Age first, so that a chunk never spans chunk_max_age_ns or more of log time.
        self._maybe_close_chunk(current, log_time_ns, size_only=False)
        if self._file is not current:  # closing that chunk rotated the file by size
            current = self._file_for(log_time_ns)
        channel_id = current.channel_id(key, schema)
        current.writer.add_message(
            channel_id,
            log_time=log_time_ns,
            data=payload,
            publish_time=publish_time_ns,
            sequence=sequence % _SEQUENCE_MODULUS,
        )
        if current.chunk_first_log_ns is None:
            current.chunk_first_log_ns = log_time_ns
        current.chunk_bytes += len(payload) + _MESSAGE_RECORD_OVERHEAD_BYTES
        self._count(key)
        self._maybe_close_chunk(current, log_time_ns, size_only=True)

    def tick(self, now_ns: int) -> None:
        """Close the open chunk if it is older than ``chunk_max_age_ns`` (call it when idle)."""
        if self._closed:
            raise SinkClosedError("tick after close")
        if self._file is not None:
            self._maybe_close_chunk(self._file, now_ns, size_only=False)

    def close(self) -> None:
        """Write the last chunk, the summary and the index; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._finish_file()

    def _check_message(self, key: str, log_time_ns: int, publish_time_ns: int) -> None:
        if self._closed:
            raise SinkClosedError("write after close")
        if not key:
            raise InvalidMessageError("empty key")
        if log_time_ns < 0 or publish_time_ns < 0:
            raise InvalidMessageError(f"negative time on {key}: MCAP times are uint64 ns")

    def _file_for(self, log_time_ns: int) -> _OpenFile:
        if self._file is not None and self._duration_exceeded(self._file, log_time_ns):
            self._finish_file()
        if self._file is None:
            self._file = self._open_file(log_time_ns)
        return self._file

    def _duration_exceeded(self, current: _OpenFile, log_time_ns: int) -> bool:
        limit_ns = self._params.rotate_duration_ns
        return limit_ns is not None and log_time_ns - current.start_ns >= limit_ns

    def _open_file(self, start_ns: int) -> _OpenFile:
        self._params.directory.mkdir(parents=True, exist_ok=True)
        path = _unique_path(self._params.directory, file_name(self._params.label, start_ns))
        self.stats.files.append(path)
        return _OpenFile(path, self._params, start_ns, self._metadata)

    def _maybe_close_chunk(self, current: _OpenFile, now_ns: int, *, size_only: bool) -> None:
        first_ns = current.chunk_first_log_ns
        if first_ns is None:
            return
        too_big = current.chunk_bytes >= self._params.chunk_size_bytes
        too_old = not size_only and now_ns - first_ns >= self._params.chunk_max_age_ns
        if not (too_big or too_old):
            return
        current.close_chunk()
        self.stats.chunks += 1
        limit_bytes = self._params.rotate_size_bytes
        if limit_bytes is not None and current.size_bytes() >= limit_bytes:
            self._finish_file()

    def _finish_file(self) -> None:
        if self._file is None:
            return
        if self._file.chunk_is_open():
            self.stats.chunks += 1
        self._file.finish()
        self._file = None

    def _count(self, key: str) -> None:
        self.stats.messages += 1
        self.stats.messages_per_key[key] = self.stats.messages_per_key.get(key, 0) + 1
