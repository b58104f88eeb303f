"""Replay source: key matching (against zenoh's own), re-keying, windows, order and pacing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from mcapkit.reader import NotIndexedError
from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from services.replay.source import (
    BadPatternError,
    BadSelectionError,
    Pacing,
    RecordedMessage,
    Selection,
    StartPastEndError,
    absolute_pattern,
    iter_recording,
    key_matches,
    recorded_keys,
    rewrite_robot,
    schedule,
    stamp_shift_ns,
    window,
)

T0_NS = 1_767_225_600_000_000_000
FORCE_KEY, STEP_KEY = "lfr/r1/leader/force", "lfr/r1/leader/step_length"

CHUNK = st.sampled_from(["a", "b", "cd"])
PATTERN_CHUNK = st.sampled_from(["a", "b", "cd", "*", "**"])


@given(st.lists(PATTERN_CHUNK, min_size=1, max_size=5), st.lists(CHUNK, min_size=1, max_size=5))
def test_key_matching_agrees_with_zenoh(pattern_chunks: list[str], key_chunks: list[str]) -> None:
    pattern = zenoh.KeyExpr.autocanonize("/".join(pattern_chunks))
    key = "/".join(key_chunks)
    expected = pattern.intersects(zenoh.KeyExpr(key))
    assert key_matches(str(pattern), key) == expected


def test_key_matching_examples_and_bad_patterns() -> None:
    assert key_matches("lfr/*/leader/**", "lfr/r1/leader/force")
    assert key_matches("lfr/r1/**/force", "lfr/r1/force")
    assert not key_matches("lfr/*/leader", "lfr/r1/leader/force")
    for bad in ("", "lfr//x", "lfr/r$*", "lfr/le*"):
        with pytest.raises(BadPatternError):
            key_matches(bad, "lfr/r1")


def test_rewrite_robot() -> None:
    assert rewrite_robot("lfr/r1/leader/force", "r2") == "lfr/r2/leader/force"
    assert rewrite_robot("lfr/r1/leader/force", None) == "lfr/r1/leader/force"
    assert rewrite_robot("other/r1/x", "r2") == "other/r1/x"
    with pytest.raises(BadSelectionError):
        rewrite_robot("lfr/r1/x", "R/2")


def _recording(tmp_path: Path) -> Path:
    """2 s: force at 100 Hz and step length at 10 Hz, written out of log-time order per key."""
    sink = McapSink(SinkParams(directory=tmp_path, chunk_max_age_ns=300_000_000))
    force, step = SchemaSpec("ForceSample", "{}"), SchemaSpec("StepLength", "{}")
    for i in range(200):
        t_ns = T0_NS + i * 10_000_000
        sink.write(
            FORCE_KEY,
            json.dumps({"i": i}).encode(),
            log_time_ns=t_ns,
            publish_time_ns=t_ns - 1,
            sequence=i,
            schema=force,
        )
        if i % 10 == 5:
            # Step lengths arrive late: log time 3 ms before the force sample just written.
            sink.write(
                STEP_KEY,
                json.dumps({"i": i}).encode(),
                log_time_ns=t_ns - 3_000_000,
                publish_time_ns=t_ns - 4_000_000,
                sequence=i // 10,
                schema=step,
            )
    sink.close()
    return sink.stats.files[0]


def _read(path: Path, selection: Selection) -> list[RecordedMessage]:
    with path.open("rb") as stream:
        return list(iter_recording(stream, selection))


def test_everything_in_log_time_order_with_schema_names(tmp_path: Path) -> None:
    messages = _read(_recording(tmp_path), Selection())
    assert len(messages) == 220
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    assert messages[0].offset_ns == 0
    first_step = next(m for m in messages if m.key == STEP_KEY)
    assert (first_step.schema_name, first_step.sequence) == ("StepLength", 0)
    assert first_step.publish_time_ns == T0_NS + 46_000_000


def test_patterns_window_and_robot(tmp_path: Path) -> None:
    path = _recording(tmp_path)
    selection = Selection(
        patterns=("lfr/*/leader/step_length",),
        start_offset_ns=500_000_000,
        duration_ns=1_000_000_000,
        robot_id="r2",
    )
    messages = _read(path, selection)
    assert {m.key for m in messages} == {"lfr/r2/leader/step_length"}
    # Step lengths at 47, 147, … ms: the window [500 ms, 1500 ms) holds 547 … 1447.
    assert [m.offset_ns + 500_000_000 for m in messages] == [
        47_000_000 + 100_000_000 * k for k in range(5, 15)
    ]
    with path.open("rb") as stream:
        span = window(stream, selection)
    assert span.period_ns == 1_000_000_000


def test_window_clips_at_the_end_of_the_recording(tmp_path: Path) -> None:
    path = _recording(tmp_path)
    selection = Selection(start_offset_ns=1_900_000_000, duration_ns=10_000_000_000)
    with path.open("rb") as stream:
        span = window(stream, selection)
    assert span.period_ns == 90_000_001  # up to and including the last message at 1.99 s
    assert len(_read(path, selection)) == 11  # force at 1.90 … 1.99 s, step length at 1.947 s


def test_a_start_past_the_last_message_is_refused_with_the_length(tmp_path: Path) -> None:
    path = _recording(tmp_path)
    with path.open("rb") as stream:
        assert window(stream, Selection(start_offset_ns=1_990_000_000)).period_ns == 1
        with pytest.raises(StartPastEndError) as refused:
            window(stream, Selection(start_offset_ns=2_000_000_000))
        assert refused.value.length_s == pytest.approx(1.99)
        assert recorded_keys(stream) == (FORCE_KEY, STEP_KEY)


def test_relative_patterns_are_under_any_robot() -> None:
    assert absolute_pattern("leader/force") == "lfr/*/leader/force"
    assert absolute_pattern("lfr/r1/leader/**") == "lfr/r1/leader/**"
    assert absolute_pattern("**") == "**"
    selection = Selection(patterns=("leader/*",))
    assert selection.patterns == ("lfr/*/leader/*",)
    assert selection.wants(FORCE_KEY) and not selection.wants("lfr/r1/follower/state")


def test_one_stamp_shift_per_run_growing_one_period_per_loop_pass() -> None:
    assert stamp_shift_ns(5_000, 0, 2_000) == 5_000
    assert stamp_shift_ns(5_000, 3, 2_000) == 11_000


def test_an_unindexed_recording_is_refused(tmp_path: Path) -> None:
    data = _recording(tmp_path).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with cut.open("rb") as stream, pytest.raises(NotIndexedError):
        list(iter_recording(stream, Selection()))


def _library_order(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as stream:
        return [
            (c.topic, m.log_time, m.data)
            for _s, c, m in make_reader(stream).iter_messages(log_time_order=True)
        ]


def test_order_matches_the_mcap_reader_on_sink_files_and_on_overlapping_chunks(
    tmp_path: Path,
) -> None:
    path = _recording(tmp_path)
    ours = [(m.key, m.log_time_ns, m.payload) for m in _read(path, Selection())]
    assert ours == _library_order(path)
    # A writer whose chunks overlap in log time (two interleaved clocks): the merge fallback.
    overlapping = tmp_path / "overlap.mcap"
    with overlapping.open("wb") as stream:
        writer = Writer(stream, chunk_size=200)
        writer.start()
        channel = writer.register_channel("lfr/r1/k", "json", 0)
        for i in range(300):
            t_ns = T0_NS + (i % 2) * 7_000_000 + (i // 2) * 1_000_000  # two streams, 7 ms apart
            writer.add_message(channel, log_time=t_ns, data=b'{"i": %d}' % i, publish_time=t_ns)
        writer.finish()
    ours = [(m.key, m.log_time_ns, m.payload) for m in _read(overlapping, Selection())]
    assert ours == _library_order(overlapping)
    assert [t for _k, t, _p in ours] == sorted(t for _k, t, _p in ours)


def _message(offset_ns: int) -> RecordedMessage:
    return RecordedMessage("lfr/r1/k", b"{}", "", T0_NS + offset_ns, T0_NS, 0, offset_ns)


def test_pacing_rate_and_as_fast_as_possible() -> None:
    assert Pacing(rate=1.0).due_ns(250, 0, 1000) == 250
    assert Pacing(rate=2.0).due_ns(250, 0, 1000) == 125
    assert Pacing(rate=0.5).due_ns(250, 1, 1000) == 2500
    assert Pacing(rate=None).due_ns(10**12, 3, 10**12) == 0
    with pytest.raises(BadSelectionError):
        Pacing(rate=0.0)


def test_schedule_loops_one_period_apart_and_stops_without_loop() -> None:
    batch = [_message(0), _message(400), _message(900)]
    once = list(schedule(lambda: batch, Pacing(rate=2.0), period_ns=1000))
    assert [s.due_ns for s in once] == [0, 200, 450]
    looped = schedule(lambda: batch, Pacing(rate=1.0, loop=True), period_ns=1000)
    first_seven = [next(looped) for _ in range(7)]
    assert [(s.due_ns, s.iteration) for s in first_seven] == [
        (0, 0),
        (400, 0),
        (900, 0),
        (1000, 1),
        (1400, 1),
        (1900, 1),
        (2000, 2),
    ]
    assert list(schedule(lambda: [], Pacing(loop=True), period_ns=1000)) == []
