"""check/recover: a clean file is complete; a file cut anywhere (a SIGKILL) gives back exactly
the messages of its complete chunks, and recover turns them into a valid, complete file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from mcapkit.check import (
    NothingToRecoverError,
    NotMcapError,
    OutputExistsError,
    UnreadableFileError,
    check,
    recover,
)
from mcapkit.sink import McapSink, SchemaSpec, SinkParams

T0_NS = 1_767_225_600_000_000_000
KEYS = ("lfr/r1/leader/force", "lfr/r1/follower/ranges")
METADATA = {"lfr": {"version": "0.1.0", "profile": "sim"}}


def _record(directory: Path, count: int = 600, chunk_size_bytes: int = 4096) -> Path:
    sink = McapSink(SinkParams(directory=directory, chunk_size_bytes=chunk_size_bytes), METADATA)
    for seq in range(count):
        key = KEYS[seq % 2]
        payload = json.dumps({"header": {"seq": seq}, "value": seq * 0.5}).encode()
        sink.write(
            key,
            payload,
            log_time_ns=T0_NS + seq * 1_000_000,
            publish_time_ns=T0_NS + seq,
            sequence=seq,
            schema=SchemaSpec(key.rsplit("/", 1)[1], '{"type": "object"}'),
        )
    sink.close()
    [path] = sink.stats.files
    return path


def _messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    with path.open("rb") as stream:
        return [
            (channel.topic, message.sequence, message.log_time, message.publish_time, message.data)
            for _schema, channel, message in make_reader(stream).iter_messages()
        ]


def _expected_counts(path: Path) -> list[tuple[int, int]]:
    """(end offset of each chunk record, messages in the file up to and including it)."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    ends, total = [], 0
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        with path.open("rb") as stream:
            in_chunk = sum(
                1
                for _ in make_reader(stream).iter_messages(
                    starting_at=index.message_start_time, ending_at=index.message_end_time
                )
            )
        total += in_chunk
        ends.append((index.chunk_start_offset + index.chunk_length, total))
    return ends


def test_a_clean_file_is_complete(tmp_path: Path) -> None:
    path = _record(tmp_path)
    report = check(path)
    assert report.complete and report.readable
    assert (report.has_data_end, report.has_summary, report.has_footer) == (True, True, True)
    assert (report.message_count, report.summary_message_count, report.lost_bytes) == (600, 600, 0)
    assert report.chunks_skipped == 0 and report.problems == ()
    assert {c.topic: c.message_count for c in report.channels} == {KEYS[0]: 300, KEYS[1]: 300}
    assert {c.schema_name for c in report.channels} == {"force", "ranges"}
    assert (report.start_ns, report.end_ns) == (T0_NS, T0_NS + 599 * 1_000_000)
    assert report.metadata == (("lfr", METADATA["lfr"]),)
    assert report.library == "lfr-recorder"


def test_every_truncation_gives_back_exactly_the_complete_chunks(tmp_path: Path) -> None:
    path = _record(tmp_path)
    data = path.read_bytes()
    original = _messages(path)
    chunk_ends = _expected_counts(path)
    assert len(chunk_ends) >= 5
    cuts = sorted(
        {
            *range(0, len(data), 97),
            *(end for end, _ in chunk_ends),
            *(end - 1 for end, _ in chunk_ends),
            len(data) - 1,
        }
    )
    for cut in cuts:
        cut_path = tmp_path / f"cut{cut}.mcap"
        cut_path.write_bytes(data[:cut])
        report = check(cut_path)
        expected = max((n for end, n in chunk_ends if end <= cut), default=0)
        assert report.message_count == expected, cut
        assert not report.complete
        assert report.valid_bytes + report.lost_bytes == cut
        if not report.readable:
            with pytest.raises(NothingToRecoverError):
                recover(cut_path, tmp_path / f"rec{cut}.mcap")
            assert not (tmp_path / f"rec{cut}.mcap").exists()
            continue
        out = tmp_path / f"rec{cut}.mcap"
        recover(cut_path, out)
        recovered = check(out)
        assert recovered.complete and recovered.message_count == expected, cut
        assert _messages(out) == original[:expected]
        assert recovered.metadata == report.metadata


def test_a_corrupt_chunk_is_skipped_and_the_rest_recovered(tmp_path: Path) -> None:
    path = _record(tmp_path)
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    second = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(path.read_bytes())
    data[second.chunk_start_offset + second.chunk_length - 20] ^= 0xFF  # inside compressed data
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    report = check(damaged)
    assert report.chunks_skipped == 1 and not report.complete
    assert 0 < report.message_count < 600
    recover(damaged, tmp_path / "out.mcap")
    assert check(tmp_path / "out.mcap").message_count == report.message_count


def test_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(UnreadableFileError):
        check(tmp_path / "missing.mcap")
    (tmp_path / "text.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(NotMcapError):
        check(tmp_path / "text.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    assert not check(tmp_path / "empty.mcap").readable
    path = _record(tmp_path, count=10)
    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(OutputExistsError):
        recover(path, tmp_path / "taken.mcap")
