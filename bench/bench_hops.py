"""The force → command hot path split into its hops: each hop's cost and its share of the path.

Every hop runs the project's own code on realistic messages, one call at a time, timed with
``time.perf_counter_ns`` (the default 5,000 repetitions per hop after a short warm-up):

1. leader_sensor: one Leptrino data frame from the simulated sensor (services/sim_leptrino,
   the operator pushing fx 6 N, fy 8 N with the sim's 0.3 N noise, after the host zeroed over
   the hands-off start) through ``SensorSession.receive`` (deframe, BCC, parse) and
   ``Capture.frame`` (counts → SI, zeroing), then ``Publisher.header`` and ``force_sample``.
2. ``msg.model_dump_json().encode()``, as ``Publisher.put`` does.
3. Two zenoh sessions in peer mode, connected over loopback TCP, in this one process: put →
   subscriber callback entry, through the zenoh publisher ``Bus.publisher`` declared for the
   topic (its QoS; the call ``Publisher.put`` makes). The put call alone is a reference row:
   it is inside the hop, since delivery runs on zenoh's threads while the call returns.
4. The callback (``Inbox._on_sample``: RawSample, append, notify, timed from outside by two
   clock reads around it), then the hand-off: callback end → a service thread blocked in
   ``Bus.wait`` runs again.
5. ``Inbox.poll`` on that thread (take + ``model_validate_json`` of the ForceSample: just
   after a thread switch, so it costs more than the same decode in a tight loop), and
   ``Inbox._decode`` of an IntentionEstimate (behavior "move"; one arrives at 5 Hz, so at
   one motion tick in ten, but it is counted in the sum all the same).
6. ``generator.step`` through motion's service views, ``to_command`` (header + MotionCommand)
   and its JSON encode.
7. The MotionCommand over zenoh as in 3–5 (its own QoS: REAL_TIME, BLOCK, express), then the
   gateway: ``link.on_command`` (the forwarding decision), ``frame_from_command`` (m/s → mm/s,
   services/gateway/command.py), ``protocol.encode``, and a write through the gateway's own
   pyserial ``socket://`` port (services/gateway/port.py) to a loopback TCP peer whose thread
   is blocked in ``recv``: write call → bytes at the peer. The call alone is a reference row;
   it outlasts the delivery, as pyserial ``select``s on the socket after each send.

In the same run, interleaved block by block with the bus hops so machine noise hits both
alike, a bare zenoh hop: raw bytes of the ForceSample's size, no pydantic, a callback that
only takes the bytes and sets an event a waiting thread blocks on. Comparing its rows with
hops 3–4 shows which part is transport and which is our Python. Lever: one ForceSample
decode through ``TypeAdapter(ForceSample).validate_json`` and, if msgspec is installed, a
msgspec Struct decode, against ``ForceSample.model_validate_json``.

Shares are of the summed hops, at p50 and at p99 separately; the sum of p99s is not the p99 of
the path (hops are rarely slow together).

What is not measured. Each hop runs alone, so no figure includes the scheduling contention
between the pipeline's processes (every service is a process of its own; on a busy host they
queue for a core), while here all zenoh threads share this one process's GIL with the bench
threads instead. Left out of the path: the sensor's sampling phase and the driver's port read
(a USB read carries ~6 frames; here one frame per call); motion's 50 Hz tick (motion wakes on
its timer, not in ``Bus.wait``, and its ``latest()`` then validates every force queued since
the last tick, ~24 at 1.2 kHz: a reference row times that poll; the wait for the tick, 0–20
ms, is not counted); the router hop under compose (peers here); and the serial line to the
follower, where at 115200 Bd each byte takes ~87 µs (printed as a computed note).
bench/bench_e2e_latency.py measures the whole pipeline, processes and all.

    .venv/bin/python -m bench.bench_hops [--samples 5000] [--blocks 5]
"""

from __future__ import annotations

import argparse
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import zenoh
from pydantic import TypeAdapter

