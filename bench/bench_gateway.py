"""Gateway added latency: MotionCommand published -> its frame's bytes at the follower's socket.

Setup, all on loopback: this process holds the Zenoh hub peer, the publisher and two fake
followers (TCP servers built from the codec, each with a thread blocked in ``recv`` that stamps
every arrival with ``time.time_ns()``). Two paths are measured, interleaved block by block so
machine load hits both alike:

* gateway: the real service (``python -m services.gateway``, its own process, default
  config/gateway.yaml with ``port_url=socket://...``) dialling fake follower 1, which sends
  READY and 50 Hz TELEMETRY like the firmware. Its path: zenoh callback -> inbox -> service
  thread wakes -> JSON validation -> forwarding decision -> encode -> pyserial write.
* bare: a plain zenoh subscriber in its own process whose callback writes the same frame's
  bytes (pre-encoded, looked up by an attachment) straight to a TCP socket to fake follower 2.
  This is the floor: one zenoh hop plus one loopback TCP write, no decoding, no thread hop.

Latency of one command = follower arrival time - the publisher's clock just before ``put``
(one clock, this process). The gateway's added latency is reported as gateway minus bare at
p50 and at p99, per command rate (50 Hz and 1 kHz). Target (docs/benchmarks.md): added p99 < 0.5 ms.
Each command's wheel speeds encode its index, so every arrival is matched to its command.

    .venv/bin/python bench/bench_gateway.py [--seconds-50hz 12] [--seconds-1khz 6]
        [--blocks 4] [--poll-s 0.002]
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from schemas.messages import DeviceStatus, MotionCommand
from schemas.topics import FOLLOWER_LINK, MOTION_COMMAND
from services.common.bus import Bus, zenoh_config
from services.common.settings import ZenohSettings
from services.gateway import protocol as pr
from tests import messages as msgs
from tests.helpers import free_tcp_port

ROOT = Path(__file__).resolve().parent.parent
DEADLINE_NS = 100_000_000  # every command valid for 100 ms, as motion sends them
TELEMETRY_PERIOD_S = 0.02  # the firmware's 50 Hz
BOOT_S = 0.2  # fake follower: connect -> READY
TARGET_ADDED_P99_US = 500.0  # docs/benchmarks.md
STALL_US = 2000.0  # a bare zenoh->socket write slower than this is the machine, not code


# --- the command <-> index mapping both paths share ---------------------------------------


def wheel_mm_s(index: int) -> tuple[int, int]:
    """Index -> (left, right) [mm/s], unique for 10**6 commands, within ±2 m/s."""
    return index % 1000, index // 1000 % 1000


def index_of(frame: pr.MotionFrame) -> int:
    return round(frame.left_wheel_mm_s) + 1000 * round(frame.right_wheel_mm_s)


def command(index: int, stamp_ns: int) -> MotionCommand:
    left, right = wheel_mm_s(index)
    return msgs.motion_command(
        msgs.header(stamp_ns, seq=index, source="bench"),
        left_wheel_mps=left / 1000,
        right_wheel_mps=right / 1000,
        lift_mps=0.01,
        outrigger="deploy",
        deadline_in_ns=DEADLINE_NS,
    )


def wire(index: int) -> bytes:
    """The bytes the gateway writes for command ``index`` (its seq aside)."""
    left, right = wheel_mm_s(index)
    frame = pr.MotionFrame(float(left), float(right), 10.0, 0.0, pr.Outrigger.DEPLOY)
    return pr.encode(frame, index & 0xFFFF)


# --- the bare baseline (child process) ---------------------------------------------------


def bare_child(endpoint: str, key: str, port: int, count: int) -> None:
    wires = [wire(i) for i in range(count)]
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # as the gateway sets it
    session = zenoh.open(zenoh_config(ZenohSettings(mode="peer", connect=(endpoint,), listen=())))

    def on_sample(sample: zenoh.Sample) -> None:
        att = sample.attachment
        if att is not None:
            sock.sendall(wires[int.from_bytes(att.to_bytes(), "little")])

    sub = session.declare_subscriber(key, on_sample)
    print("ready", flush=True)
    sys.stdin.read()  # until the parent closes our stdin
    sub.undeclare()
    session.close()
    sock.close()


# --- fake followers ------------------------------------------------------------------------


@dataclass
class Follower:
    """A TCP server; records (arrival ns, bytes) per recv; optionally READY + TELEMETRY."""

    telemetry: bool
    server: socket.socket = field(default_factory=lambda: socket.create_server(("127.0.0.1", 0)))
    arrivals: list[tuple[int, bytes]] = field(default_factory=list)
    connected: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)

    @property
    def port(self) -> int:
        return int(self.server.getsockname()[1])

    def start(self) -> None:
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while not self.stop.is_set():  # a reconnecting gateway gets a fresh session
            conn, _ = self.server.accept()
            threading.Thread(target=self._session, args=(conn,), daemon=True).start()

    def _session(self, conn: socket.socket) -> None:
        self.connected.set()
        if self.telemetry:
            # READY after a boot delay, as a Mega sends it ~1 s after the open resets it:
            # pyserial's open() flushes its input, so a READY sent at once can be lost.
            time.sleep(BOOT_S)
            conn.sendall(b"\x00" + pr.encode(pr.ReadyFrame(), 0))
            threading.Thread(target=self._telemetry, args=(conn,), daemon=True).start()
        with suppress(OSError):
            while data := conn.recv(65536):
                self.arrivals.append((time.time_ns(), data))
        conn.close()

    def _telemetry(self, conn: socket.socket) -> None:
        seq, uptime_ms = 0, 0
        while not self.stop.wait(TELEMETRY_PERIOD_S):
            seq, uptime_ms = pr.next_seq(seq), uptime_ms + 20
            t = pr.TelemetryFrame(
                (500, 8190, 1200, 300),
                (0, 0, 0, 2),
                100.0,
                -100.0,
                50.0,
                2.0,
                pr.OutriggerState.DEPLOYED,
                pr.Fault.NONE,
                uptime_ms,
                0,
            )
            with suppress(OSError):
                conn.sendall(pr.encode(t, seq))

    def arrival_ns(self) -> dict[int, int]:
        """Command index -> when its frame's last byte arrived."""
        dec, out = pr.Decoder(), dict[int, int]()
        for t_ns, data in list(self.arrivals):
            for d in dec.feed(data):
                if isinstance(d.frame, pr.MotionFrame):
                    out.setdefault(index_of(d.frame), t_ns)
        return out


