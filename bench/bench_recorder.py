"""Sustained messages/s into McapSink vs the bare mcap Writer, measured in the same run.

Traffic: the sim profile's mix (1.2 kHz force, 30 Hz step length, 30 Hz ranges, 50 Hz commands,
5 Hz estimates), JSON payloads rendered from the real pydantic models (a few hundred bytes),
log times advancing at those rates so the sink closes chunks by age (1 s) as it does live.
Both runs write zstd chunks to a file in a temporary directory; the Writer uses its default
1 MiB chunk (its only trigger). Payloads are rendered before timing: this measures the writers.

    .venv/bin/python bench/bench_recorder.py [--seconds S] [--repeats N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mcap.writer import Writer

from bench.bench_replay import sim_messages
from mcapkit.sink import McapSink, SchemaSpec, SinkParams


def _sink_run(directory: Path, messages: list[tuple[str, str, bytes, int, int]]) -> float:
    schemas: dict[str, SchemaSpec] = {}
    sink = McapSink(SinkParams(directory=directory))
    start_s = time.perf_counter()
    for key, schema_name, payload, log_ns, seq in messages:
        schema = schemas.get(schema_name) or schemas.setdefault(
            schema_name, SchemaSpec(schema_name, '{"type": "object"}')
        )
        sink.write(
            key, payload, log_time_ns=log_ns, publish_time_ns=log_ns, sequence=seq, schema=schema
        )
    sink.close()
    return time.perf_counter() - start_s


def _writer_run(path: Path, messages: list[tuple[str, str, bytes, int, int]]) -> float:
    start_s = time.perf_counter()
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        channels: dict[str, int] = {}
        for key, schema_name, payload, log_ns, seq in messages:
            channel = channels.get(key)
            if channel is None:
                schema = writer.register_schema(schema_name, "jsonschema", b'{"type": "object"}')
                channel = channels[key] = writer.register_channel(key, "json", schema)
            writer.add_message(
                channel, log_time=log_ns, data=payload, publish_time=log_ns, sequence=seq
            )
        writer.finish()
    return time.perf_counter() - start_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="recording time to write")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    messages = list(sim_messages(args.seconds))
    mean_bytes = sum(len(m[2]) for m in messages) / len(messages)
    print(
        f"{len(messages)} messages ({args.seconds:.0f} s at sim rates), "
        f"mean payload {mean_bytes:.0f} B"
    )
    with tempfile.TemporaryDirectory() as tmp:
        sink_s, writer_s = [], []
        for repeat in range(args.repeats):
            sink_s.append(_sink_run(Path(tmp) / f"sink{repeat}", messages))
            writer_s.append(_writer_run(Path(tmp) / f"writer{repeat}.mcap", messages))
    best_sink, best_writer = min(sink_s), min(writer_s)
    n = len(messages)
    print(f"McapSink:        {n / best_sink:10.0f} msg/s  (best of {args.repeats})")
    print(f"mcap Writer:     {n / best_writer:10.0f} msg/s")
    print(f"sink / writer:   {best_writer / best_sink:10.2f} × the bare writer's throughput")
    print(
        f"sim load:        {n / args.seconds:10.0f} msg/s → sink headroom "
        f"{n / best_sink / (n / args.seconds):.0f}×"
    )


if __name__ == "__main__":
    main()
