"""``lfr recordings info FILE`` and ``lfr recordings check FILE [--recover OUT]``.

Exit codes: 0 = the file is complete (and, with ``--recover``, fully rewritten); 3 = the file is
readable but incomplete or damaged (what survived is listed, and recovered with ``--recover``),
as the MCAP CLI's ``recover`` reports a lossy recovery;
2 = not a readable MCAP file, with the reason on stderr.
"""

from __future__ import annotations

import argparse
import struct
import sys
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Schema

from mcapkit.check import CheckError, CheckReport, check, recover, unreadable_reason

EXIT_COMPLETE, EXIT_BAD_FILE, EXIT_LOSSY = 0, 2, 3


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema_name: str
    message_count: int


@dataclass(frozen=True)
class RecordingInfo:
    """What ``info`` prints; from the summary when there is one, else from a full scan."""

    path: Path
    size_bytes: int
    indexed: bool
    profile: str
    library: str
    start_ns: int | None
    end_ns: int | None
    message_count: int
    chunk_count: int
    compressions: tuple[str, ...]
    channels: tuple[ChannelInfo, ...]
    metadata_names: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


class _NoSummary(Exception):
    """Internal: the file has no summary section; fall back to a scan."""


def _info_from_summary(path: Path) -> RecordingInfo:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise _NoSummary
        metadata_names = tuple(index.name for index in summary.metadata_indexes)
    stats = summary.statistics
    channels = tuple(
        ChannelInfo(
            topic=channel.topic,
            schema_name=_schema_name(summary.schemas, channel.schema_id),
            message_count=stats.channel_message_counts.get(channel_id, 0),
        )
        for channel_id, channel in sorted(summary.channels.items())
    )
    empty = stats.message_count == 0
    return RecordingInfo(
        path=path,
        size_bytes=path.stat().st_size,
        indexed=True,
        profile=header.profile,
        library=header.library,
        start_ns=None if empty else stats.message_start_time,
        end_ns=None if empty else stats.message_end_time,
        message_count=stats.message_count,
        chunk_count=stats.chunk_count,
        compressions=tuple(sorted({c.compression or "none" for c in summary.chunk_indexes})),
        channels=channels,
        metadata_names=metadata_names,
    )


def _schema_name(schemas: dict[int, Schema], schema_id: int) -> str:
    schema = schemas.get(schema_id)
    return "" if schema is None else schema.name


def _info_from_scan(report: CheckReport) -> RecordingInfo:
    return RecordingInfo(
        path=report.path,
        size_bytes=report.size_bytes,
        indexed=False,
        profile=report.profile,
        library=report.library,
        start_ns=report.start_ns,
        end_ns=report.end_ns,
        message_count=report.message_count,
        chunk_count=report.chunk_count,
        compressions=(),
        channels=tuple(
            ChannelInfo(c.topic, c.schema_name, c.message_count) for c in report.channels
        ),
        metadata_names=tuple(name for name, _ in report.metadata),
    )


def recording_info(path: Path) -> RecordingInfo:
    """Info on ``path``; a crashed file (no summary) is scanned record by record instead.

    Raises CheckError for a file that is no MCAP file, or has not even a complete header (an
    empty file): there is nothing to report on.
    """
    try:
        return _info_from_summary(path)
    except (_NoSummary, McapError, OSError, ValueError, struct.error):
        # Not indexed or the footer is garbage: check() tells a damaged file from a non-MCAP one.
        report = check(path)
    if not report.readable:
        raise CheckError(unreadable_reason(report))
    return _info_from_scan(report)


def _utc(stamp_ns: int | None) -> str:
    if stamp_ns is None:
        return "-"
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def format_info(info: RecordingInfo) -> str:
    """The text ``lfr recordings info`` prints."""
    duration_s = info.duration_s
    lines = [
        f"file:        {info.path} ({info.size_bytes} B)",
        f"indexed:     {'yes' if info.indexed else 'NO (crashed or truncated: scanned)'}",
        f"library:     {info.library or '-'}   profile: {info.profile or '-'}",
        f"start/end:   {_utc(info.start_ns)} … {_utc(info.end_ns)}",
        f"duration:    {duration_s:.3f} s",
        f"messages:    {info.message_count} in {info.chunk_count} chunks "
        f"({', '.join(info.compressions) or '?'})",
        f"metadata:    {', '.join(info.metadata_names) or '-'}",
        "channels:",
    ]
    width = max((len(c.topic) for c in info.channels), default=0)
    for channel in info.channels:
        rate = f"{channel.message_count / duration_s:10.2f} Hz" if duration_s > 0 else "      - Hz"
        lines.append(
            f"  {channel.topic:<{width}}  {channel.message_count:9d} msgs {rate}  "
            f"{channel.schema_name or '(no schema)'}"
        )
    return "\n".join(lines)


def format_report(report: CheckReport) -> str:
    """The text ``lfr recordings check`` prints."""
    state = "complete" if report.complete else "INCOMPLETE"
    lines = [
        f"{report.path}: {state}",
        f"  header: {'ok' if report.readable else 'missing'}   data end: "
        f"{_yes(report.has_data_end)}   summary: {_yes(report.has_summary)}   footer: "
        f"{_yes(report.has_footer)}",
        f"  complete chunks: {report.chunk_count}   skipped chunks: {report.chunks_skipped}",
        f"  messages: {report.message_count}   {_utc(report.start_ns)} … {_utc(report.end_ns)}",
        f"  valid bytes: {report.valid_bytes} of {report.size_bytes}   lost tail: "
        f"{report.lost_bytes} B",
    ]
    lines += [f"  {c.topic}: {c.message_count}" for c in report.channels]
    lines += [f"  problem: {p}" for p in report.problems]
    return "\n".join(lines)


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _info(args: argparse.Namespace) -> int:
    try:
        info = recording_info(Path(args.file))
    except CheckError as error:
        print(f"lfr recordings info: {error}", file=sys.stderr)
        return EXIT_BAD_FILE
    print(format_info(info))
    return EXIT_COMPLETE


def _check(args: argparse.Namespace) -> int:
    try:
        if args.recover is None:
            report = check(Path(args.file))
        else:
            report = recover(Path(args.file), Path(args.recover))
    except CheckError as error:
        print(f"lfr recordings check: {error}", file=sys.stderr)
        return EXIT_BAD_FILE
    print(format_report(report))
    if args.recover is not None:
        print(f"recovered {report.message_count} messages into {args.recover}")
    if not report.readable:
        return EXIT_BAD_FILE
    return EXIT_COMPLETE if report.complete else EXIT_LOSSY


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``recordings info|check`` to the ``lfr`` command line."""
    parser = subparsers.add_parser("recordings", help="inspect, check and recover MCAP files")
    verbs = parser.add_subparsers(dest="recordings_command", required=True, metavar="VERB")
    info = verbs.add_parser("info", help="channels, counts, rates, duration and schemas")
    info.add_argument("file", metavar="FILE", help="an MCAP recording")
    info.set_defaults(func=_info)
    checking = verbs.add_parser(
        "check", help="say what is complete and what was lost (exit 0 complete, 3 lossy, 2 bad)"
    )
    checking.add_argument("file", metavar="FILE", help="an MCAP recording, possibly crashed")
    checking.add_argument(
        "--recover", metavar="OUT", help="rewrite every complete message into a new file OUT"
    )
    checking.set_defaults(func=_check)