# --- publishing --------------------------------------------------------------------------


@dataclass
class Publishers:
    gateway: object  # services.common.bus.Publisher[MotionCommand]
    bare: zenoh.Publisher
    next_index: int = 0
    sent_ns: dict[int, int] = field(default_factory=dict)

    def send(self, path: str) -> int:
        i = self.next_index
        self.next_index += 1
        msg = command(i, time.time_ns())
        t_ns = time.time_ns()
        if path == "gateway":
            self.gateway.put(msg)  # type: ignore[attr-defined]
        else:  # the same serialisation work as Publisher.put, then the same zenoh put
            self.bare.put(msg.model_dump_json().encode(), attachment=i.to_bytes(4, "little"))
        self.sent_ns[i] = t_ns
        return i

    def block(self, path: str, rate_hz: float, count: int) -> list[int]:
        period_s, t_next = 1.0 / rate_hz, time.perf_counter()
        sent = []
        for _ in range(count):
            sent.append(self.send(path))
            t_next += period_s
            time.sleep(max(0.0, t_next - time.perf_counter()))
        time.sleep(0.05)  # let the last frames land
        return sent


# --- processes ---------------------------------------------------------------------------


@contextmanager
def child(args: list[str], env: dict[str, str], log: Path) -> Iterator[subprocess.Popen[str]]:
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, *args],
            env={**os.environ, **env},
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=out,
            text=True,
        )
    try:
        yield proc
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()


def wait_for_ok(status: object, timeout_s: float = 40.0) -> DeviceStatus:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = status.latest()  # type: ignore[attr-defined]
        if r is not None and r.msg.state == "ok":
            return r.msg  # type: ignore[no-any-return]
        time.sleep(0.05)
    r = status.latest()  # type: ignore[attr-defined]
    raise SystemExit(f"gateway never reported link state ok; last: {r.msg if r else None}")


def warm_up(pubs: Publishers, path: str, follower: Follower) -> None:
    """Publish until the follower has received this path's frames (routes established)."""
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        sent = pubs.block(path, 50.0, 10)
        if set(sent) & set(follower.arrival_ns()):
            return
    raise SystemExit(f"{path}: no command reached the follower")


# --- report ------------------------------------------------------------------------------


def pct(xs: list[float], q: int) -> float:
    return statistics.quantiles(xs, n=100, method="inclusive")[q - 1]


