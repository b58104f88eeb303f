"""Leader force-sensor benchmarks; prints figures, asserts nothing.

1. Decode throughput: the real codec (deframe, unstuff, BCC, length check, parse, counts→SI)
   over a recorded-like byte stream fed in 300-byte chunks (about what one USB read holds),
   against a baseline in the same run that only ``struct.unpack``s fixed 25-byte records
   (no framing, no checks) — the floor any Python parser pays.
2. End to end at 1.2 kHz: the simulated sensor in its own process, the leader_sensor
   ``serve()`` in this process (real driver over ``socket://``, real zenoh publisher), and a
   subscriber in a third process counting leader/force messages and checking their sequence.
   Frames are counted end to end: frames the sim put on the wire during the window vs messages
   the subscriber received (+ the zeroing frames, which are not published). CPU % of one core
   is ``time.process_time()`` over wall time of this process (the service and its zenoh
   threads) during the steady window. Baseline in the same run: a loop that only publishes
   1200 ForceSample/s on the same kind of bus, no serial, no codec.

Run: ``.venv/bin/python bench/bench_leader_sensor.py [--seconds 10]``
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from schemas.topics import FORCE  # noqa: E402
from services.common.bus import Bus  # noqa: E402
from services.common.settings import ZenohSettings  # noqa: E402
from services.leader_sensor import leptrino as lp  # noqa: E402
from services.leader_sensor.service import LeaderSensorSettings, serve  # noqa: E402
from services.sim_leptrino.control import control_command  # noqa: E402
from tests.helpers import free_tcp_port  # noqa: E402
from tests.messages import force_sample  # noqa: E402

RATED = lp.RatedValues((500.0,) * 3, (4.0,) * 3)


# --------------------------------------------------------------------------- 1. decode


def _stream(n: int) -> bytes:
    # Varied counts, some with 0x10 bytes so stuffing is exercised as in real data.
    frames = [
        lp.encode_data_frame(
            (
                (k * 37) % 20000 - 10000,
                0x1010 if k % 7 == 0 else k % 300,
                -k % 5000,
                1,
                -1,
                k % 4096,
            )
        )
        for k in range(n)
    ]
    return b"".join(frames)


def bench_decode(n: int = 200_000, chunk: int = 300) -> None:
    wire = _stream(n)
    chunks = [wire[i : i + chunk] for i in range(0, len(wire), chunk)]
    dec = lp.FrameDecoder()
    t0 = time.perf_counter()
    got = 0
    for c in chunks:
        for f in dec.feed(c):
            if isinstance(f, lp.Message):
                d = lp.parse_data_body(f.body)
                if d is not None:
                    lp.counts_to_si(d.counts, RATED)
                    got += 1
    codec_s = time.perf_counter() - t0
    assert got == n, (got, n)

    plain = b"".join(b"\x10\x02" + bytes(20) + b"\x10\x03\x00" for _ in range(n))
    unpack = struct.Struct("<6h").unpack_from
    t0 = time.perf_counter()
    for off in range(0, len(plain), 25):
        unpack(plain, off + 6)
    base_s = time.perf_counter() - t0
    rate, base = n / codec_s, n / base_s
    print(
        f"decode: codec {rate:,.0f} frames/s ({codec_s / n * 1e6:.2f} us/frame), "
        f"bare struct baseline {base:,.0f} frames/s; codec/baseline time ratio "
        f"{codec_s / base_s:.1f}x; headroom over 1.2 kHz: {rate / 1200:,.0f}x"
    )


# --------------------------------------------------------------------------- 2. end to end


def subscriber(endpoint: str, robot_id: str, seconds: float) -> None:
    """Child role: count leader/force messages until SIGTERM or ``seconds``; print JSON."""
    bus = Bus.open(ZenohSettings(connect=(endpoint,), listen=()), robot_id, source="bench_sub")
    inbox = bus.subscribe(FORCE, capacity=1_000_000)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    count, first, last, gaps = 0, None, None, 0
    end = time.monotonic() + seconds
    print("ready", flush=True)
    while not stop.is_set() and time.monotonic() < end:
        bus.wait(0.05)
        for r in inbox.poll():
            seq = r.msg.header.seq
            if last is not None and seq != last + 1:
                gaps += 1
            first = seq if first is None else first
            last, count = seq, count + 1
    print(
        json.dumps(
            {
                "count": count,
                "first": first,
                "last": last,
                "gaps": gaps,
                "invalid": inbox.invalid,
                "dropped": inbox.dropped,
            }
        ),
        flush=True,
    )
    bus.close()


def _spawn(args: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, *args],
        env={**os.environ, **env},
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=10)
    return out


def _start_subscriber(endpoint: str, robot_id: str) -> subprocess.Popen[str]:
    sub = _spawn(
        [__file__, "--role", "subscriber", "--endpoint", endpoint, "--robot", robot_id], {}
    )
    assert sub.stdout is not None and sub.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # let zenoh declare the subscription to the publisher's peer
    return sub


def bench_publish_baseline(seconds: float) -> float:
    """CPU % of this process publishing 1200 ForceSample/s and nothing else."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    bus = Bus.open(ZenohSettings(connect=(), listen=(endpoint,)), "benchbase", source="base")
    sub = _start_subscriber(endpoint, "benchbase")
    pub = bus.publisher(FORCE)
    period = 1 / 1200
    c0, w0, k = time.process_time(), time.monotonic(), 0
    while time.monotonic() - w0 < seconds:
        # Publish in 6-frame batches like the driver's 5 ms reads.
        target = int((time.monotonic() - w0) / period)
        while k < target:
            pub.put(force_sample(pub.header(), fx_n=1.0))
            k += 1
        time.sleep(0.005)
    cpu = (time.process_time() - c0) / (time.monotonic() - w0) * 100
    res = json.loads(_finish(sub).strip().splitlines()[-1])
    bus.close()
    print(
        f"publish-only baseline: {k} published, subscriber got {res['count']} "
        f"(gaps {res['gaps']}), CPU {cpu:.1f}% of one core"
    )
    return cpu


