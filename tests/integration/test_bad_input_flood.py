"""Bad-input floods at the live services on loopback zenoh.

For every subscribed key of every subscribing service, ``LFR_FLOOD_COUNT`` (default 10,000)
malformed payloads are put at the running service — broken JSON, wrong types, out-of-range
values, NaN/Infinity, extra and missing fields, empty and binary payloads, and three of
about 1 MB — in bursts of :data:`BURST`, each burst followed by valid traffic whose output
is checked before the next burst.

Exact accounting: the sender puts with blocking congestion control (nothing lost on the
wire), and each burst is followed by one valid message and a wait until the service's inbox
has received everything and is empty. The valid message is then the newest sample in the
inbox while the burst sits in it, so an inbox that overflows (deque, drop-oldest) can only
have dropped malformed ones. Hence, per flooded inbox, ``Δinvalid + Δdropped`` equals the
malformed count and ``Δreceived`` equals malformed plus valid: nothing is silently lost and
nothing malformed is taken for valid.

The recorder takes any payload; for it the check is that it stays up and writes every
sample it received to its MCAP file.
"""

from __future__ import annotations

import json
import math
import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest
from mcap.reader import make_reader
from pydantic import ValidationError

from mcapkit.sink import SinkParams
from schemas.messages import (
    DeviceStatus,
    Header,
    IntentionEstimate,
    Message,
    MotionCommand,
    ZeroRequest,
)
from schemas.topics import (
    ESTIMATE,
    FOLLOWER_STATE,
    FORCE,
    FORCE_STATUS,
    MOTION_COMMAND,
    OBSTACLE,
    STEP_LENGTH,
    ZERO_FORCE,
    Topic,
)
from services.common.bus import Bus, Inbox, Publisher
from services.gateway import protocol as pr
from services.gateway import service as gateway
from services.intention import service as intention
from services.intention.params import EstimatorParams
from services.leader_sensor import service as leader_sensor
from services.motion import service as motion
from services.recorder import service as recorder
from tests import messages as msgs
from tests.helpers import running, wait_for
from tests.integration.test_gateway import FakeFollower
from tests.integration.test_leader_sensor_service import sim  # noqa: F401  (fixture)

FLOOD_COUNT = int(os.environ.get("LFR_FLOOD_COUNT", "10000"))
BURST = 500
HUGE_BYTES = 1_000_000
HUGE_PER_KEY = 3
JSON = "application/json"
M = TypeVar("M", bound=Message)

# --------------------------------------------------------------------------- payloads


def _replace(doc: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(json.dumps(doc))
    node = out
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return out


def _without(doc: dict[str, Any], field: str) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != field}


def _dump(doc: Any) -> bytes:
    # allow_nan: json writes the NaN/Infinity literals that pydantic must refuse.
    return json.dumps(doc, allow_nan=True).encode()


def _templates(valid: Message, rng: random.Random) -> list[bytes]:
    """Distinct malformed payloads for ``valid``'s model, each derived from a valid document."""
    doc = json.loads(valid.model_dump_json())
    fields = [k for k in doc if k != "header"]
    out = [
        b"",
        b"{",
        b"}",
        b"{}",
        b"null",
        b"[]",
        b"42",
        b'"text"',
        b"true",
        b"{'a': 1}",
        b'{"header": }',
        b"\xef\xbb\xbf{}",
        b"\x00" * 16,
        b"\xff\xfe\xfd",
        _dump([doc]),
        _dump(_without(doc, "header")),
        _dump(doc | {"bogus": 1}),
        _dump(_replace(doc, ("header", "seq"), -1)),
        _dump(_replace(doc, ("header", "stamp_ns"), -5)),
        _dump(_replace(doc, ("header", "stamp_ns"), 2**64 * 10)),
        _dump(_replace(doc, ("header", "source"), "")),
        _dump(_replace(doc, ("header", "source"), "x" * 65)),
        _dump(_replace(doc, ("header",), "not a header")),
        valid.model_dump_json().encode()[:-1],  # truncated
        b"[" * 5000 + b"]" * 5000,
    ]
    for field in fields:
        out += [
            _dump(_without(doc, field)),
            _dump(_replace(doc, (field,), {"x": [1]})),
            _dump(
                _replace(doc, (field,), "wrong type" if not isinstance(doc[field], str) else 12345)
            ),
        ]
        if isinstance(doc[field], float | int) and not isinstance(doc[field], bool):
            out += [
                _dump(_replace(doc, (field,), math.nan)),
                _dump(_replace(doc, (field,), math.inf)),
                _dump(_replace(doc, (field,), -math.inf)),
                _dump(_replace(doc, (field,), str(doc[field]))),  # lax would coerce it
                _dump(_replace(doc, (field,), 1e300))
                if isinstance(doc[field], int)
                else _dump(_replace(doc, (field,), "1.5")),
            ]
            if isinstance(doc[field], int):  # strict: an integer field refuses 1.0
                out += [_dump(_replace(doc, (field,), float(doc[field])))]
        if isinstance(doc[field], bool):  # strict: only true/false, not 1 or "true"
            out += [
                _dump(_replace(doc, (field,), int(doc[field]))),
                _dump(_replace(doc, (field,), json.dumps(doc[field]))),
            ]
    out += [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))) for _ in range(20)]
    return out


