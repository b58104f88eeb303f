"""End-to-end latency: a force sample from leader_sensor to the command bytes out of the gateway.

Every service runs in its own process on loopback (sim_leptrino at 1.2 kHz, leader_sensor,
vision, intention, motion, gateway); a child process of this one is the follower (a TCP
server speaking docs/protocol.md: READY, telemetry at 30 Hz, and a receive time stamp on
every MOTION frame), and this one subscribes to leader/force and motion/command, raw, decoding
them after the window. One clock (the host's) stamps all.

What "from a force sample to the command's bytes" means here. Motion does not react to a
force sample: it computes a command every 20 ms (50 Hz) from the newest force it holds, and
intention (5 Hz) only changes the behavior. So three figures, per MOTION frame written:

* ``path``: the latency the messages themselves add, force hop + command path:
  (subscriber receive − force stamp) for the newest force published before the motion tick,
  plus (bytes at the follower − command stamp). Two zenoh hops and one serial (TCP) hop —
  what the bare chain below measures with zero work per hop. The force stamp is leader_sensor's
  serial-read time, so decoding, zeroing and publishing are inside it.
* ``age``: bytes at the follower − stamp of the newest force published before the motion tick:
  how old the force a command was computed from is when its bytes leave; adds the 1.2 kHz
  sampling phase (0–0.83 ms) to ``path``.
* ``reaction``: for each force sample, bytes of the first command after it − its stamp: how
  long a force change takes to reach the wire. Dominated by the 50 Hz tick (0–20 ms).

The bare chain: three processes, source → relay → relay → TCP → this process, publishing a
payload of the same size at 1.2 kHz with raw zenoh (a FIFO subscriber and a put per sample,
no validation), measured in the same run.

``--sched-fifo PRIO`` runs the force's path (the simulated sensor, leader_sensor, motion and
the gateway, through their ``sched_fifo_priority`` setting), the measuring ends and the whole
bare chain under SCHED_FIFO, as on a control host; vision and intention stay best-effort.

    python -m bench.bench_e2e_latency [--seconds 20] [--omit vision] [--sensor-batch-ms 0.5]
        [--sched-fifo 10]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np
import zenoh

from schemas.topics import FORCE, MOTION_COMMAND
from services.common.bus import Bus, RawSample, zenoh_config
from services.common.runner import apply_sched_fifo
from services.common.settings import ZenohSettings
from services.gateway import protocol as pr
from services.registry import SERVICES, SimSetting
from services.sim_leptrino.service import BATCH_S
from tests.helpers import free_tcp_port
from tools.sim import stop_all

REPO = Path(__file__).resolve().parents[1]  # the children's cwd: bench is not installed
PIPELINE = (
    "services.sim_leptrino",
    "services.leader_sensor",
    "services.vision",
    "services.intention",
    "services.motion",
    "services.gateway",
)
# The variables raising the force's path (`lfr sim --sched-fifo` sets the same, from the
# registry): the sensor, leader_sensor, motion and the gateway; not vision or intention.
FIFO_ENV = tuple(
    spec.sim_env[SimSetting.SCHED_FIFO_PRIORITY]
    for spec in SERVICES
    if spec.package in PIPELINE and SimSetting.SCHED_FIFO_PRIORITY in spec.sim_env
)
PAYLOAD_BYTES = 330  # a ForceSample's JSON


class Follower:
    """TCP server on the gateway's port URL: READY, telemetry, MOTION frame arrival times."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.motion_ns: list[int] = []
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        self.server.settimeout(0.1)
        while not self.stop.is_set():
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._serve(conn)

    def _serve(self, conn: socket.socket) -> None:
        dec, seq, next_tm = pr.Decoder(), 0, time.monotonic()
        conn.settimeout(0.002)
        conn.sendall(b"\x00" + pr.encode(pr.ReadyFrame(), seq))
        while not self.stop.is_set():
            try:
                data = conn.recv(4096)
            except TimeoutError:
                data = None
            if data == b"":
                return
            t = time.time_ns()
            for d in dec.feed(data) if data else ():
                if isinstance(d.frame, pr.MotionFrame):
                    self.motion_ns.append(t)
            if time.monotonic() >= next_tm:  # 30 Hz telemetry keeps the link up
                next_tm += 1 / 30
                seq = pr.next_seq(seq)
                tm = pr.TelemetryFrame(
                    (2000, 2000, 2000, 2000),
                    (0, 0, 0, 0),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    pr.OutriggerState.RETRACTED,
                    pr.Fault(0),
                    int(time.monotonic() * 1000) % 2**32,
                    0,
                )
                conn.sendall(pr.encode(tm, seq))


