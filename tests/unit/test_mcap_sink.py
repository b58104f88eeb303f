"""McapSink: channels, times, metadata, chunk closing by size and by age, rotation, names."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pydantic import ValidationError

from mcapkit.check import check
from mcapkit.sink import (
    InvalidMessageError,
    McapSink,
    SchemaConflictError,
    SchemaSpec,
    SinkClosedError,
    SinkParams,
    file_name,
)

T0_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z
FORCE = SchemaSpec("ForceSample", json.dumps({"type": "object", "title": "ForceSample"}))
STEP = SchemaSpec("StepLength", json.dumps({"type": "object", "title": "StepLength"}))


def _payload(seq: int) -> bytes:
    return json.dumps({"header": {"stamp_ns": T0_NS + seq, "seq": seq}, "fx_n": 1.5}).encode()


def _write_series(sink: McapSink, key: str, count: int, period_ns: int, schema=FORCE) -> None:
    for seq in range(count):
        sink.write(
            key,
            _payload(seq),
            log_time_ns=T0_NS + seq * period_ns,
            publish_time_ns=T0_NS + seq * period_ns - 500,
            sequence=seq,
            schema=schema,
        )


def _messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        return [
            (channel.topic, message.sequence, message.log_time, message.publish_time, message.data)
            for _schema, channel, message in reader.iter_messages()
        ]


def _chunk_indexes(path: Path):
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return summary.chunk_indexes


def test_round_trip_keeps_channels_schemas_times_sequence_and_metadata(tmp_path: Path) -> None:
    metadata = {"lfr": {"version": "0.1.0", "profile": "sim"}, "config/intention": {"a": "1"}}
    sink = McapSink(SinkParams(directory=tmp_path), metadata)
    _write_series(sink, "lfr/r1/leader/force", 10, 833_333)
    _write_series(sink, "lfr/r1/leader/step_length", 3, 33_333_333, schema=STEP)
    sink.write("lfr/r1/other", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=0)
    sink.close()

    [path] = sink.stats.files
    with path.open("rb") as stream:
        reader = make_reader(stream)
        seen = {channel.topic: (schema, channel) for schema, channel, _ in reader.iter_messages()}
        found_metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    schema, channel = seen["lfr/r1/leader/force"]
    assert channel.message_encoding == "json"
    assert schema is not None
    assert (schema.name, schema.encoding, schema.data) == (
        "ForceSample",
        "jsonschema",
        FORCE.text.encode(),
    )
    assert seen["lfr/r1/other"][0] is None  # schemaless JSON: schema id 0
    assert found_metadata == metadata
    force = [m for m in _messages(path) if m[0] == "lfr/r1/leader/force"]
    assert [m[1] for m in force] == list(range(10))
    assert force[3][2:] == (T0_NS + 3 * 833_333, T0_NS + 3 * 833_333 - 500, _payload(3))
    assert sink.stats.messages == 14
    assert sink.stats.messages_per_key["lfr/r1/leader/step_length"] == 3


def test_chunks_close_after_one_second_of_log_time(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path, chunk_size_bytes=64 * 1024 * 1024))
    _write_series(sink, "lfr/r1/leader/force", 5000, 1_000_000)  # 5 s at 1 kHz
    sink.close()
    chunks = _chunk_indexes(sink.stats.files[0])
    assert len(chunks) == 5
    for chunk in chunks:
        assert chunk.message_end_time - chunk.message_start_time < 1_000_000_000


def test_chunks_close_at_the_size_limit(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path, chunk_size_bytes=4096))
    _write_series(sink, "lfr/r1/leader/force", 2000, 1_000)  # 2 ms of log time in all
    sink.close()
    chunks = _chunk_indexes(sink.stats.files[0])
    one_message_bytes = len(_payload(1999)) + 31
    assert len(chunks) >= 2000 * one_message_bytes // (4096 + one_message_bytes)
    assert all(c.uncompressed_size < 4096 + one_message_bytes + 512 for c in chunks)
    assert len(_messages(sink.stats.files[0])) == 2000


def test_tick_closes_an_idle_chunk_so_an_unfinished_file_holds_it(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path))
    _write_series(sink, "lfr/r1/leader/force", 3, 1_000_000)
    path = sink.current_path
    assert path is not None
    sink.tick(T0_NS + 900_000_000)
    assert check(path).message_count == 0  # still in the open chunk
    sink.tick(T0_NS + 1_000_000_000)
    report = check(path)  # the file is not finished: no footer yet
    assert (report.message_count, report.has_footer) == (3, False)
    sink.close()


def test_a_crash_loses_at_most_about_one_second(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path))
    _write_series(sink, "lfr/r1/leader/force", 12_000, 833_333)  # 10 s at 1.2 kHz
    path = sink.current_path
    assert path is not None
    crashed = tmp_path / "crashed.mcap"
    crashed.write_bytes(path.read_bytes())  # what a SIGKILL now would leave on disk
    report = check(crashed)
    assert 12_000 - 1200 <= report.message_count < 12_000
    sink.close()


def test_rotation_by_duration_splits_into_complete_named_files(tmp_path: Path) -> None:
    metadata = {"lfr": {"profile": "sim"}}
    params = SinkParams(directory=tmp_path, label="scenario1", rotate_duration_ns=3_000_000_000)
    sink = McapSink(params, metadata)
    _write_series(sink, "lfr/r1/leader/force", 1000, 10_000_000)  # 10 s at 100 Hz
    sink.close()
    files = sink.stats.files
    assert [f.name for f in files] == [
        "scenario1_2026-01-01T00-00-00.000Z.mcap",
        "scenario1_2026-01-01T00-00-03.000Z.mcap",
        "scenario1_2026-01-01T00-00-06.000Z.mcap",
        "scenario1_2026-01-01T00-00-09.000Z.mcap",
    ]
    reports = [check(f) for f in files]
    assert all(r.complete for r in reports)
    assert [r.message_count for r in reports] == [300, 300, 300, 100]
    assert all(r.metadata == (("lfr", {"profile": "sim"}),) for r in reports)


def test_rotation_by_size_keeps_every_message(tmp_path: Path) -> None:
    params = SinkParams(directory=tmp_path, chunk_size_bytes=8192, rotate_size_bytes=20_000)
    sink = McapSink(params)
    _write_series(sink, "lfr/r1/leader/force", 3000, 1_000)
    sink.close()
    assert len(sink.stats.files) >= 3
    assert len(set(sink.stats.files)) == len(sink.stats.files)  # same-millisecond names differ
    total = 0
    for path in sink.stats.files:
        report = check(path)
        assert report.complete
        total += report.message_count
    assert total == 3000
    sequences = [m[1] for path in sink.stats.files for m in _messages(path)]
    assert sequences == list(range(3000))


def test_lz4_chunks(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path, compression="lz4"))
    _write_series(sink, "lfr/r1/leader/force", 100, 1_000_000)
    sink.close()
    assert {c.compression for c in _chunk_indexes(sink.stats.files[0])} == {"lz4"}
    assert len(_messages(sink.stats.files[0])) == 100


def test_file_name_is_utc_iso_like_without_colons() -> None:
    assert file_name("lfr", T0_NS + 1_234_567_890) == "lfr_2026-01-01T00-00-01.234Z.mcap"
    assert ":" not in file_name("x", 0)


def test_label_must_be_a_safe_file_name_part(tmp_path: Path) -> None:
    with pytest.raises(ValidationError):
        SinkParams(directory=tmp_path, label="../escape")


def test_sequence_wraps_to_the_uint32_mcap_field(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path))
    sink.write("lfr/r1/k", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=2**32 + 7)
    sink.close()
    assert _messages(sink.stats.files[0])[0][1] == 7


def test_errors(tmp_path: Path) -> None:
    sink = McapSink(SinkParams(directory=tmp_path))
    sink.write(
        "lfr/r1/k", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=0, schema=FORCE
    )
    changed = SchemaSpec("ForceSample", "{}")
    with pytest.raises(SchemaConflictError):
        sink.write(
            "lfr/r1/j", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=0, schema=changed
        )
    with pytest.raises(InvalidMessageError):
        sink.write("lfr/r1/k", b"{}", log_time_ns=-1, publish_time_ns=T0_NS, sequence=0)
    sink.close()
    sink.close()  # idempotent
    with pytest.raises(SinkClosedError):
        sink.write("lfr/r1/k", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=1)
    with pytest.raises(SinkClosedError):
        sink.tick(T0_NS)
