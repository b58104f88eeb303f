"""Replay source over a generated one-hour recording at the sim rates: × faster than real time.

The recording: 1.2 kHz force, 30 Hz step length, 30 Hz ranges (four sensors), 50 Hz commands,
5 Hz estimates, JSON rendered from the real pydantic models (a few hundred bytes each), written
through McapSink with its defaults (zstd, 1 MiB / 1 s chunks). The timed part is what
``lfr replay --rate max`` does apart from publishing: read in log-time order, match the key
patterns, re-key to another robot, schedule. Baseline in the same run: the bare
``make_reader(...).iter_messages()`` loop over the same file.

    .venv/bin/python bench/bench_replay.py [--minutes M] [--keep FILE]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from mcap.reader import make_reader

from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from schemas.messages import Header, Message
from services.replay.source import (
    Pacing,
    RecordedMessage,
    Selection,
    iter_recording,
    schedule,
    window,
)
from tests import messages as msgs

T0_NS = 1_767_225_600_000_000_000
RATES_HZ = {
    "leader/force": 1200,
    "leader/step_length": 30,
    "follower/ranges": 30,
    "motion/command": 50,
    "intention/estimate": 5,
}


def _model(suffix: str, header: Header, i: int) -> Message:
    """Values that vary with ``i``, so payloads differ as recorded ones do."""
    x = (i % 1000) / 1000.0
    if suffix == "leader/force":
        return msgs.force_sample(
            header,
            fx_n=3.25 * x,
            fy_n=-1.5 + x,
            fz_n=0.125,
            mx_nm=0.01 * x,
            my_nm=-0.002,
            mz_nm=0.0005 * i % 7,
        )
    if suffix == "leader/step_length":
        return msgs.step_length(header, step_length_mm=350.0 + 100 * x)
    if suffix == "follower/ranges":
        d = 0.8 + (i % 400) / 1000
        sensors = tuple(msgs.range_reading(p, d) for p in ("front", "back", "left", "right"))
        return msgs.range_readings(header, sensors=sensors)
    if suffix == "motion/command":
        return msgs.motion_command(
            header, left_wheel_mps=0.2 * x, right_wheel_mps=0.2 * x, estimate_seq=i // 10
        )
    return msgs.intention_estimate(
        header,
        movement=x,
        movement_corrected=x,
        force_stamp_ns=header.stamp_ns,
        step_length_stamp_ns=header.stamp_ns,
        obstacle_stamp_ns=header.stamp_ns,
        oldest_input_age_s=0.03,
    )


def sim_messages(seconds: float) -> Iterator[tuple[str, str, bytes, int, int]]:
    """(key, schema name, JSON payload, log time [ns], seq) at the sim rates, in time order."""
    events = sorted(
        (round(i * 1e9 / rate_hz), suffix, i)
        for suffix, rate_hz in RATES_HZ.items()
        for i in range(int(seconds * rate_hz))
    )
    for offset_ns, suffix, i in events:
        stamp_ns = T0_NS + offset_ns
        model = _model(suffix, msgs.header(stamp_ns, seq=i, source="bench"), i)
        payload = model.model_dump_json().encode()
        yield f"lfr/r1/{suffix}", type(model).__name__, payload, stamp_ns + 150_000, i


def write_recording(directory: Path, seconds: float) -> Path:
    sink = McapSink(SinkParams(directory=directory, label="bench"))
    schemas: dict[str, SchemaSpec] = {}
    for key, name, payload, log_ns, seq in sim_messages(seconds):
        schema = schemas.get(name) or schemas.setdefault(name, SchemaSpec(name, "{}"))
        sink.write(
            key,
            payload,
            log_time_ns=log_ns,
            publish_time_ns=log_ns - 150_000,
            sequence=seq,
            schema=schema,
        )
    sink.close()
    return sink.stats.files[0]


def _time_source(path: Path) -> tuple[float, int]:
    selection = Selection(patterns=("lfr/*/**",), robot_id="r2")
    with path.open("rb") as stream:
        period_ns = window(stream, selection).period_ns

    def open_messages() -> Iterator[RecordedMessage]:
        with path.open("rb") as stream:
            yield from iter_recording(stream, selection)

    start_s, count = time.perf_counter(), 0
    for _item in schedule(open_messages, Pacing(rate=None), period_ns):
        count += 1
    return time.perf_counter() - start_s, count


def _time_bare(path: Path) -> tuple[float, int]:
    start_s, count = time.perf_counter(), 0
    with path.open("rb") as stream:
        for _ in make_reader(stream).iter_messages():
            count += 1
    return time.perf_counter() - start_s, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="recording length")
    parser.add_argument("--keep", type=Path, help="use/keep the recording at this path")
    args = parser.parse_args()
    seconds = args.minutes * 60
    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep
        if path is None or not path.exists():
            start_s = time.perf_counter()
            written = write_recording(Path(tmp), seconds)
            print(f"generated {seconds:.0f} s recording in {time.perf_counter() - start_s:.1f} s")
            if path is not None:
                written.replace(path)
            path = path or written
        print(f"recording: {path.stat().st_size / 1e6:.1f} MB")
        bare_s, bare_n = _time_bare(path)
        source_s, source_n = _time_source(path)
    assert bare_n == source_n
    print(f"messages:           {source_n}")
    print(f"bare iter_messages: {bare_s:8.2f} s  = {seconds / bare_s:7.1f}× real time")
    print(
        f"replay source:      {source_s:8.2f} s  = {seconds / source_s:7.1f}× real time "
        f"({bare_s / source_s:.2f}× the bare reader's speed)"
    )


if __name__ == "__main__":
    main()