def pipeline_env(
    endpoint: str, robot_id: str, follower_port: int, sensor_batch_s: float
) -> dict[str, str]:
    leptrino, control = free_tcp_port(), free_tcp_port()
    env = dict(os.environ)
    env.update(
        LFR_ROBOT_ID=robot_id,
        LFR_ZENOH__MODE="peer",
        LFR_LOG_LEVEL="WARNING",
        LFR_ZENOH__CONNECT=f'["{endpoint}"]',
        SIM_LEPTRINO_PORT=str(leptrino),
        SIM_LEPTRINO_CONTROL_PORT=str(control),
        SIM_LEPTRINO_BATCH_S=str(sensor_batch_s),
        LEADER_SENSOR_PORT=f"socket://127.0.0.1:{leptrino}",
        VISION_SOURCE="sim:",
        GATEWAY_PORT_URL=f"socket://127.0.0.1:{follower_port}",
    )
    return env


def spawn(args: list[str], env: dict[str, str], normal: bool = False) -> subprocess.Popen[bytes]:
    """``python args``, in this process's scheduling class or, if ``normal``, the normal one
    (a child inherits SCHED_FIFO)."""
    raised = os.sched_getscheduler(0) != os.SCHED_OTHER
    chrt = ["chrt", "--other", "0"] if normal and raised else []
    proc = subprocess.Popen([*chrt, sys.executable, *args], env=env, cwd=REPO)
    time.sleep(0.3)
    return proc


def follower_process(conn: Connection) -> None:
    """A Follower in a process of its own: its port, then its MOTION arrival times on request.

    Its own process, so the arrival stamps wait for no lock of this one (the bench's
    subscribers would hold this process's GIL while they collect).
    """
    follower = Follower()
    conn.send(follower.port)
    conn.recv()  # clear: the warm-up is over
    follower.motion_ns.clear()
    conn.recv()  # collect
    follower.stop.set()
    conn.send(list(follower.motion_ns))


def _headers(samples: list[RawSample]) -> tuple[np.ndarray, np.ndarray]:
    """(header stamps, receive times) of raw samples, parsed after the window."""
    stamps = [json.loads(s.payload)["header"]["stamp_ns"] for s in samples]
    return np.array(stamps, dtype=np.int64), np.array([s.recv_ns for s in samples], np.int64)


def run_pipeline(
    seconds: float,
    warmup_s: float,
    omit: tuple[str, ...] = (),
    sensor_batch_s: float = BATCH_S,
    fifo_priority: int = 0,
) -> dict[str, np.ndarray]:
    endpoint, robot_id = f"tcp/127.0.0.1:{free_tcp_port()}", "lat" + uuid.uuid4().hex[:6]
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), robot_id, "bench")
    spawned = multiprocessing.get_context("spawn")  # no fork of a process running zenoh
    ours, theirs = spawned.Pipe()
    follower = spawned.Process(target=follower_process, args=(theirs,), daemon=True)
    follower.start()
    env = pipeline_env(endpoint, robot_id, ours.recv(), sensor_batch_s)
    # The path's services raise themselves (their sched_fifo_priority setting); the rest
    # run under the normal scheduler whatever this process runs under.
    env |= dict.fromkeys(FIFO_ENV, str(fifo_priority))
    children = [
        spawn(["-m", m], env, normal=True)
        for m in PIPELINE
        if m.removeprefix("services.") not in omit
    ]
    # Raw, and decoded only after the window: the receive times are taken in the zenoh
    # callback, which waits for this process's GIL while anything here holds it.
    forces = hub.subscribe_raw(hub.key(FORCE), capacity=1_000_000)
    commands = hub.subscribe_raw(hub.key(MOTION_COMMAND), capacity=100_000)
    f_seen: list[RawSample] = []
    c_seen: list[RawSample] = []
    try:
        time.sleep(warmup_s)
        forces.poll(), commands.poll()
        ours.send("clear")
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(0.05)
            f_seen += forces.poll()
            c_seen += commands.poll()
        ours.send("collect")
        written = ours.recv()
    finally:
        follower.join(5.0)
        stop_all(children)
        hub.close()
    (f_stamp, f_recv), (c_stamp, c_recv) = _headers(f_seen), _headers(c_seen)
    return figures(f_stamp, f_recv, c_stamp, np.array(written, dtype=np.int64), c_recv)