def _out_of_range(topic: Topic[Any], doc: dict[str, Any]) -> list[bytes]:
    """Values outside the documented domains of each model's constrained fields."""
    reading = {"position": "front", "distance_m": 1.0, "approach_velocity_mps": 0.0}
    cases: dict[str, list[tuple[tuple[str, ...], Any]]] = {
        "leader/step_length": [
            (("markers_found",), 3),
            (("markers_found",), -1),
            (("step_length_mm",), -10.0),
        ],
        "follower/obstacle": [
            (("sensors",), [{"position": "up", "distance_m": 1.0, "approach_velocity_mps": 0.0}]),
            (
                ("sensors",),
                [{"position": "front", "distance_m": -1.0, "approach_velocity_mps": 0.0}] * 1,
            ),
            (("sensors",), [reading] * 9),
        ],
        "follower/state": [(("fault_bits",), 0x10000), (("uptime_ms",), -1)],
        "intention/estimate": [
            (("movement",), 1.5),
            (("behavior",), "fly"),
            (("oldest_input_age_s",), -0.1),
        ],
        "motion/command": [
            (("left_wheel_mps",), 2.5),
            (("arm_mps",), -1.5),
            (("outrigger",), "sideways"),
            (("deadline_ns",), -1),
        ],
        "operator/zero_force": [(("samples",), 0), (("samples",), 100_001)],
        "leader/force": [(("samples_averaged",), 0), (("status",), {"on_fire": True})],
    }
    return [_dump(_replace(doc, path, value)) for path, value in cases.get(topic.suffix, [])]


def _accepted(topic: Topic[Any], payload: bytes) -> bool:
    try:
        topic.model.model_validate_json(payload)
    except ValidationError:
        return False
    return True


def _omits_a_default(topic: Topic[Any], doc: dict[str, Any], payload: bytes) -> bool:
    missing = set(doc) - set(json.loads(payload))
    return len(missing) == 1 and not topic.model.model_fields[missing.pop()].is_required()