from schemas.messages import (
    Behavior,
    FollowerState,
    ForceSample,
    Header,
    IntentionEstimate,
    Message,
    MotionCommand,
    ObstacleState,
    SensorStatus,
)
from schemas.topics import ESTIMATE, FORCE, MOTION_COMMAND, Topic
from services.common.bus import Bus, Inbox, Publisher, RawSample
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.gateway import link as lk
from services.gateway import protocol as pr
from services.gateway.port import open_port
from services.gateway.telemetry import frame_from_command
from services.leader_sensor.capture import Capture, force_sample
from services.leader_sensor.session import Phase, SensorSession
from services.motion import generator as gen
from services.motion.service import (
    MotionSettings,
    estimate_view,
    force_view,
    obstacles_view,
    outriggers_report,
    to_command,
)
from services.scenario import Noise, Scenario, Segment
from services.sim_leptrino.sensor import SimSensor, SimSensorParams
from tests import messages as msgs
from tests.helpers import free_tcp_port

M = TypeVar("M", bound=Message)
clock = time.perf_counter_ns

# The sim's "turn_left" segment (config/scenarios/sim_default.yaml) held for a minute.
SCENARIO = Scenario(
    name="bench_turn_left",
    segments=(
        Segment(
            label="turn_left",
            duration_s=60.0,
            intention=Behavior.MOVE,
            force_n=(6.0, 8.0, 0.0),
            step_length_mm=450.0,
        ),
    ),
    noise=Noise(force_n=0.3),
    loop=True,
)
# config/sim_leptrino.yaml's start: hands off for 0.5 s, so the host zeroes on noise only.
SENSOR = SimSensorParams(hands_off_after_start_s=0.5)
ZEROING_FRAMES = round(SENSOR.hands_off_after_start_s * SENSOR.rate_hz)
WARMUP = 200  # untimed repetitions before each timed loop
TICK_FORCES = 24  # forces queued per motion tick: 1.2 kHz / 50 Hz
SERIAL_US_PER_BYTE = 10 / 115200 * 1e6  # 8N1 at the follower's 115200 Bd


# --------------------------------------------------------------------------- the table


@dataclass
class Row:
    """One measured figure: its label, what kind of work it is, its samples [ns]."""

    label: str
    kind: str  # "python", "transport" or "wake"
    summed: bool = True
    ns: list[int] = field(default_factory=list)

    def percentiles_us(self) -> tuple[float, float]:
        p50, p99 = np.percentile(np.array(self.ns, dtype=np.float64), [50, 99]) / 1e3
        return float(p50), float(p99)


def path_rows() -> dict[str, Row]:
    """Every row, in path order: the summed hops, then the reference figures."""
    rows = [
        ("decode", "1 sensor: frame decode (SensorSession.receive+Capture.frame)", "python"),
        ("build", "1 sensor: ForceSample build (capture.force_sample)", "python"),
        ("header", "2 sensor: header stamp (Publisher.header)", "python"),
        ("f_encode", "2 sensor: ForceSample JSON encode (model_dump_json)", "python"),
        ("f_put_cb", "3 force bus: zenoh put() -> callback entry", "transport"),
        ("f_callback", "4 force bus: callback (Inbox._on_sample)", "python"),
        ("f_wake", "4 force bus: callback end -> Bus.wait returns", "wake"),
        ("f_poll", "5 motion: Inbox.poll, ForceSample validate", "python"),
        ("e_decode", "5 motion: IntentionEstimate decode (Inbox._decode)", "python"),
        ("step", "6 motion: views + generator.step", "python"),
        ("c_build", "6 motion: MotionCommand build (to_command)", "python"),
        ("c_encode", "6 motion: MotionCommand JSON encode", "python"),
        ("c_put_cb", "7 command bus: zenoh put() -> callback entry", "transport"),
        ("c_callback", "7 command bus: callback (Inbox._on_sample)", "python"),
        ("c_wake", "7 command bus: callback end -> Bus.wait returns", "wake"),
        ("c_poll", "7 gateway: Inbox.poll, MotionCommand validate", "python"),
        ("forward", "7 gateway: forwarding decision (link.on_command)", "python"),
        ("convert", "7 gateway: m/s -> mm/s (frame_from_command)", "python"),
        ("p_encode", "7 gateway: protocol.encode", "python"),
        ("tcp", "7 gateway: port.write() -> bytes at TCP peer", "transport"),
    ]
    ref = [
        ("b_put_cb", "bare zenoh: put() -> callback entry, raw bytes", "transport"),
        ("b_put", "bare zenoh: the put() call alone", "transport"),
        ("b_callback", "bare zenoh: callback (to_bytes + Event.set)", "python"),
        ("b_wake", "bare zenoh: callback end -> waiting thread runs", "wake"),
        ("b_total", "bare zenoh: put -> waiting thread runs", "transport"),
        ("f_total", "force bus: put -> waiting thread runs (3+4)", "transport"),
        ("f_put", "force bus: the put() call alone (inside hop 3)", "transport"),
        ("c_put", "command bus: the put() call alone (inside hop 7)", "transport"),
        ("write", "gateway: the port.write() call alone (inside hop 7)", "transport"),
        ("tick", f"motion tick: Inbox.latest over {TICK_FORCES} queued forces", "python"),
        ("v_model", "lever: ForceSample.model_validate_json", "python"),
        ("v_adapter", "lever: TypeAdapter(ForceSample).validate_json", "python"),
        ("v_msgspec", "lever: msgspec Struct decode (same JSON)", "python"),
    ]
    out = {key: Row(label, kind) for key, label, kind in rows}
    out |= {key: Row(label, kind, summed=False) for key, label, kind in ref}
    return out


