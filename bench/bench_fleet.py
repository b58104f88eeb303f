"""Fleet scaling: how the bus, the router and the recorder grow with the number of robots.

For each fleet size N this starts, as native processes on loopback: the project's Zenoh
router (``python -m services.router`` with config/zenoh/router.json5 and a free port), N
synthetic robots (this script with ``--role robot``: a Zenoh client publishing every key of
one robot with the project's ``Bus`` and ``Publisher``, real schema messages at the sim's
full rates, each key paced on the monotonic clock without drift) and one recorder per robot
(``python -m services.recorder``, or only robot 0's with ``--recorder one``). A probe in this
process, a client of the first router, subscribes raw to ``lfr/*/**``.

Measured over the window (after a warm-up): per key, summed over the robots, the messages per
second the probe received, the messages lost (gaps in each robot's header sequence, as
bench/soak.py counts them) and, for motion/command and leader/force, the latency receive time
− header stamp (p50/p99; one host clock, so the robot's put, the router hop and the probe's
callback are inside it); the CPU each process used (utime + stime from /proc/<pid>/stat) as %
of one core. After the window: each recorder's own tally (over its whole life, not the
window), from the line it logs at exit, and the size of its files.

Not measured: what the router forwards is not counted in the router (zenoh-python exposes no
such counter); "deliveries/s" is computed as the probe's rate times the subscribers of each
robot (the probe and its recorder). No service of the pipeline runs (no estimation, no
motion, no gateway), the robots' messages carry constant values, the robots share the host
with everything else (on a real fleet each robot has its own), and loss between a robot and
its recorder is only visible in the recorder's tally.

With ``--layout two-routers`` a second router connects to the first (router-to-router
routing, built from the project's router config with a connect endpoint added, see
:func:`second_router_config`); robots alternate between the two, the probe and the recorders
are clients of the first, so half the robots' traffic crosses the router-to-router link.

``--layout two-routers-compose`` is the same mesh with the two routers as containers:
bench/fleet-routers.compose.yaml, brought up through scripts/compose.sh under a project
name of its own per fleet size and always taken down (``down -v``), Ctrl-C included. Both run
the project's image (``LFR_IMAGE``, else lfr:dev, built first with scripts/build-image.sh as
bench/bench_compose_rates.py does) with config/zenoh/router.json5; the second's config (as
above) connects to ``tcp/router0:7447``, the first's compose service name, over the
project's network. Robots, recorders and probe stay native and connect to the containers'
bridge addresses (as a client on another machine would reach a published port, through NAT;
from this host's loopback a published port would add Docker's userland proxy, a process
that used 25-40 % of a core at 2-4 robots). Robots start once a client of each router sees
both routers' liveliness tokens (both listen, and the router-to-router link routes). Router
CPU is read from each container's cgroup (bench_compose_rates.cpu_ns).

    .venv/bin/python -m bench.bench_fleet [--robots 1,2,4,8] [--seconds 10]
        [--layout one-router|two-routers|two-routers-compose] [--recorder all|one]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import zenoh

from bench import bench_compose_rates as rates
from bench import bench_hops as hops
from bench.soak import KeyCount
from schemas.messages import ForceSample, Header, Message, MotionCommand, RangeReadings
from schemas.topics import (
    ESTIMATE,
    FOLLOWER_STATE,
    FORCE,
    MOTION_COMMAND,
    OBSTACLE,
    RANGES,
    STEP_LENGTH,
    Topic,
)
from services.common.bus import Bus, BusError, Publisher, RawInbox, RawSample
from services.common.settings import ZenohSettings
from tests import messages as msgs
from tests.helpers import free_tcp_port
from tools.sim import stop_all

REPO = Path(__file__).resolve().parent.parent
ROUTER_CONFIG = REPO / "config" / "zenoh" / "router.json5"
ROUTERS_COMPOSE = REPO / "bench" / "fleet-routers.compose.yaml"
LAYOUTS = ("one-router", "two-routers", "two-routers-compose")
SOURCE = "bench_fleet"  # the header source of every robot's messages
LATENCY_KEYS = (MOTION_COMMAND.suffix, FORCE.suffix)
CLK_TCK = os.sysconf("SC_CLK_TCK")
READY_TIMEOUT_S = 60.0  # for every robot to be heard and every recorder to be alive
STOP_GRACE_S = 5.0
_TALLY = re.compile(
    r"recorded (\d+) messages in (\d+) files \(received (\d+), dropped (\d+), without header (\d+)"
)

# --------------------------------------------------------------------------- one robot


def force(h: Header) -> ForceSample:
    """A push with every axis non-zero, so the payload is as long as a real one."""
    return msgs.force_sample(h, fx_n=6.0, fy_n=8.0, fz_n=0.1, mx_nm=0.01, my_nm=-0.02)


def ranges(h: Header) -> RangeReadings:
    """A wall 1.6 m ahead, as :func:`bench.bench_hops.obstacles` has it."""
    sensors = tuple(
        msgs.range_reading(p, 1.6 if p == "front" else None)
        for p in ("front", "back", "left", "right")
    )
    return msgs.range_readings(h, sensors=sensors)


def command(h: Header) -> MotionCommand:
    return msgs.motion_command(
        h,
        left_wheel_mps=0.2,
        right_wheel_mps=0.25,
        outrigger="retract",
        deadline_in_ns=100_000_000,
        estimate_seq=h.seq // 10,
    )


Build = Callable[[Header], Message]
# Each key of one robot: its topic, its message, its rate [Hz] (the sim profile's).
STREAMS: tuple[tuple[Topic[Any], Build, float], ...] = (
    (FORCE, force, 1200.0),
    (STEP_LENGTH, msgs.step_length, 30.0),
    (RANGES, ranges, 30.0),
    (OBSTACLE, hops.obstacles, 30.0),
    (FOLLOWER_STATE, hops.follower, 30.0),
    (MOTION_COMMAND, command, 50.0),
    (ESTIMATE, hops.estimate, 5.0),
)
RATES: dict[str, float] = {topic.suffix: rate for topic, _, rate in STREAMS}


@dataclass
class Stream:
    """One key's publisher, paced on an absolute schedule: the k-th message is due at
    ``start_ns + k / rate``, so late sends are caught up and the rate never drifts."""

    publisher: Publisher[Any]
    build: Build
    rate_hz: float
    start_ns: int
    sent: int = 0

    @property
    def due_ns(self) -> int:
        return self.start_ns + round(self.sent * 1e9 / self.rate_hz)

    def publish_due(self, now_ns: int) -> None:
        while self.due_ns <= now_ns:
            self.publisher.put(self.build(self.publisher.header()))
            self.sent += 1


def _stop_on_signals() -> threading.Event:
    stop = threading.Event()

    def handler(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)
    return stop


def run_robot(endpoint: str, robot_id: str) -> None:
    """Publish every key of ``robot_id`` at its rate until SIGINT/SIGTERM."""
    stop = _stop_on_signals()
    bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), robot_id, SOURCE)
    try:
        start_ns = time.monotonic_ns()
        streams = [Stream(bus.publisher(t), b, r, start_ns) for t, b, r in STREAMS]
        while not stop.is_set():
            now = time.monotonic_ns()
            for stream in streams:
                stream.publish_due(now)
            wait_ns = min(s.due_ns for s in streams) - time.monotonic_ns()
            if wait_ns > 0:
                time.sleep(wait_ns / 1e9)
    finally:
        bus.close()


# --------------------------------------------------------------------------- processes


@dataclass
class Child:
    """A started process: its role (router, robot, recorder), its name, its stderr file."""

    role: str
    name: str
    proc: subprocess.Popen[bytes]
    log: Path


def spawn(role: str, name: str, args: list[str], env: dict[str, str], logs: Path) -> Child:
    log = logs / f"{name}.log"
    with log.open("wb") as stderr:
        proc = subprocess.Popen(
            [sys.executable, *args], env=env, cwd=REPO, stderr=stderr, stdout=stderr
        )
    return Child(role, name, proc, log)


def wait_for_port(endpoint: str, timeout_s: float = 30.0) -> None:
    """Until ``tcp/host:port`` accepts a connection; SystemExit after ``timeout_s``."""
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, int(port)), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise SystemExit(f"bench_fleet: no router listening on {endpoint}")


def second_router_config(first: str, directory: Path) -> Path:
    """The project's router config with ``connect`` to the ``first`` router, as a JSON file.

    The router service has no connect setting of its own but takes any zenoh config file
    (ROUTER_CONFIG_FILE); its listen override still applies on top.
    """
    config = zenoh.Config.from_file(str(ROUTER_CONFIG))
    config.insert_json5("connect/endpoints", json.dumps([first]))
    path = directory / "router1.json5"
    path.write_text(str(config))  # zenoh.Config prints as its whole JSON
    return path


def start_routers(layout: str, tmp: Path) -> tuple[list[str], list[Child]]:
    """One router, or two with the second connected to the first: (endpoints, children)."""
    endpoints: list[str] = []
    routers: list[Child] = []
    for k in range(2 if layout == "two-routers" else 1):
        endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        config = ROUTER_CONFIG if k == 0 else second_router_config(endpoints[0], tmp)
        env = dict(os.environ) | {
            "ROUTER_LISTEN": endpoint,
            "ROUTER_CONFIG_FILE": str(config),
            "ROUTER_ROBOT_ID": f"fleetrouter{k}",
        }
        routers.append(spawn("router", f"router{k}", ["-m", "services.router"], env, tmp))
        wait_for_port(endpoint)
        endpoints.append(endpoint)
    return endpoints, routers


def sees_routers(endpoint: str, tokens: set[str]) -> bool:
    """Whether a client of ``endpoint`` can open and sees every liveliness token in ``tokens``."""
    try:
        bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), "probe", "probe")
    except BusError:
        return False
    try:
        return tokens <= alive(bus.session, "lfr/*/alive/router")
    finally:
        bus.close()


def bridge_endpoint(container_id: str) -> str:
    """``tcp/<address>:7447`` of a container on its compose network, as the host reaches it."""
    fmt = "{{range .NetworkSettings.Networks}}{{.IPAddress}} {{end}}"
    inspect = ["docker", "inspect", "-f", fmt, container_id]
    address = subprocess.run(inspect, capture_output=True, text=True, check=True).stdout.split()
    return f"tcp/{address[0]}:7447"


@contextlib.contextmanager
def compose_routers(tmp: Path) -> Iterator[tuple[list[str], dict[str, str]]]:
    """The two routers of ROUTERS_COMPOSE, up and routing: (endpoints, name -> container id).

    The endpoints are the containers' bridge addresses: a client on another machine reaches a
    published port through the kernel's NAT, while one on this host's loopback would go
    through Docker's userland proxy, a process of its own. ``down -v`` on the way out.
    """
    config = second_router_config("tcp/router0:7447", tmp)
    config.chmod(0o644)  # read by the container's user (uid 10001)
    project = "lfrfleet" + uuid.uuid4().hex[:6]
    env = dict(os.environ, COMPOSE_FILE=str(ROUTERS_COMPOSE), FLEET_ROUTER1_CONFIG=str(config))
    try:
        up = rates.compose(project, env, "up", "-d")
        if up.returncode != 0:
            raise SystemExit(f"bench_fleet: compose up failed:\n{up.stderr}")
        containers = rates.container_ids(project, env)
        endpoints = [bridge_endpoint(containers[f"router{k}"]) for k in range(2)]
        tokens = {f"lfr/fleetrouter{k}/alive/router" for k in range(2)}
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not all(sees_routers(e, tokens) for e in endpoints):
            if time.monotonic() > deadline:
                raise SystemExit(f"bench_fleet: routers not routing after {READY_TIMEOUT_S} s")
            time.sleep(0.5)
        yield endpoints, containers
    finally:
        rates.compose(project, env, "down", "-v", "--remove-orphans")


def client_env(endpoint: str, robot_id: str) -> dict[str, str]:
    return dict(os.environ) | {
        "LFR_ROBOT_ID": robot_id,
        "LFR_ZENOH__MODE": "client",
        "LFR_ZENOH__CONNECT": json.dumps([endpoint]),
        "LFR_LOG_LEVEL": "INFO",  # the recorder's tally is an INFO line
    }


def start_recorders(robot_ids: Sequence[str], endpoint: str, tmp: Path) -> list[Child]:
    children = []
    for robot_id in robot_ids:
        env = client_env(endpoint, robot_id) | {
            "RECORDER_SINK__DIRECTORY": str(tmp / f"rec_{robot_id}"),
            "RECORDER_SINK__LABEL": robot_id,
        }
        args = ["-m", "services.recorder"]
        children.append(spawn("recorder", f"recorder_{robot_id}", args, env, tmp))
    return children


def start_robots(robot_ids: Sequence[str], endpoints: Sequence[str], tmp: Path) -> list[Child]:
    children = []
    for k, robot_id in enumerate(robot_ids):
        endpoint = endpoints[k % len(endpoints)]
        args = ["-m", "bench.bench_fleet", "--role", "robot", endpoint, robot_id]
        children.append(spawn("robot", robot_id, args, client_env(endpoint, robot_id), tmp))
    return children


def stop_group(children: Sequence[Child]) -> None:
    """SIGINT, then stop_all (SIGTERM, then SIGKILL) for any still running after a grace."""
    for child in children:
        if child.proc.poll() is None:
            child.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_GRACE_S
    for child in children:
        with contextlib.suppress(subprocess.TimeoutExpired):
            child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
    stop_all([c.proc for c in children], grace_s=2.0)


# --------------------------------------------------------------------------- measuring


def cpu_ticks(pid: int) -> int:
    """utime + stime of a process, every thread, in clock ticks (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # fields 14 and 15 of proc(5)


def cpu_snapshot(pids: dict[str, int]) -> dict[str, int]:
    return {name: cpu_ticks(pid) for name, pid in pids.items()}


def alive(session: zenoh.Session, key_expr: str) -> set[str]:
    """Keys of the liveliness tokens matching ``key_expr`` right now."""
    replies = session.liveliness().get(key_expr, timeout=2.0)
    return {str(r.ok.key_expr) for r in replies if r.ok is not None}


def robots_heard(samples: Sequence[RawSample]) -> set[tuple[str, str]]:
    return {(s.key.split("/")[1], s.key.split("/", 2)[2]) for s in samples}


def wait_ready(
    probe: Bus, inbox: RawInbox, robot_ids: Sequence[str], recorded: Sequence[str]
) -> list[str]:
    """Until every key of every robot reached the probe and every recorder is alive;
    what is still missing after READY_TIMEOUT_S (empty when all is there)."""
    want = {(r, t.suffix) for r in robot_ids for t, _, _ in STREAMS}
    heard: set[tuple[str, str]] = set()
    deadline = time.monotonic() + READY_TIMEOUT_S
    while True:
        time.sleep(0.5)
        heard |= robots_heard(inbox.poll())
        tokens = alive(probe.session, "lfr/*/alive/recorder")
        missing = [f"recorder {r}" for r in recorded if f"lfr/{r}/alive/recorder" not in tokens]
        missing += [f"{r} {k}" for r, k in sorted(want - heard)]
        if not missing or time.monotonic() > deadline:
            return missing


@dataclass
class KeyFigures:
    """One key over the window: sequence counts and latencies [ms], per robot."""

    counts: dict[str, KeyCount] = field(default_factory=dict)
    latency_by_robot: dict[str, list[float]] = field(default_factory=dict)

    @property
    def latency_ms(self) -> list[float]:
        return [ms for robot in self.latency_by_robot.values() for ms in robot]


def tally(samples: Sequence[RawSample]) -> dict[str, KeyFigures]:
    """Per key suffix: sequence counts per robot and latency, from headers parsed now."""
    figures: dict[str, KeyFigures] = {t.suffix: KeyFigures() for t, _, _ in STREAMS}
    for sample in samples:
        _, robot, suffix = sample.key.split("/", 2)
        header = json.loads(sample.payload)["header"]
        key = figures.setdefault(suffix, KeyFigures())
        key.counts.setdefault(robot, KeyCount()).add(header["source"], header["seq"])
        if suffix in LATENCY_KEYS:
            ms = (sample.recv_ns - header["stamp_ns"]) / 1e6
            key.latency_by_robot.setdefault(robot, []).append(ms)
    return figures


@dataclass
class Recording:
    """A recorder's account after it stopped: its exit tally and its MCAP files."""

    robot_id: str
    tally: str
    messages: int | None
    dropped: int | None
    files: int
    size_bytes: int


def recording(child: Child, directory: Path) -> Recording:
    """Read before the temporary directory goes: the tally in its log, its files."""
    found = _TALLY.search(child.log.read_text(errors="replace"))
    files = sorted(directory.glob("*.mcap")) if directory.is_dir() else []
    size = sum(f.stat().st_size for f in files)
    robot_id = child.name.removeprefix("recorder_")
    if found is None:
        return Recording(robot_id, "no tally in its log", None, None, len(files), size)
    messages, dropped = int(found.group(1)), int(found.group(4))
    return Recording(robot_id, found.group(0) + ")", messages, dropped, len(files), size)


# --------------------------------------------------------------------------- one fleet size


@dataclass
class Run:
    """What one fleet size measured."""

    n: int
    routers: int
    seconds: float
    cpu: dict[str, float]  # % of one core, by child name (and "probe")
    roles: dict[str, str]  # child name -> role
    figures: dict[str, KeyFigures]
    recordings: list[Recording]
    recorded: list[str]
    missing: list[str]
    exited: list[str]


def container_cpu_ns(containers: dict[str, str]) -> dict[str, int | None]:
    return {name: rates.cpu_ns(cid) for name, cid in containers.items()}


def measure_window(
    probe_inbox: RawInbox, pids: dict[str, int], containers: dict[str, str], seconds: float
) -> tuple[list[RawSample], dict[str, float], float]:
    """Raw samples, CPU % of one core per process and container (NaN when its cgroup is not
    found), and the window's length [s]."""
    probe_inbox.poll()  # the warm-up's samples
    cpu0, ct0, t0 = cpu_snapshot(pids), container_cpu_ns(containers), time.monotonic()
    samples: list[RawSample] = []
    while time.monotonic() - t0 < seconds:
        time.sleep(0.05)
        samples += probe_inbox.poll()
    cpu1, ct1, elapsed = cpu_snapshot(pids), container_cpu_ns(containers), time.monotonic() - t0
    samples += probe_inbox.poll()
    cpu = {n: 100.0 * (cpu1[n] - cpu0[n]) / CLK_TCK / elapsed for n in pids}
    for name in containers:
        a, b = ct0[name], ct1[name]
        cpu[name] = float("nan") if a is None or b is None else (b - a) / 1e7 / elapsed
    return samples, cpu, elapsed


def run_fleet(n: int, seconds: float, warmup_s: float, layout: str, recorder: str) -> Run:
    robot_ids = [f"fleet{k}" for k in range(n)]
    recorded = robot_ids if recorder == "all" else robot_ids[:1]
    with (
        tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp_name,
        contextlib.ExitStack() as stack,
    ):
        tmp = Path(tmp_name)
        routers: list[Child] = []
        containers: dict[str, str] = {}
        if layout == "two-routers-compose":
            endpoints, containers = stack.enter_context(compose_routers(tmp))
        else:
            endpoints, routers = start_routers(layout, tmp)
        recorders = start_recorders(recorded, endpoints[0], tmp)
        robots = start_robots(robot_ids, endpoints, tmp)
        children = [*routers, *robots, *recorders]
        probe = Bus.open(ZenohSettings(mode="client", connect=(endpoints[0],)), "probe", "probe")
        try:
            inbox = probe.subscribe_raw("lfr/*/**", capacity=2_000_000)
            missing = wait_ready(probe, inbox, robot_ids, recorded)
            time.sleep(warmup_s)
            pids = {c.name: c.proc.pid for c in children} | {"probe": os.getpid()}
            samples, cpu, elapsed = measure_window(inbox, pids, containers, seconds)
            exited = [c.name for c in children if c.proc.poll() is not None]
        finally:
            stop_group(robots)
            stop_group(recorders)
            probe.close()
            stop_group(routers)
        recordings = [recording(c, tmp / f"rec_{c.name[len('recorder_') :]}") for c in recorders]
    roles = {c.name: c.role for c in children} | dict.fromkeys(containers, "router")
    figures = tally(samples)
    return Run(
        n, len(endpoints), elapsed, cpu, roles, figures, recordings, recorded, missing, exited
    )


# --------------------------------------------------------------------------- the report


def _mean_max(values: Sequence[float]) -> str:
    if not values:
        return "-"
    return f"{np.mean(values):6.1f} / {max(values):6.1f}"


def _percentiles(ms: Sequence[float]) -> tuple[str, str]:
    if not ms:
        return "-", "-"
    p50, p99 = np.percentile(np.array(ms), [50, 99])
    return f"{p50:.2f}", f"{p99:.2f}"


def received_per_s(run: Run) -> float:
    return sum(c.received for f in run.figures.values() for c in f.counts.values()) / run.seconds


def deliveries_per_s(run: Run) -> float:
    """Computed: each robot's messages go to the probe and, if recorded, to its recorder."""
    per_robot: dict[str, int] = {}
    for figures in run.figures.values():
        for robot, count in figures.counts.items():
            per_robot[robot] = per_robot.get(robot, 0) + count.received
    total = sum(c * (2 if r in run.recorded else 1) for r, c in per_robot.items())
    return total / run.seconds


def cpu_of(run: Run, role: str) -> list[float]:
    return [pct for name, pct in run.cpu.items() if run.roles.get(name) == role]


def print_cpu(run: Run) -> None:
    print(f"{'component':<28}{'CPU % of one core':>22}")
    for name, pct in run.cpu.items():
        if run.roles.get(name) == "router":
            print(f"{name:<28}{pct:>22.1f}")
    print(f"{'robots (mean / max)':<28}{_mean_max(cpu_of(run, 'robot')):>22}")
    recorders = f"recorders x{len(run.recorded)} (mean / max)"
    print(f"{recorders:<28}{_mean_max(cpu_of(run, 'recorder')):>22}")
    print(f"{'probe (this process)':<28}{run.cpu['probe']:>22.1f}")


def print_keys(run: Run) -> None:
    head = f"{'key':<22}{'expected/s':>11}{'received/s':>11}{'lost':>7}{'reordered':>10}"
    print(f"\n{head}{'p50 ms':>9}{'p99 ms':>9}")
    for suffix, figures in run.figures.items():
        received = sum(c.received for c in figures.counts.values())
        lost = sum(c.lost for c in figures.counts.values())
        reordered = sum(c.out_of_order for c in figures.counts.values())
        p50, p99 = _percentiles(figures.latency_ms)
        expected = RATES.get(suffix, 0.0) * run.n
        print(
            f"{suffix:<22}{expected:>11.1f}{received / run.seconds:>11.1f}{lost:>7}"
            f"{reordered:>10}{p50:>9}{p99:>9}"
        )


def print_robots(run: Run) -> None:
    """Per robot: which router it is a client of, its rate, its loss, its latencies."""
    print(f"\n{'robot':<10}{'router':>7}{'msg/s':>9}{'lost':>7}{'cmd p99':>9}{'force p99':>11}")
    for k in range(run.n):
        robot = f"fleet{k}"
        counts = [f.counts[robot] for f in run.figures.values() if robot in f.counts]
        cmd = run.figures[MOTION_COMMAND.suffix].latency_by_robot.get(robot, [])
        frc = run.figures[FORCE.suffix].latency_by_robot.get(robot, [])
        print(
            f"{robot:<10}{k % run.routers:>7}{sum(c.received for c in counts) / run.seconds:>9.1f}"
            f"{sum(c.lost for c in counts):>7}{_percentiles(cmd)[1]:>9}{_percentiles(frc)[1]:>11}"
        )


def print_recordings(run: Run) -> None:
    for rec in run.recordings:
        size_mb = rec.size_bytes / 1e6
        print(f"recorder {rec.robot_id}: {rec.files} MCAP file(s), {size_mb:.2f} MB; {rec.tally}")


def summary(run: Run) -> str:
    lost = sum(c.lost for f in run.figures.values() for c in f.counts.values())
    routers = " + ".join(f"{p:.1f}" for p in cpu_of(run, "router"))
    robots, recorders = cpu_of(run, "robot"), cpu_of(run, "recorder")
    _, cmd_p99 = _percentiles(run.figures[MOTION_COMMAND.suffix].latency_ms)
    _, force_p99 = _percentiles(run.figures[FORCE.suffix].latency_ms)
    rec_dropped = sum(r.dropped or 0 for r in run.recordings)
    return (
        f"summary N={run.n}: {received_per_s(run):.0f} msg/s in, router CPU {routers} %, "
        f"robot CPU mean {np.mean(robots):.1f} %, "
        f"recorder CPU mean {np.mean(recorders) if recorders else 0.0:.1f} %, "
        f"probe {run.cpu['probe']:.1f} %, lost {lost}, recorder dropped {rec_dropped}, "
        f"p99 command {cmd_p99} ms, force {force_p99} ms"
    )


def report(run: Run, layout: str, recorder: str) -> None:
    print(
        f"\n=== N={run.n} robots, {layout}, recorder {recorder}, window {run.seconds:.1f} s "
        f"(load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs) ==="
    )
    for problem in run.missing:
        print(f"warning: not ready after {READY_TIMEOUT_S:.0f} s: {problem}")
    for name in run.exited:
        print(f"warning: {name} exited during the run")
    print(
        f"through the router(s): {received_per_s(run):.1f} msg/s in (at the probe), "
        f"{deliveries_per_s(run):.1f} deliveries/s out (computed: probe + recorders)"
    )
    print_cpu(run)
    print_keys(run)
    print_robots(run)
    print()
    print_recordings(run)
    print(summary(run))


# --------------------------------------------------------------------------- main


def _robot_counts(text: str) -> list[int]:
    counts = [int(part) for part in text.split(",") if part.strip()]
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"a comma-separated list of positive counts: {text!r}")
    return counts


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=_robot_counts, default=[1, 2, 4, 8], help="e.g. 1,2,4")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window [s]")
    parser.add_argument("--warmup", type=float, default=2.0, help="after all is ready [s]")
    parser.add_argument("--layout", choices=LAYOUTS, default="one-router")
    parser.add_argument("--recorder", choices=["all", "one"], default="all")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["--role", "robot"]:
        run_robot(argv[2], argv[3])
        return 0
    args = parse_args(argv)
    if args.layout == "two-routers-compose" and "LFR_IMAGE" not in os.environ:
        subprocess.run([str(REPO / "scripts" / "build-image.sh")], check=True)  # as rates does
    # SIGTERM as Ctrl-C: the finally blocks stop the children and take compose down.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    for n in args.robots:
        run = run_fleet(n, args.seconds, args.warmup, args.layout, args.recorder)
        report(run, args.layout, args.recorder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