def malformed(topic: Topic[Any], valid: Message, count: int) -> list[bytes]:
    """``count`` payloads that each fail validation for ``topic`` (checked here, once each)."""
    rng = random.Random(topic.suffix)
    doc = json.loads(valid.model_dump_json())
    distinct = _templates(valid, rng) + _out_of_range(topic, doc)
    huge = _dump(doc | {"padding": "x" * HUGE_BYTES})
    # Drop what the contract accepts on purpose, a missing field that has a default, and
    # nothing else: the wire is strict, so a number sent as a string is refused too.
    accepted = [p for p in distinct if _accepted(topic, p)]
    assert all(_omits_a_default(topic, doc, p) for p in accepted), accepted
    distinct = [p for p in distinct if p not in accepted]
    assert len(distinct) >= 40 and not _accepted(topic, huge)
    out = [distinct[i % len(distinct)] for i in range(count)]
    for k in range(min(HUGE_PER_KEY, count)):
        out[(k + 1) * count // (HUGE_PER_KEY + 1)] = huge
    return out


# --------------------------------------------------------------------------- flooding


@dataclass
class Spy:
    """The service bus's inboxes by key suffix, captured as serve() subscribes."""

    inboxes: dict[str, Inbox[Any]]


def spy_on(bus: Bus) -> Spy:
    spy = Spy({})
    original = bus.subscribe

    def subscribe(topic: Topic[Any], **kw: Any) -> Inbox[Any]:
        inbox = original(topic, **kw)
        spy.inboxes[topic.suffix] = inbox
        return inbox

    bus.subscribe = subscribe  # type: ignore[method-assign]
    return spy


@dataclass
class FloodResult:
    malformed: int
    valid: int
    invalid: int
    dropped: int
    received: int
    seconds: float


def _drained(inbox: Inbox[Any], expected_received: int) -> bool:
    return inbox.received >= expected_received and inbox.pending() == 0


def flood(
    sender: Bus, inbox: Inbox[Any], valid: Message, send_valid: Callable[[int], Callable[[], bool]]
) -> FloodResult:
    """Put the malformed set at ``inbox``'s key in bursts; after each, valid traffic.

    ``send_valid(round)`` publishes that round's valid traffic (one message on the flooded
    key, plus whatever else the service needs) and returns a predicate that is true once
    the service's output shows it acted on it.
    """
    key = inbox.topic.key(sender.robot_id)
    payloads = malformed(inbox.topic, valid, FLOOD_COUNT)
    base_received, base_invalid, base_dropped = inbox.received, inbox.invalid, inbox.dropped
    sent_valid, start_s = 0, time.monotonic()
    for rnd, at in enumerate(range(0, len(payloads), BURST)):
        for payload in payloads[at : at + BURST]:
            sender.put_raw(key, payload, JSON, block=True)
        acted = send_valid(rnd)
        sent_valid += 1
        want = base_received + min(at + BURST, len(payloads)) + sent_valid
        wait_for(lambda: _drained(inbox, want), timeout_s=20)  # noqa: B023 (called at once)
        wait_for(acted, timeout_s=5)
    return FloodResult(
        len(payloads),
        sent_valid,
        inbox.invalid - base_invalid,
        inbox.dropped - base_dropped,
        inbox.received - base_received,
        time.monotonic() - start_s,
    )


def assert_accounted(result: FloodResult) -> None:
    assert result.received == result.malformed + result.valid, result
    assert result.invalid + result.dropped == result.malformed, result
    print(f"flood: {result}")


def wait_subscribed(sender: Bus, inbox: Inbox[Any]) -> None:
    """Probe with junk until the service's subscriber hears us (discovery takes a moment)."""
    key = inbox.topic.key(sender.robot_id)

    def heard() -> bool:
        sender.put_raw(key, b"probe", JSON, block=True)
        return inbox.received > 0

    wait_for(heard, timeout_s=10)
    # A probe put just before the check may still be on its way; let it land before the
    # flood takes its baseline.
    time.sleep(0.2)
    wait_for(lambda: inbox.pending() == 0)


def wait_inboxes(spy: Spy, suffixes: tuple[str, ...]) -> None:
    wait_for(lambda: all(s in spy.inboxes for s in suffixes))


# --------------------------------------------------------------------------- valid traffic


class Pub(Publisher[Any]):
    """A publisher whose puts take the flood's path (session put, blocking congestion
    control), so a valid message cannot overtake the malformed burst before it."""

    def __init__(self, bus: Bus, topic: Topic[Any]) -> None:
        inner = bus.publisher(topic)
        super().__init__(topic, inner.key, inner._zpub, bus.source)
        self._bus = bus

    def put(self, msg: Any) -> None:
        self._bus.put_raw(
            self.key, msg.model_dump_json().encode(), f"{JSON};{self.topic.schema_name}", block=True
        )
        self.sent += 1


def valid_msg(topic: Topic[M], stamped: Header) -> M:
    """The valid traffic on ``topic``: an operator pushing forward, a fresh "move" estimate,
    the builders' defaults elsewhere (both markers seen, nothing in range, a command to move)."""
    if topic is FORCE:
        msg: Message = msgs.force_sample(stamped, fx_n=12.0)
    elif topic is ESTIMATE:
        msg = msgs.intention_estimate(
            stamped,
            movement=0.8,
            arm=-0.5,
            risk=0.0,
            movement_corrected=0.8,
            arm_corrected=-0.5,
            risk_corrected=0.0,
        )
    else:
        msg = msgs.message(topic.model, stamped)
    assert isinstance(msg, topic.model)
    return msg


def published(pub: Publisher[M]) -> M:
    """:func:`valid_msg` for ``pub``'s topic, stamped by ``pub``."""
    return valid_msg(pub.topic, pub.header())


def wait_quietly(predicate: Callable[[], bool], timeout_s: float = 0.2) -> bool:
    """True if ``predicate`` comes true within ``timeout_s``; False instead of failing."""
    try:
        wait_for(predicate, timeout_s)
    except AssertionError:
        return False
    return True


def seen(inbox: Inbox[Any], store: list[Any]) -> list[Any]:
    store.extend(r.msg for r in inbox.poll())
    return store


# --------------------------------------------------------------------------- the services


@pytest.mark.parametrize("topic", [FORCE, STEP_LENGTH, OBSTACLE], ids=lambda t: t.suffix)
def test_intention_survives_a_flood_on_each_key(make_bus, robot_id, zenoh_settings, topic):
    watcher, sender, service_bus = make_bus("watcher"), make_bus("operator"), make_bus("intent")
    spy = spy_on(service_bus)
    estimates = watcher.subscribe(ESTIMATE, capacity=100_000)
    force, step, obstacle = (Pub(sender, t) for t in (FORCE, STEP_LENGTH, OBSTACLE))
    settings = intention.IntentionSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        rate_hz=100.0,
        estimator=EstimatorParams(use_history=False),
    )
    got: list[IntentionEstimate] = []

    def send_valid(_rnd: int) -> Callable[[], bool]:
        sent = [(pub, published(pub)) for pub in (force, step, obstacle)]
        for pub, msg in sent:
            pub.put(msg)
        stamps = tuple(msg.header.stamp_ns for _pub, msg in sent)
        return lambda: any(
            (e.force_stamp_ns, e.step_length_stamp_ns, e.obstacle_stamp_ns) == stamps
            and e.behavior == "move"
            and not e.stale
            for e in seen(estimates, got)
        )

    with running(intention.serve, settings, service_bus):
        wait_inboxes(spy, ("leader/force", "leader/step_length", "follower/obstacle"))
        inbox = spy.inboxes[topic.suffix]
        wait_subscribed(sender, inbox)
        wait_for(send_valid(-1))
        result = flood(sender, inbox, published(Pub(sender, topic)), send_valid)
    assert_accounted(result)