def _line(name: str, kind: str, n: object, p50: float, p99: float, s50: str, s99: str) -> str:
    return f"{name:<62}{kind:>10}{n!s:>7}{p50:>10.1f}{p99:>10.1f}{s50:>8}{s99:>8}"


def _share(part: float, whole: float) -> str:
    return f"{part / whole:.1%}"


def print_table(rows: dict[str, Row]) -> None:
    """The summed hops with their shares, the sum, the share per kind, then the references."""
    path = [r for r in rows.values() if r.summed and r.ns]
    us = {r.label: r.percentiles_us() for r in path}
    sum50, sum99 = (sum(p[i] for p in us.values()) for i in (0, 1))
    head = f"{'hop':<62}{'kind':>10}{'n':>7}{'p50 us':>10}{'p99 us':>10}{'p50 %':>8}{'p99 %':>8}"
    print(head, "-" * len(head), sep="\n")
    for r in path:
        p50, p99 = us[r.label]
        print(_line(r.label, r.kind, len(r.ns), p50, p99, _share(p50, sum50), _share(p99, sum99)))
    print("-" * len(head))
    print(_line("sum of the hops (p99 column: sum of p99s)", "", "", sum50, sum99, "100%", "100%"))
    for kind in ("python", "transport", "wake"):
        k50, k99 = (sum(us[r.label][i] for r in path if r.kind == kind) for i in (0, 1))
        print(_line(f"  of which {kind}", "", "", k50, k99, _share(k50, sum50), _share(k99, sum99)))
    print("\nreference, not in the sum:")
    for r in rows.values():
        if not r.summed and r.ns:
            p50, p99 = r.percentiles_us()
            print(_line(r.label, r.kind, len(r.ns), p50, p99, "", ""))


# --------------------------------------------------------------------------- 1-2 leader_sensor


def started_session(device: SimSensor) -> tuple[SensorSession, int]:
    """A session taken through the real start-up against the sim, sans-IO: (it, START time)."""
    session, now = SensorSession(), 0
    session.begin(now)
    while session.phase is not Phase.STREAMING:
        session.receive(device.receive(session.data_to_send(), now), now)
        now += 10_000_000
        session.poll(now)
    return session, now - 10_000_000


def sensor_frames(device: SimSensor, start_ns: int, count: int) -> list[bytes]:
    """The wire bytes of the next ``count`` data frames, one frame each."""
    period_ns = 1e9 / device.params.rate_hz
    frames = [device.stream(start_ns + round((k + 1.5) * period_ns)) for k in range(count)]
    assert all(f.startswith(b"\x10\x02") for f in frames), "one frame per stream() call"
    return frames