def bench_end_to_end(seconds: float) -> float:
    data_port, ctl_port = free_tcp_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    sim = _spawn(
        ["-m", "services.sim_leptrino"],
        {
            "LFR_CONFIG_DIR": str(ROOT / "config"),
            "LFR_ZENOH__CONNECT": "[]",
            "LFR_ZENOH__LISTEN": '["tcp/127.0.0.1:0"]',
            "SIM_LEPTRINO_PORT": str(data_port),
            "SIM_LEPTRINO_CONTROL_PORT": str(ctl_port),
            "LFR_ROBOT_ID": "benchsim",
        },
    )
    time.sleep(2.0)  # imports and bind
    bus = Bus.open(ZenohSettings(connect=(), listen=(endpoint,)), "bench", source="leader_sensor")
    sub = _start_subscriber(endpoint, "bench")
    settings = LeaderSensorSettings(
        robot_id="bench",
        port=f"socket://127.0.0.1:{data_port}",
        zenoh=ZenohSettings(connect=(), listen=()),
    )
    stop = threading.Event()
    thread = threading.Thread(target=serve, args=(settings, bus, stop), daemon=True)
    thread.start()
    time.sleep(1.0)  # start-up and zeroing
    c0, w0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    cpu = (time.process_time() - c0) / (time.monotonic() - w0) * 100
    # Freeze the wire: from here every frame is dropped by the sim, so frames_sent is final.
    report = control_command("127.0.0.1", ctl_port, "drop 100000000")
    time.sleep(1.0)  # let frames in flight arrive (the service then logs a stall: expected)
    res = json.loads(_finish(sub).strip().splitlines()[-1])
    stop.set()
    thread.join(10)
    bus.close()
    _finish(sim)
    sent = int(report["frames_sent"])  # type: ignore[call-overload]
    # The zeroer withholds the first zero_samples - 1 frames; the last one is published zeroed.
    zeroing = settings.processing.zero_samples - 1
    lost = sent - zeroing - res["count"]
    print(
        f"end to end: sim sent {sent} frames; subscriber received {res['count']} "
        f"(+{zeroing} zeroing frames not published) -> lost {lost}; seq gaps {res['gaps']}; "
        f"window {seconds:.0f} s; service CPU {cpu:.1f}% of one core"
    )
    return cpu


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--role", default="bench")
    parser.add_argument("--endpoint")
    parser.add_argument("--robot")
    args = parser.parse_args()
    if args.role == "subscriber":
        subscriber(args.endpoint, args.robot, 3600)
        return
    bench_decode()
    base = bench_publish_baseline(args.seconds)
    full = bench_end_to_end(args.seconds)
    print(f"service CPU / publish-only CPU: {full / base:.2f}x")


if __name__ == "__main__":
    main()