@pytest.mark.parametrize(
    "topic", [ESTIMATE, FORCE, OBSTACLE, FOLLOWER_STATE], ids=lambda t: t.suffix
)
def test_motion_survives_a_flood_on_each_key(make_bus, robot_id, zenoh_settings, topic):
    watcher, sender, service_bus = make_bus("watcher"), make_bus("inputs"), make_bus("motion")
    spy = spy_on(service_bus)
    commands = watcher.subscribe(MOTION_COMMAND, capacity=100_000)
    est, force = Pub(sender, ESTIMATE), Pub(sender, FORCE)
    obstacle, state = Pub(sender, OBSTACLE), Pub(sender, FOLLOWER_STATE)
    settings = motion.MotionSettings(robot_id=robot_id, zenoh=zenoh_settings)
    got: list[MotionCommand] = []

    def send_valid(_rnd: int) -> Callable[[], bool]:
        estimate = published(est)
        est.put(estimate)
        for pub in (force, obstacle, state):
            pub.put(published(pub))
        return lambda: any(
            c.estimate_seq == estimate.header.seq
            and c.behavior == "move"
            and not c.emergency_stop
            and c.left_wheel_mps > 0
            for c in seen(commands, got)
        )

    pubs: dict[Topic[Any], Pub] = {
        ESTIMATE: est,
        FORCE: force,
        OBSTACLE: obstacle,
        FOLLOWER_STATE: state,
    }
    with running(motion.serve, settings, service_bus):
        wait_inboxes(spy, tuple(t.suffix for t in motion.SUBSCRIBES))
        inbox = spy.inboxes[topic.suffix]
        wait_subscribed(sender, inbox)
        wait_for(send_valid(-1))
        result = flood(sender, inbox, published(pubs[topic]), send_valid)
    assert_accounted(result)


def motion_frames(follower: FakeFollower) -> list[pr.MotionFrame]:
    return [f for f in follower.frames(pr.MotionFrame) if isinstance(f, pr.MotionFrame)]


def test_gateway_survives_a_flood_on_motion_command(make_bus, robot_id, zenoh_settings):
    follower = FakeFollower()
    sender, service_bus = make_bus("motion"), make_bus("gateway")
    spy = spy_on(service_bus)
    pub = Pub(sender, MOTION_COMMAND)
    settings = gateway.GatewaySettings(
        robot_id=robot_id, zenoh=zenoh_settings, port_url=f"socket://127.0.0.1:{follower.port}"
    )

    def send_valid(rnd: int) -> Callable[[], bool]:
        left_mps = round(0.01 * (rnd + 2), 3)  # a distinct speed per round, to find its frame
        pub.put(msgs.motion_command(pub.header(), left_wheel_mps=left_mps))
        return lambda: any(
            abs(f.left_wheel_mm_s - left_mps * 1000) < 1e-3 for f in motion_frames(follower)
        )

    try:
        with running(gateway.serve, settings, service_bus):
            wait_inboxes(spy, ("motion/command",))
            inbox = spy.inboxes["motion/command"]
            wait_subscribed(sender, inbox)
            # Commands before the follower's READY are dropped by design: send until one passes.
            wait_for(lambda: wait_quietly(send_valid(-1)), timeout_s=10)
            result = flood(sender, inbox, published(pub), send_valid)
    finally:
        follower.close()
    assert_accounted(result)