def run_sensor(rows: dict[str, Row], pub: Publisher[ForceSample], n: int) -> list[ForceSample]:
    """Frames → ForceSample → JSON, timed per frame; the samples made after the warm-up."""
    device = SimSensor(SCENARIO, SENSOR)
    session, start_ns = started_session(device)
    rated = session.rated_values
    assert session.product_info is not None and rated is not None
    capture = Capture()
    pipeline = capture.pipeline(session.product_info.serial)
    offset_ns = now_ns() - time.monotonic_ns()
    untimed = ZEROING_FRAMES + WARMUP
    out: list[ForceSample] = []
    for k, wire in enumerate(sensor_frames(device, start_ns, untimed + n)):
        mono = time.monotonic_ns()
        t0 = clock()
        (frame,) = session.receive(wire, mono)
        sample = capture.frame(pipeline, mono, frame, rated)
        t1 = clock()
        if sample is None:
            continue  # zeroing
        header = pub.header(sample.stamp_ns + offset_ns)
        t2 = clock()
        msg = force_sample(header, sample, capture.per_sample)
        t3 = clock()
        msg.model_dump_json().encode()
        t4 = clock()
        if k >= untimed:
            _add(rows, decode=t1 - t0, header=t2 - t1, build=t3 - t2, f_encode=t4 - t3)
            out.append(msg)
    return out


def _add(rows: dict[str, Row], **ns: int) -> None:
    for key, value in ns.items():
        rows[key].ns.append(value)


# --------------------------------------------------------------------------- 3-5 the bus hops


@dataclass
class Flight:
    """The clock readings of the one message in flight [perf_counter ns]."""

    put_start: int = 0
    put_end: int = 0
    cb_in: int = 0
    cb_out: int = 0
    woke: int = 0
    done: int = 0


class Lane:
    """A publisher → subscriber callback → waiting thread path, one message in flight at a time.

    ``wait(timeout_s)`` blocks the service thread until a message is there (True) and ``take``
    consumes it; the subscriber callback stamps ``self.flight``'s ``cb_in``/``cb_out``.
    """

    def __init__(
        self,
        put: Callable[[bytes], object],
        wait: Callable[[float], bool],
        take: Callable[[], object],
    ) -> None:
        self.flight = Flight()
        self.subscriber: Any = None  # the zenoh subscriber feeding the lane, kept alive
        self._put, self._wait, self._take = put, wait, take
        self._done = threading.Event()
        self._stop = threading.Event()

    def _serve(self) -> None:
        while not self._stop.is_set():
            if self._wait(0.1):
                woke, f = clock(), self.flight
                self._take()
                f.woke, f.done = woke, clock()
                self._done.set()

    def fly(self, payloads: Sequence[bytes]) -> list[Flight]:
        """Send each payload once the previous one was taken; the flights that completed."""
        self._stop.clear()
        thread = threading.Thread(target=self._serve, daemon=True)
        thread.start()
        out = []
        for payload in payloads:
            f = self.flight = Flight()
            self._done.clear()
            f.put_start = clock()
            self._put(payload)
            f.put_end = clock()
            if self._done.wait(1.0):
                out.append(f)
        self._stop.set()
        thread.join(1.0)
        return out


def bus_lane(a: Bus, b: Bus, topic: Topic[M]) -> tuple[Lane, Inbox[M], Publisher[M]]:
    """A lane through the real Publisher's zenoh publisher, Inbox and ``Bus.wait``."""
    pub, inbox = a.publisher(topic), b.subscribe(topic)
    # The zenoh publisher Bus.publisher declared with the topic's QoS: the put Publisher.put makes.
    lane = Lane(pub._zpub.put, b.wait, inbox.poll)
    on_sample = inbox._on_sample

    def timed(sample: zenoh.Sample) -> None:
        f = lane.flight
        f.cb_in = clock()
        on_sample(sample)
        f.cb_out = clock()

    # The same callback between two clock reads; Bus.close undeclares this subscriber.
    inbox.subscriber.undeclare()
    inbox.subscriber = b.session.declare_subscriber(b.key(topic), timed)
    return lane, inbox, pub


def bare_lane(a: Bus, b: Bus, key: str) -> Lane:
    """Raw zenoh: a put, a callback that takes the bytes and sets an event, a waiting thread."""
    arrived = threading.Event()
    zpub = a.session.declare_publisher(key)
    lane = Lane(zpub.put, arrived.wait, arrived.clear)

    def on_sample(sample: zenoh.Sample) -> None:
        f = lane.flight
        f.cb_in = clock()
        sample.payload.to_bytes()
        arrived.set()
        f.cb_out = clock()

    lane.subscriber = b.session.declare_subscriber(key, on_sample)
    return lane


