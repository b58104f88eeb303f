"""mcapkit.reader: log-time order per chunk, channel and time filters, fallbacks and refusals."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from mcapkit.reader import NotIndexedError, iter_messages, read_metadata, read_summary
from mcapkit.sink import Compression, McapSink, SinkParams

T0_NS = 1_767_225_600_000_000_000
MS = 1_000_000


def _sink_file(tmp_path: Path, compression: Compression = Compression.ZSTD) -> Path:
    """Two keys over 1 s in 100 ms chunks; ``b`` arrives 3 ms late (log time before ``a``'s)."""
    params = SinkParams(directory=tmp_path, compression=compression, chunk_max_age_ns=100 * MS)
    sink = McapSink(params, {"meta": {"k": "v"}})
    for i in range(100):
        t_ns = T0_NS + i * 10 * MS
        sink.write("a", b"a%d" % i, log_time_ns=t_ns, publish_time_ns=t_ns, sequence=i)
        if i % 5 == 0:
            late_ns = t_ns - 3 * MS
            sink.write("b", b"b%d" % i, log_time_ns=late_ns, publish_time_ns=late_ns, sequence=i)
    sink.close()
    return sink.stats.files[0]


def _library(path: Path) -> list[tuple[int, int, bytes]]:
    with path.open("rb") as stream:
        return [
            (c.id, m.log_time, m.data)
            for _s, c, m in make_reader(stream).iter_messages(log_time_order=True)
        ]


def _ours(path: Path, **kwargs: object) -> list[tuple[int, int, bytes]]:
    with path.open("rb") as stream:
        summary = read_summary(stream)
        return [
            (channel_id, log_ns, data)
            for log_ns, channel_id, _pub, _seq, data in iter_messages(stream, summary, **kwargs)  # type: ignore[arg-type]
        ]


@pytest.mark.parametrize("compression", list(Compression))
def test_same_order_as_the_library_for_every_compression(
    tmp_path: Path, compression: Compression
) -> None:
    path = _sink_file(tmp_path, compression)
    ours = _ours(path)
    assert len(ours) == 120
    assert ours == _library(path)


def test_channel_and_time_filters(tmp_path: Path) -> None:
    path = _sink_file(tmp_path)
    with path.open("rb") as stream:
        summary = read_summary(stream)
    b_id = next(cid for cid, ch in summary.channels.items() if ch.topic == "b")
    only_b = _ours(path, channel_ids={b_id})
    assert [d for _c, _t, d in only_b] == [b"b%d" % i for i in range(0, 100, 5)]
    start_ns, end_ns = T0_NS + 250 * MS, T0_NS + 500 * MS
    window = _ours(path, start_ns=start_ns, end_ns=end_ns)
    assert window == [m for m in _library(path) if start_ns <= m[1] < end_ns]


def test_metadata_and_sequence_and_publish_time(tmp_path: Path) -> None:
    path = _sink_file(tmp_path)
    with path.open("rb") as stream:
        assert read_metadata(stream) == {"meta": {"k": "v"}}
        log_ns, _channel, publish_ns, sequence, data = next(
            iter_messages(stream, read_summary(stream))
        )
    # b0 arrived 3 ms late: its log time is the first.
    assert (data, sequence, publish_ns, log_ns) == (b"b0", 0, T0_NS - 3 * MS, T0_NS - 3 * MS)


def test_unchunked_and_overlapping_files_fall_back_to_the_library_merge(tmp_path: Path) -> None:
    for name, chunk_size, use_chunking in (("flat", 1024, False), ("overlap", 64, True)):
        path = tmp_path / f"{name}.mcap"
        with path.open("wb") as stream:
            writer = Writer(
                stream,
                chunk_size=chunk_size,
                compression=CompressionType.NONE,
                use_chunking=use_chunking,
            )
            writer.start()
            channel = writer.register_channel("k", "json", 0)
            for i in range(60):
                t_ns = T0_NS + (i % 2) * 7 * MS + (i // 2) * MS  # two clocks 7 ms apart
                writer.add_message(channel, log_time=t_ns, data=b"%d" % i, publish_time=t_ns)
            writer.finish()
        ours = _ours(path)
        assert len(ours) == 60
        assert [t for _c, t, _d in ours] == sorted(t for _c, t, _d in ours)


def test_crashed_and_corrupt_files_are_refused_with_a_pointer_to_recover(tmp_path: Path) -> None:
    path = _sink_file(tmp_path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with cut.open("rb") as stream, pytest.raises(NotIndexedError, match="--recover"):
        read_summary(stream)
    with path.open("rb") as stream:
        summary = read_summary(stream)
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    garbled = bytearray(data)
    body = first.chunk_start_offset + first.chunk_length - 8
    garbled[body - 16 : body] = b"\xff" * 16  # inside the compressed records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(garbled))
    with bad.open("rb") as stream, pytest.raises(NotIndexedError, match="chunk at byte"):
        list(iter_messages(stream, read_summary(stream)))
