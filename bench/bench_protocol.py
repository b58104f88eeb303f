"""Codec throughput: encode + decode frames/s, this codec against its previous version and bare
struct pack/unpack, all in the same run.

Run: .venv/bin/python bench/bench_protocol.py [n_frames] [--repeats 7]

Prints frames/s, best of ``repeats`` runs interleaved across every variant (so a burst of
machine load hits them alike), for

* baseline: struct.pack + struct.unpack of the same fields, no framing, no CRC, no checks;
* before: ``services/gateway/protocol.py`` as of commit BEFORE_COMMIT, the last with COBS
  written by hand (loaded with ``git show``; skipped with a note when git or the commit is
  unavailable);
* now: the working-tree ``services.gateway.protocol``, COBS from the ``cobs`` package;

each as (a) ``encode()`` + ``Decoder.feed()`` one frame per call and (b) a 1000-frame stream per
``feed``. Target (docs/benchmarks.md): >= 100,000 frames/s for (a). Before timing, the two
codecs are checked to produce identical bytes and identical decoded frames on the benchmark
frames.
"""

from __future__ import annotations

import argparse
import importlib.util
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from services.gateway import protocol as now_codec

BEFORE_COMMIT = "939b4ba61ed45ad4b88e78d46b027ff00a62dfbd"  # the hand-written COBS
CODEC_PATH = "services/gateway/protocol.py"
REPO = Path(__file__).resolve().parent.parent
Run = Callable[[int], None]


def load_before() -> ModuleType | None:
    """The codec at BEFORE_COMMIT as a separate module, or None if git cannot give it."""
    try:
        source = subprocess.run(
            ["git", "show", f"{BEFORE_COMMIT}:{CODEC_PATH}"],
            cwd=REPO,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"(no 'before' codec: {exc})")
        return None
    path = Path(tempfile.mkdtemp()) / "protocol_before.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("protocol_before", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while decorating
    spec.loader.exec_module(module)
    return module


def motion(m: Any) -> Any:
    return m.MotionFrame(250.0, -250.0, 10.5, 0.0, m.Outrigger.DEPLOY, m.CommandFlags.NONE)


def telemetry(m: Any) -> Any:
    return m.TelemetryFrame(
        (350, 8190, 1200, 65535),
        (0, 2, 0, 4),
        249.5,
        -250.0,
        120.0,
        3.5,
        m.OutriggerState.DEPLOYED,
        m.Fault.WATCHDOG_TRIPPED,
        123456,
        7,
    )


CASES: list[tuple[str, Callable[[Any], Any], struct.Struct, tuple[object, ...]]] = [
    (
        "MOTION_COMMAND",
        motion,
        struct.Struct("<BHffffBBH"),
        (1, 7, 250.0, -250.0, 10.5, 0.0, 2, 0, 0),
    ),
    (
        "TELEMETRY",
        telemetry,
        struct.Struct("<BH4H4BffffBHIHH"),
        (
            0x81,
            7,
            350,
            8190,
            1200,
            65535,
            0,
            2,
            0,
            4,
            249.5,
            -250.0,
            120.0,
            3.5,
            2,
            1,
            123456,
            7,
            0,
        ),
    ),
]


def baseline(fmt: struct.Struct, fields: tuple[object, ...]) -> Run:
    def run(n: int) -> None:
        for _ in range(n):
            fmt.unpack(fmt.pack(*fields))

    return run


def codec_single(m: Any, frame: Any) -> Run:
    def run(n: int) -> None:
        dec, encode = m.Decoder(), m.encode
        out = []
        for i in range(n):
            out = dec.feed(encode(frame, i & 0xFFFF))
        assert out and dec.accepted == n

    return run


def codec_stream(m: Any, frame: Any) -> Run:
    def run(n: int) -> None:
        dec, encode = m.Decoder(), m.encode
        for start in range(0, n, 1000):
            stream = b"".join([encode(frame, i & 0xFFFF) for i in range(start, start + 1000)])
            dec.feed(stream)
        assert dec.accepted >= n

    return run


def check_same(before: Any, make: Callable[[Any], Any]) -> None:
    """Identical wire bytes and identical decoded frames (by repr) from both codecs."""
    for seq in (0, 7, 0xFFFF):
        wire = now_codec.encode(make(now_codec), seq)
        assert wire == before.encode(make(before), seq)
        got = [repr(d) for d in now_codec.Decoder().feed(wire)]
        assert got == [repr(d) for d in before.Decoder().feed(wire)]


def measure(runs: dict[str, Run], n: int, repeats: int) -> dict[str, float]:
    """Frames/s of each run, best of ``repeats``, with the runs interleaved per repeat."""
    best = dict.fromkeys(runs, float("inf"))
    for _ in range(repeats):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            fn(n)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {name: n / s for name, s in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("n", type=int, nargs="?", default=50_000, help="frames per run")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    before = load_before()
    codecs = {"now": now_codec} | ({"before": before} if before is not None else {})
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(
        f"{args.n} frames per run, best of {args.repeats} interleaved, "
        f"Python {sys.version.split()[0]}, load average {load}"
    )
    for name, make, fmt, fields in CASES:
        if before is not None:
            check_same(before, make)
        runs = {"baseline": baseline(fmt, fields)}
        for tag, m in codecs.items():
            runs[f"{tag} single"] = codec_single(m, make(m))
            runs[f"{tag} stream"] = codec_stream(m, make(m))
        rate = measure(runs, args.n, args.repeats)
        base = rate["baseline"]
        print(f"{name:15s} baseline struct pack+unpack        {base:12,.0f} /s")
        for label in ("single", "stream"):
            what = "1 frame/call" if label == "single" else "1000/call   "
            for tag in ("before", "now"):
                if f"{tag} {label}" not in rate:
                    continue
                r = rate[f"{tag} {label}"]
                line = (
                    f"{name:15s} {tag:6s} encode+feed, {what} {r:12,.0f} /s  "
                    f"({r / base:.3f} x baseline)"
                )
                if label == "single" and tag == "now":
                    line += f"  target >= 100,000: {'met' if r >= 100_000 else 'NOT met'}"
                if tag == "now" and f"before {label}" in rate:
                    line += f"  now/before {r / rate[f'before {label}']:.2f} x"
                print(line)


if __name__ == "__main__":
    main()