def test_leader_sensor_survives_a_flood_on_zero_force(make_bus, robot_id, zenoh_settings, sim):  # noqa: F811
    watcher, sender, service_bus = make_bus("watcher"), make_bus("operator"), make_bus("leader")
    spy = spy_on(service_bus)
    forces = watcher.subscribe(FORCE, capacity=200_000)
    status = watcher.subscribe(FORCE_STATUS)
    zero = Pub(sender, ZERO_FORCE)
    settings = leader_sensor.LeaderSensorSettings(
        robot_id=robot_id, zenoh=zenoh_settings, port=sim.url, status_period_s=0.05
    )
    statuses: list[DeviceStatus] = []
    requests = {"n": 0}

    def send_valid(_rnd: int) -> Callable[[], bool]:
        zero.put(ZeroRequest(header=zero.header(), samples=10))
        requests["n"] += 1
        n = requests["n"]
        return lambda: any(s.counters.get("zero_requests") == n for s in seen(status, statuses))

    with running(leader_sensor.serve, settings, service_bus):
        wait_inboxes(spy, ("operator/zero_force",))
        inbox = spy.inboxes["operator/zero_force"]
        wait_for(lambda: forces.poll() != [], timeout_s=10)  # streaming
        wait_subscribed(sender, inbox)
        result = flood(sender, inbox, ZeroRequest(header=zero.header()), send_valid)
        flowing = wait_for(lambda: forces.poll(), timeout_s=2)
        latest = [s for s in seen(status, statuses) if "invalid_bus_messages" in s.counters]
        wait_for(
            lambda: seen(status, statuses)[-1].counters.get("invalid_bus_messages") == inbox.invalid
        )
    assert_accounted(result)
    assert flowing and latest


# --------------------------------------------------------------------------- the recorder


def _recorded(directory: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for path in sorted(directory.glob("*.mcap")):
        with path.open("rb") as stream:
            for _s, channel, _m in make_reader(stream).iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _record_flood(make_bus, robot_id, zenoh_settings, tmp_path, payloads: list[bytes]):
    sender, service_bus = make_bus("flooder"), make_bus("recorder")
    settings = recorder.RecorderSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        sink=SinkParams(directory=tmp_path, chunk_max_age_ns=100_000_000),
    )
    encodings = (JSON, f"{JSON};ForceSample", f"{JSON};NoSuchModel", "text/plain", "zenoh/bytes")
    keys = [t.key(robot_id) for t in (FORCE, MOTION_COMMAND, ZERO_FORCE)] + [
        f"lfr/{robot_id}/made/up/key"
    ]
    probe_key = f"lfr/{robot_id}/probe"
    sent: dict[str, int] = {}
    with running(recorder.serve, settings, service_bus):
        wait_for(lambda: sender.put_raw(probe_key, b"p", JSON) or any(tmp_path.glob("*.mcap")))
        for i, payload in enumerate(payloads):
            key = keys[i % len(keys)]
            sender.put_raw(key, payload, encodings[i % len(encodings)], block=True)
            sent[key] = sent.get(key, 0) + 1
        pub = sender.publisher(FORCE)
        pub.put(published(pub))
        sent[FORCE.key(robot_id)] += 1
        want = sum(sent.values())
        wait_for(lambda: service_bus.counters()["received"] >= want, timeout_s=20)
        time.sleep(0.3)  # past a poll, so the last samples are written before stop
    return sent, _recorded(tmp_path), service_bus.counters()


def test_recorder_keeps_recording_through_a_flood(make_bus, robot_id, zenoh_settings, tmp_path):
    topics: tuple[Topic[Any], ...] = (FORCE, MOTION_COMMAND, ZERO_FORCE)
    payloads = [
        p
        for t in topics
        for p in malformed(t, valid_msg(t, msgs.header(source="flood")), FLOOD_COUNT // 3)
        if not p.startswith(b"[[[")
    ]
    sent, recorded, counters = _record_flood(make_bus, robot_id, zenoh_settings, tmp_path, payloads)
    assert counters["dropped"] == 0
    assert {k: recorded.get(k, 0) for k in sent} == sent


def test_recorder_survives_deeply_nested_json(make_bus, robot_id, zenoh_settings, tmp_path):
    sent, recorded, _ = _record_flood(
        make_bus, robot_id, zenoh_settings, tmp_path, [b"[" * 100_000 + b"]" * 100_000]
    )
    assert {k: recorded.get(k, 0) for k in sent} == sent