def figures(
    f_stamp: np.ndarray,
    f_recv: np.ndarray,
    c_stamp: np.ndarray,
    written: np.ndarray,
    c_recv: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    if len(f_stamp) < 100 or len(c_stamp) < 10 or len(written) < 10:
        raise SystemExit(
            f"too little traffic: {len(f_stamp)} forces, {len(c_stamp)} "
            f"commands, {len(written)} frames"
        )
    # the command each frame carries: the newest stamped before the bytes arrived
    ci = np.searchsorted(c_stamp, written, side="right") - 1
    ok = ci >= 0
    cmd, wr = c_stamp[ci[ok]], written[ok]
    split = {}
    if c_recv is not None:  # the command path in two: motion -> bus, then the gateway's part
        split = {"command to bus": (c_recv - c_stamp) / 1e6}
    fi = np.searchsorted(f_stamp, cmd, side="right") - 1  # newest force before the tick
    ok2 = fi >= 0
    cmd, wr, fi = cmd[ok2], wr[ok2], fi[ok2]
    hop = f_recv[fi] - f_stamp[fi]
    path = hop + (wr - cmd)
    age = wr - f_stamp[fi]
    # reaction: each force's first command written after its stamp (via command stamps)
    wi = np.searchsorted(cmd, f_stamp, side="left")
    keep = wi < len(cmd)
    reaction = wr[wi[keep]] - f_stamp[keep]
    return {
        "path": path / 1e6,
        "age": age / 1e6,
        "reaction": reaction / 1e6,
        "force hop": hop / 1e6,
        "command path": (wr - cmd) / 1e6,
        **split,
    }


# --------------------------------------------------------------------------- the bare chain


def _session(endpoint: str, listen: bool = False) -> zenoh.Session:
    settings = ZenohSettings(
        mode="peer",
        connect=() if listen else (endpoint,),
        listen=(endpoint,) if listen else ("tcp/127.0.0.1:0",),
    )
    return zenoh.open(zenoh_config(settings))


def role_source(endpoint: str, key: str, seconds: float) -> None:
    session = _session(endpoint)
    pub = session.declare_publisher(key)
    pad = b"x" * (PAYLOAD_BYTES - 20)
    period_ns, next_ns = 1_000_000_000 // 1200, time.monotonic_ns()
    end_ns = next_ns + int(seconds * 1e9)
    while next_ns < end_ns:
        pub.put(b"%019d " % time.time_ns() + pad)
        next_ns += period_ns
        time.sleep(max(0.0, (next_ns - time.monotonic_ns()) / 1e9))
    session.close()


def role_relay(endpoint: str, key_in: str, key_out: str) -> None:
    session = _session(endpoint)
    pub = session.declare_publisher(key_out, express=True)
    with session.declare_subscriber(key_in) as sub:
        for sample in sub:
            pub.put(sample.payload.to_bytes())


def role_writer(endpoint: str, key_in: str, port: int) -> None:
    session = _session(endpoint)
    conn = socket.create_connection(("127.0.0.1", port))
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    with session.declare_subscriber(key_in) as sub:
        for sample in sub:
            conn.sendall(sample.payload.to_bytes()[:20])  # a frame's worth, like the gateway


def run_bare(seconds: float, warmup_s: float) -> np.ndarray:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = _session(endpoint, listen=True)
    server = socket.create_server(("127.0.0.1", 0))
    port, prefix = server.getsockname()[1], "bare" + uuid.uuid4().hex[:6]
    me = ["-m", "bench.bench_e2e_latency", "--role"]
    env = dict(os.environ)
    children = [
        spawn([*me, "writer", endpoint, f"{prefix}/b", str(port)], env),
        spawn([*me, "relay", endpoint, f"{prefix}/a", f"{prefix}/b"], env),
    ]
    conn, _ = server.accept()
    source = [*me, "source", endpoint, f"{prefix}/a", str(seconds + warmup_s)]
    children.append(spawn(source, env))
    latencies, buf, start_s = [], b"", time.monotonic()
    conn.settimeout(2.0)
    try:
        while True:
            try:
                data = conn.recv(65536)
            except TimeoutError:
                break
            t, buf = time.time_ns(), buf + data
            while len(buf) >= 20:
                stamp, buf = int(buf[:19]), buf[20:]
                if time.monotonic() - start_s > warmup_s:
                    latencies.append(t - stamp)
    finally:
        stop_all(children)
        hub.close()
    return np.array(latencies) / 1e6


def _row(name: str, ms: np.ndarray) -> str:
    p50, p99, mx = np.percentile(ms, [50, 99, 100])
    return f"{name:<34}{len(ms):>8}{p50:>9.3f}{p99:>9.3f}{mx:>9.3f}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--role":
        role, rest = argv[1], argv[2:]
        if role == "source":
            role_source(rest[0], rest[1], float(rest[2]))
        elif role == "relay":
            role_relay(rest[0], rest[1], rest[2])
        else:
            role_writer(rest[0], rest[1], int(rest[2]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--warmup", type=float, default=6.0)
    parser.add_argument(
        "--omit",
        action="append",
        default=[],
        choices=["vision"],
        help="leave a service out, to see what its CPU costs the path (without vision the"
        " estimate goes stale and motion's emergency-stop commands take the same path)",
    )
    parser.add_argument(
        "--sensor-batch-ms",
        type=float,
        default=BATCH_S * 1e3,
        help="how often the simulated sensor writes the frames due [ms] (its default: in"
        " batches as over USB, stamped back to their sampling times; 0.5: about one per write)",
    )
    parser.add_argument(
        "--sched-fifo",
        type=int,
        default=0,
        metavar="PRIO",
        help="run the simulated sensor, leader_sensor, motion and gateway (their"
        " sched_fifo_priority), the measuring ends (this process and the follower) and every"
        " process of the bare chain under SCHED_FIFO at this priority (needs CAP_SYS_NICE);"
        " vision and intention stay normal",
    )
    args = parser.parse_args(argv)
    apply_sched_fifo(args.sched_fifo)  # before any thread starts: every later one inherits it
    bare = run_bare(args.seconds, 2.0)
    ours = run_pipeline(
        args.seconds, args.warmup, tuple(args.omit), args.sensor_batch_ms / 1e3, args.sched_fifo
    )
    print(f"{'figure [ms]':<34}{'n':>8}{'p50':>9}{'p99':>9}{'max':>9}")
    print(_row("bare chain (2 zenoh + 1 TCP hop)", bare))
    for name, ms in ours.items():
        print(_row(f"pipeline {name}", ms))
    ratio_p50 = np.percentile(ours["path"], 50) / np.percentile(bare, 50)
    ratio_p99 = np.percentile(ours["path"], 99) / np.percentile(bare, 99)
    print(
        f"path / bare chain: p50 {ratio_p50:.2f}x, p99 {ratio_p99:.2f}x "
        f"(targets: p99 < 2 ms, <= 1.5x)"
    )
    print(
        json.dumps(
            {
                "bare_p99_ms": float(np.percentile(bare, 99)),
                "path_p99_ms": float(np.percentile(ours["path"], 99)),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