def record_flights(rows: dict[str, Row], prefix: str, flights: list[Flight]) -> None:
    """Split each flight into the rows ``<prefix>_put``, ``_put_cb``, ``_callback``, ``_wake``..."""
    for f in flights:
        _add(
            rows,
            **{
                f"{prefix}_put": f.put_end - f.put_start,
                f"{prefix}_put_cb": f.cb_in - f.put_start,
                f"{prefix}_callback": f.cb_out - f.cb_in,
                f"{prefix}_wake": f.woke - f.cb_out,
            },
        )
        if prefix == "b":
            rows["b_total"].ns.append(f.woke - f.put_start)
        else:
            rows[f"{prefix}_poll"].ns.append(f.done - f.woke)
        if prefix == "f":
            rows["f_total"].ns.append(f.woke - f.put_start)


def chunks(items: Sequence[bytes], n: int, blocks: int) -> Iterator[Sequence[bytes]]:
    """``n`` items cycled from ``items``, in ``blocks`` chunks."""
    per = max(1, n // blocks)
    for i in range(blocks):
        yield [items[(i * per + j) % len(items)] for j in range(per)]


def run_bus(
    rows: dict[str, Row],
    lanes: Mapping[str, tuple[Lane, Sequence[bytes]]],
    n: int,
    blocks: int,
) -> None:
    """Warm each lane up, then fly ``n`` messages per lane, lanes interleaved block by block."""
    for lane, payloads in lanes.values():
        lane.fly([payloads[i % len(payloads)] for i in range(WARMUP)])
    series = {prefix: chunks(payloads, n, blocks) for prefix, (_, payloads) in lanes.items()}
    for _ in range(blocks):
        for prefix, (lane, _) in lanes.items():
            record_flights(rows, prefix, lane.fly(next(series[prefix])))


def run_tick_poll(
    rows: dict[str, Row],
    pub: Publisher[ForceSample],
    inbox: Inbox[ForceSample],
    payloads: Sequence[bytes],
    n: int,
) -> None:
    """Motion's view of the force inbox: ``latest()`` once per tick over the forces queued."""
    batch = [payloads[i % len(payloads)] for i in range(TICK_FORCES)]
    for _ in range(max(50, n // TICK_FORCES)):
        for payload in batch:
            pub._zpub.put(payload)
        deadline = time.monotonic() + 1.0
        while inbox.pending() < TICK_FORCES and time.monotonic() < deadline:
            time.sleep(0.0005)
        t0 = clock()
        inbox.latest()
        rows["tick"].ns.append(clock() - t0)


# --------------------------------------------------------------------------- 5-6 motion


def estimate(h: Header) -> IntentionEstimate:
    """A fresh "move" estimate, as intention publishes it while the operator pushes."""
    stamp_ns = h.stamp_ns
    return msgs.intention_estimate(
        h,
        movement=0.71,
        arm=0.12,
        risk=0.05,
        movement_corrected=0.68,
        arm_corrected=0.1,
        risk_corrected=0.05,
        force_stamp_ns=stamp_ns - 1_000_000,
        step_length_stamp_ns=stamp_ns - 20_000_000,
        obstacle_stamp_ns=stamp_ns - 15_000_000,
        oldest_input_age_s=0.02,
    )


def obstacles(h: Header) -> ObstacleState:
    """The gateway's four sensors: a wall 1.6 m ahead, nothing in range elsewhere."""
    return msgs.obstacle_state(
        h,
        sensors=(
            msgs.obstacle_reading("front", 1.6),
            msgs.obstacle_reading("back"),
            msgs.obstacle_reading("left"),
            msgs.obstacle_reading("right"),
        ),
    )


def follower(h: Header) -> FollowerState:
    """The follower's report: outriggers up, no fault."""
    return msgs.follower_state(
        h,
        left_wheel_mps=0.05,
        right_wheel_mps=0.11,
        uptime_ms=120_000,
    )


def _restamped(msg: ForceSample, stamp_ns: int) -> ForceSample:
    return msg.model_copy(update={"header": msg.header.model_copy(update={"stamp_ns": stamp_ns})})


def run_estimate_decode(rows: dict[str, Row], inbox: Inbox[IntentionEstimate], n: int) -> None:
    """``Inbox._decode`` of one IntentionEstimate, as motion's ``latest()`` runs it."""
    payload = estimate(msgs.header(source="intention")).model_dump_json().encode()
    raw = RawSample(inbox.topic.key("bench"), payload, "application/json", 0)
    for k in range(WARMUP + n):
        t0 = clock()
        inbox._decode(raw)
        if k >= WARMUP:
            rows["e_decode"].ns.append(clock() - t0)


def run_motion(
    rows: dict[str, Row], pub: Publisher[MotionCommand], forces: list[ForceSample], n: int
) -> list[MotionCommand]:
    """One generator step per fresh force, then MotionCommand build and JSON encode."""
    settings, state = MotionSettings(), gen.GeneratorState()
    out: list[MotionCommand] = []
    for k in range(WARMUP + n):
        now = now_ns()
        force = _restamped(forces[k % len(forces)], now - 400_000)
        est = estimate(msgs.header(now - 50_000_000, seq=k, source="intention"))
        gateway = msgs.header(now, source="gateway")
        obs, state_msg = obstacles(gateway), follower(gateway)
        t0 = clock()
        state, sp = gen.step(
            state,
            estimate_view(est),
            force_view(force),
            obstacles_view(obs),
            now,
            settings.params,
            outriggers_report(state_msg, now, settings.follower_state_max_age_s),
        )
        t1 = clock()
        cmd = to_command(sp, pub, est.header.seq)
        t2 = clock()
        cmd.model_dump_json().encode()
        t3 = clock()
        if k >= WARMUP:
            _add(rows, step=t1 - t0, c_build=t2 - t1, c_encode=t3 - t2)
            out.append(cmd)
    return out


# --------------------------------------------------------------------------- 7 gateway


class TcpPeer:
    """A loopback TCP server; its thread, blocked in ``recv``, stamps every arrival."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port: int = self.server.getsockname()[1]
        self._cond = threading.Condition()
        self._received = 0
        self._last_ns = 0
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        conn, _ = self.server.accept()
        with conn:
            while data := conn.recv(4096):
                t = clock()
                with self._cond:
                    self._received += len(data)
                    self._last_ns = t
                    self._cond.notify_all()

    def arrival_ns(self, total: int, timeout_s: float = 1.0) -> int | None:
        """When the peer had received ``total`` bytes in all, or None after ``timeout_s``."""
        with self._cond:
            if self._cond.wait_for(lambda: self._received >= total, timeout_s):
                return self._last_ns
            return None


def run_gateway(rows: dict[str, Row], commands: list[MotionCommand], n: int) -> int:
    """Forwarding decision, conversion, protocol encode, port write, bytes at the peer; the
    length of a MOTION frame on the wire [B]."""
    peer = TcpPeer()
    port = open_port(f"socket://127.0.0.1:{peer.port}", 115200, 0.5)
    params, fw, seq, sent = lk.LinkParams(), lk.Forwarder(), 0, 0
    try:
        for k in range(WARMUP + n):
            now = now_ns()
            base = commands[k % len(commands)]
            msg = base.model_copy(
                update={
                    "header": base.header.model_copy(update={"stamp_ns": now - 300_000}),
                    "deadline_ns": now + 100_000_000,
                }
            )
            t0 = clock()
            fw, forward = lk.on_command(fw, msg.header.stamp_ns, msg.deadline_ns, now, params)
            t1 = clock()
            frame = frame_from_command(msg)
            t2 = clock()
            wire = pr.encode(frame, seq)
            t3 = clock()
            port.write(wire)
            t4 = clock()
            sent += len(wire)
            arrived = peer.arrival_ns(sent)
            assert forward, "a fresh, in-order command is forwarded"
            seq = pr.next_seq(seq)
            if k >= WARMUP and arrived is not None:
                _add(rows, forward=t1 - t0, convert=t2 - t1, p_encode=t3 - t2, write=t4 - t3)
                rows["tcp"].ns.append(arrived - t3)
    finally:
        port.close()
        peer.server.close()
    return len(wire)


# --------------------------------------------------------------------------- the lever


def msgspec_decoder() -> Callable[[bytes], object] | None:
    """A msgspec decoder of ForceSample's JSON (the same fields, strict), or None."""
    try:
        import msgspec
    except ImportError:
        return None
    opts: dict[str, Any] = {"forbid_unknown_fields": True, "frozen": True, "kw_only": True}
    header = msgspec.defstruct("Header", [("stamp_ns", int), ("seq", int), ("source", str)], **opts)
    flags: list[Any] = [(name, bool, False) for name in SensorStatus.model_fields]
    status = msgspec.defstruct("SensorStatus", flags, **opts)
    fields: list[Any] = [
        ("header", header),
        *((name, float) for name in ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")),
        ("status", status, msgspec.field(default_factory=status)),
        ("valid", bool),
        ("samples_averaged", int, 1),
    ]
    sample = msgspec.defstruct("ForceSample", fields, **opts)
    decode: Callable[[bytes], object] = msgspec.json.Decoder(sample).decode
    return decode


def run_levers(rows: dict[str, Row], payloads: list[bytes], n: int) -> bool:
    """One ForceSample JSON decoded each way, interleaved call by call; False without msgspec."""
    adapter = TypeAdapter(ForceSample)
    fast = msgspec_decoder()
    for k in range(WARMUP + n):
        payload = payloads[k % len(payloads)]
        t0 = clock()
        ForceSample.model_validate_json(payload)
        t1 = clock()
        adapter.validate_json(payload)
        t2 = clock()
        if fast is not None:
            fast(payload)
        t3 = clock()
        if k >= WARMUP:
            _add(rows, v_model=t1 - t0, v_adapter=t2 - t1)
            if fast is not None:
                rows["v_msgspec"].ns.append(t3 - t2)
    return fast is not None


# --------------------------------------------------------------------------- main


def open_pair() -> tuple[Bus, Bus]:
    """Two peer sessions on loopback: ``a`` listens, ``b`` connects to it."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    a = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), "bench", "pub")
    b = Bus.open(ZenohSettings(mode="peer", connect=(endpoint,), listen=()), "bench", "sub")
    return a, b


def measure(rows: dict[str, Row], n: int, blocks: int) -> list[str]:
    """Every hop into ``rows``, in one process; the notes to print under the table."""
    a, b = open_pair()
    try:
        force_lane, force_inbox, force_pub = bus_lane(a, b, FORCE)
        command_lane, _, command_pub = bus_lane(a, b, MOTION_COMMAND)
        forces = run_sensor(rows, force_pub, n)
        commands = run_motion(rows, command_pub, forces, n)
        run_estimate_decode(rows, b.subscribe(ESTIMATE), n)
        force_json = [m.model_dump_json().encode() for m in forces]
        command_json = [m.model_dump_json().encode() for m in commands]
        bare = bare_lane(a, b, "lfr/bench/bare")
        time.sleep(1.0)  # let both sessions learn each other's subscribers
        lanes = {
            "b": (bare, [b"x" * len(force_json[0])]),
            "f": (force_lane, force_json),
            "c": (command_lane, command_json),
        }
        run_bus(rows, lanes, n, blocks)
        run_tick_poll(rows, force_pub, force_inbox, force_json, n)
        frame_len = run_gateway(rows, commands, n)
        with_msgspec = run_levers(rows, force_json, n)
    finally:
        a.close()
        b.close()
    notes = [
        f"payloads: ForceSample {len(force_json[0])} B and MotionCommand {len(command_json[0])} B "
        f"of JSON; the bare zenoh hop puts {len(force_json[0])} raw bytes",
        f"on hardware the {frame_len}-byte MOTION frame also takes "
        f"{frame_len * SERIAL_US_PER_BYTE:.0f} us on the 115200 Bd line (computed, not measured)",
    ]
    if not with_msgspec:
        notes.append("msgspec is not installed in the venv: its lever row is skipped")
    return notes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=5000, help="timed repetitions per hop")
    parser.add_argument("--blocks", type=int, default=5, help="interleaved bus blocks")
    args = parser.parse_args(argv)
    rows, load_before = path_rows(), os.getloadavg()[0]
    notes = measure(rows, args.samples, args.blocks)
    print_table(rows)
    notes.append(
        f"1-min load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after "
        f"({os.cpu_count()} CPUs)"
    )
    print("", *notes, sep="\nnote: ")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
