"""One hop through the bus against bare zenoh, in the same run.

Bus path: ``Publisher.put`` (pydantic → JSON) → zenoh → inbox callback → service thread wakes
→ ``Inbox.poll`` (JSON → validated ForceSample). Bare path: ``session.put`` of the same JSON
bytes → subscriber callback → a waiting thread wakes. Both use two peer sessions connected
over loopback TCP in one process, one message in flight at a time, blocks interleaved so
machine noise hits both alike. Target (docs/benchmarks.md): bus median ≤ 1.5 × bare median.

    .venv/bin/python bench/bench_bus.py [--samples 2000]
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from typing import Any

import zenoh

from schemas.messages import ForceSample
from schemas.topics import FORCE
from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port
from tests.messages import force_sample


def _pair() -> tuple[Bus, Bus]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    a = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), "bench", "pub")
    b = Bus.open(ZenohSettings(mode="peer", connect=(endpoint,), listen=()), "bench", "sub")
    time.sleep(1.0)
    return a, b


def _sample(pub) -> ForceSample:
    """The one payload both paths carry, every axis non-zero as a real sample's."""
    return force_sample(pub.header(), fx_n=1.5, fy_n=-0.25, fz_n=3.0, mx_nm=0.01, mz_nm=0.02)


def bus_hops(inbox, pub, b: Bus, count: int) -> list[float]:
    out = []
    for _ in range(count):
        start = time.perf_counter_ns()
        pub.put(_sample(pub))
        got: list[Any] = []
        while not got:
            b.wait(1.0)
            got = inbox.poll()
        out.append((time.perf_counter_ns() - start) / 1e3)
    return out


def bare_hops(a: Bus, b: Bus, count: int) -> list[float]:
    key = "lfr/bench/bare"
    arrived = threading.Event()
    sub = b.session.declare_subscriber(key, lambda s: (s.payload.to_bytes(), arrived.set()))
    zpub = a.session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON)
    payload = (
        ForceSample.model_validate_json(_sample(a.publisher(FORCE)).model_dump_json())
        .model_dump_json()
        .encode()
    )
    time.sleep(0.5)
    out = []
    for _ in range(count):
        arrived.clear()
        start = time.perf_counter_ns()
        zpub.put(payload)
        arrived.wait(1.0)
        out.append((time.perf_counter_ns() - start) / 1e3)
    sub.undeclare()
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--blocks", type=int, default=5)
    args = parser.parse_args()
    a, b = _pair()
    inbox, pub = b.subscribe(FORCE), a.publisher(FORCE)
    bus_us: list[float] = []
    bare_us: list[float] = []
    per_block = args.samples // args.blocks
    for _ in range(args.blocks):
        bare_us += bare_hops(a, b, per_block)
        bus_us += bus_hops(inbox, pub, b, per_block)
    a.close()
    b.close()
    bare_p50, bus_p50 = statistics.median(bare_us), statistics.median(bus_us)
    q = lambda xs: statistics.quantiles(xs, n=100)[98]  # noqa: E731
    print(f"bare zenoh hop: p50 {bare_p50:7.1f} us  p99 {q(bare_us):7.1f} us  (n={len(bare_us)})")
    print(f"bus hop       : p50 {bus_p50:7.1f} us  p99 {q(bus_us):7.1f} us  (n={len(bus_us)})")
    ratio = bus_p50 / bare_p50
    verdict = "OK" if ratio <= 1.5 else "MISSED"
    print(f"ratio bus/bare at the median: {ratio:.2f} (target <= 1.5): {verdict}")


if __name__ == "__main__":
    main()