def latencies_us(pubs: Publishers, sent: list[int], arrived: dict[int, int]) -> list[float]:
    return [(arrived[i] - pubs.sent_ns[i]) / 1e3 for i in sent if i in arrived]


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds-50hz", type=float, default=12.0, help="per path, all blocks")
    ap.add_argument("--seconds-1khz", type=float, default=6.0, help="per path, all blocks")
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--poll-s", type=float, default=None, help="override gateway poll_s")
    ap.add_argument("--bare-child", nargs=4, metavar=("ENDPOINT", "KEY", "PORT", "COUNT"))
    args = ap.parse_args()
    if args.bare_child:
        endpoint, key, port, count = args.bare_child
        bare_child(endpoint, key, int(port), int(count))
        return
    plan = [(50.0, round(50 * args.seconds_50hz)), (1000.0, round(1000 * args.seconds_1khz))]
    total = sum(n for _, n in plan) + 10_000  # + warm-ups
    endpoint, robot = f"tcp/127.0.0.1:{free_tcp_port()}", f"bench{os.getpid()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), robot, "bench")
    gw_follower, bare_follower = Follower(telemetry=True), Follower(telemetry=False)
    gw_follower.start()
    bare_follower.start()
    bare_key = f"lfr/{robot}/bench/bare_command"
    env = {
        "LFR_ROBOT_ID": robot,
        "LFR_ZENOH__MODE": "peer",
        "LFR_ZENOH__CONNECT": f'["{endpoint}"]',
        "LFR_CONFIG_DIR": str(ROOT / "config"),
        "GATEWAY_PORT_URL": f"socket://127.0.0.1:{gw_follower.port}",
        "GATEWAY_LOG_LEVEL": "WARNING",
    }
    if args.poll_s is not None:
        env["GATEWAY_POLL_S"] = str(args.poll_s)
    logs = Path(tempfile.mkdtemp(prefix="bench_gateway_"))
    status = hub.subscribe(FOLLOWER_LINK)
    bare_args = [
        "-m",
        "bench.bench_gateway",
        "--bare-child",
        endpoint,
        bare_key,
        str(bare_follower.port),
        str(total),
    ]
    with (
        child(["-m", "services.gateway"], env, logs / "gateway.log"),
        child(bare_args, {}, logs / "bare.log") as bare,
    ):
        assert bare.stdout is not None
        bare.stdout.readline()  # "ready": the bare subscriber is declared
        first = wait_for_ok(status)
        pubs = Publishers(
            hub.publisher(MOTION_COMMAND),
            hub.session.declare_publisher(bare_key, encoding=zenoh.Encoding.APPLICATION_JSON),
        )
        warm_up(pubs, "gateway", gw_follower)
        warm_up(pubs, "bare", bare_follower)
        sent: dict[tuple[float, str], list[int]] = {}
        for rate_hz, n in plan:
            for _ in range(args.blocks):
                for path in ("gateway", "bare"):
                    done = pubs.block(path, rate_hz, n // args.blocks)
                    sent.setdefault((rate_hz, path), []).extend(done)
        time.sleep(0.3)
        last = status.latest()
        gw_follower.stop.set()
    hub.close()
    report(
        pubs,
        sent,
        gw_follower.arrival_ns(),
        bare_follower.arrival_ns(),
        args,
        first,
        last.msg if last else None,
    )


def report(
    pubs: Publishers,
    sent: dict[tuple[float, str], list[int]],
    gw: dict[int, int],
    bare: dict[int, int],
    args: argparse.Namespace,
    first: DeviceStatus,
    last: DeviceStatus | None,
) -> None:
    poll = args.poll_s if args.poll_s is not None else "default (config/gateway.yaml)"
    print(
        f"gateway added latency, publish -> bytes at the follower socket; load {loadavg()}; "
        f"gateway poll_s {poll}; blocks {args.blocks} interleaved"
    )
    for rate_hz in sorted({r for r, _ in sent}):
        lat = {
            p: latencies_us(pubs, sent[(rate_hz, p)], gw if p == "gateway" else bare)
            for p in ("gateway", "bare")
        }
        for p in ("gateway", "bare"):
            xs, n = lat[p], len(sent[(rate_hz, p)])
            print(
                f"{rate_hz:6.0f} Hz {p:8s}: p50 {pct(xs, 50):7.1f} us  p99 {pct(xs, 99):7.1f} us"
                f"  max {max(xs):8.1f} us  (received {len(xs)}/{n})"
            )
        d50 = pct(lat["gateway"], 50) - pct(lat["bare"], 50)
        d99 = pct(lat["gateway"], 99) - pct(lat["bare"], 99)
        verdict = "met" if d99 < TARGET_ADDED_P99_US else "NOT met"
        if pct(lat["bare"], 99) > STALL_US:  # the floor itself stalls: p99s measure the machine
            verdict = f"inconclusive, bare p99 > {STALL_US:.0f} us: machine stalls dominate"
        print(
            f"{rate_hz:6.0f} Hz added by gateway: p50 {d50:+7.1f} us  p99 {d99:+7.1f} us"
            f"  (target added p99 < {TARGET_ADDED_P99_US:.0f} us: {verdict})"
        )
    if last is not None:
        c, c0 = last.counters, first.counters
        keys = ("forwarded", "dropped_late", "dropped_reordered", "stops_sent", "write_errors")
        print(
            "gateway counters during the run: "
            + ", ".join(f"{k} {c.get(k, 0) - c0.get(k, 0)}" for k in keys)
        )


if __name__ == "__main__":
    main()
