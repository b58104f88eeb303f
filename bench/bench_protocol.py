"""Codec throughput: encode + decode frames/s, against bare struct pack/unpack in the same run.

Run: .venv/bin/python bench/bench_protocol.py [n_frames]
Prints frames/s for (a) the baseline: struct.pack + struct.unpack of the same fields, no
framing, no CRC, no validation; (b) encode() + Decoder.feed() one frame at a time; (c) the
same decoder fed a 1000-frame stream in one call. Target: >= 100,000 frames/s for (b).
"""

from __future__ import annotations

import struct
import sys
import time

from services.gateway import protocol as p

TELEMETRY = p.TelemetryFrame(
    (350, 8190, 1200, 65535), (0, 2, 0, 4), 249.5, -250.0, 120.0, 3.5,
    p.OutriggerState.DEPLOYED, p.Fault.WATCHDOG_TRIPPED, 123456, 7,
)  # fmt: skip
MOTION = p.MotionFrame(250.0, -250.0, 10.5, 0.0, p.Outrigger.DEPLOY, p.CommandFlags.NONE)


def best_of(fn, n: int, repeats: int = 5) -> float:  # type: ignore[no-untyped-def]
    """Frames/s of the fastest of ``repeats`` runs (least disturbed by other load)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, time.perf_counter() - t0)
    return n / best


def baseline(frame: p.Frame, fmt: struct.Struct, fields: tuple[object, ...]):  # type: ignore[no-untyped-def]
    def run(n: int) -> None:
        for _ in range(n):
            fmt.unpack(fmt.pack(*fields))

    return run


def codec_single(frame: p.Frame):  # type: ignore[no-untyped-def]
    def run(n: int) -> None:
        dec = p.Decoder()
        for i in range(n):
            out = dec.feed(p.encode(frame, i & 0xFFFF))
        assert out and dec.accepted == n

    return run


def codec_stream(frame: p.Frame):  # type: ignore[no-untyped-def]
    def run(n: int) -> None:
        dec = p.Decoder()
        for start in range(0, n, 1000):
            stream = b"".join(p.encode(frame, i & 0xFFFF) for i in range(start, start + 1000))
            dec.feed(stream)
        assert dec.accepted >= n

    return run


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 50_000
    cases: list[tuple[str, p.Frame, struct.Struct, tuple[object, ...]]] = [
        ("MOTION_COMMAND", MOTION, struct.Struct("<BHffffBBH"),
         (1, 7, 250.0, -250.0, 10.5, 0.0, 2, 0, 0)),
        ("TELEMETRY", TELEMETRY, struct.Struct("<BH4H4BffffBHIHH"),
         (0x81, 7, 350, 8190, 1200, 65535, 0, 2, 0, 4, 249.5, -250.0, 120.0, 3.5, 2, 1, 123456,
          7, 0)),
    ]  # fmt: skip
    print(f"{n} frames per run, best of 5, Python {sys.version.split()[0]}")
    for name, frame, fmt, fields in cases:
        base = best_of(baseline(frame, fmt, fields), n)
        single = best_of(codec_single(frame), n)
        stream = best_of(codec_stream(frame), n)
        print(f"{name:15s} baseline struct pack+unpack {base:12,.0f} /s")
        print(f"{name:15s} encode+feed, 1 frame/call   {single:12,.0f} /s  "
              f"({single / base:.3f} x baseline)  target >= 100,000: "
              f"{'met' if single >= 100_000 else 'NOT met'}")  # fmt: skip
        print(f"{name:15s} encode+feed, 1000/call      {stream:12,.0f} /s  "
              f"({stream / base:.3f} x baseline)")  # fmt: skip


if __name__ == "__main__":
    main()
