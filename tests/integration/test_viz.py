"""The viz service on loopback zenoh, seen by a Foxglove WebSocket client.

Sim-like messages (the follower's truth, its ranges, an estimate, a force sample) go on the
bus; the client connects as the Foxglove app would, subscribes to every channel the server
advertises and validates each message against its channel's schema (tests/foxglove_ws.py).
The stamps are near 1.8e18 with an odd nanosecond, which a double cannot hold: on the
Foxglove side they must be exact, as the frame's u64 and as ``{sec, nsec}``.
"""

from __future__ import annotations

import json
import math
import socket
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from schemas.messages import (
    Behavior,
    ForceSample,
    Header,
    IntentionEstimate,
    ObstaclePose,
    RangeReadings,
    SimTruth,
)
from schemas.topics import ESTIMATE, FORCE, RANGES, SIM_TRUTH
from services.common.bus import Bus
from services.common.runner import EXIT_DEVICE, run_service
from services.common.settings import ZenohSettings
from services.viz.scene import BEHAVIOR_MAP_TOPIC, SCENE_TOPIC, TRANSFORM_TOPIC
from services.viz.service import VizSettings, serve
from tests import messages as msgs
from tests.foxglove_ws import FoxgloveClient, Received, foxglove_client
from tests.helpers import free_tcp_port, running

STAMP_NS = 1_800_000_000_123_456_789  # float(STAMP_NS) != STAMP_NS
PERIOD_S = 0.05


def truth(header: Header) -> SimTruth:
    return msgs.sim_truth(
        header,
        x_m=1.5,
        y_m=-0.5,
        heading_rad=math.pi / 2,
        left_wheel_mps=0.1,
        right_wheel_mps=0.1,
        nearest_obstacle_m=0.4,
        last_command_age_s=0.02,
        commands_received=10,
        obstacles=(
            ObstaclePose(kind="box", x_m=2.5, y_m=-0.5, radius_m=0.3),
            ObstaclePose(kind="mover", x_m=0.0, y_m=1.0, radius_m=0.2),
        ),
    )


def ranges(header: Header) -> RangeReadings:
    front, back = msgs.range_reading("front", 0.8), msgs.range_reading("back", None)
    return msgs.range_readings(header, sensors=(front, back))


def estimate(header: Header) -> IntentionEstimate:
    return msgs.intention_estimate(
        header,
        movement=0.6,
        arm=-0.2,
        risk=0.1,
        movement_corrected=0.55,
        arm_corrected=-0.1,
        risk_corrected=0.2,
        raw_behavior=Behavior.AVOID_DURING_MOVEMENT,
        force_stamp_ns=STAMP_NS - 7,
        obstacle_stamp_ns=STAMP_NS - 11,
        oldest_input_age_s=0.01,
    )


def force(header: Header) -> ForceSample:
    return msgs.force_sample(header, fx_n=1.0, fz_n=-2.0)


@pytest.fixture
def publishing(make_bus: Callable[[str], Bus]) -> Iterator[None]:
    """Each message every PERIOD_S, stamped STAMP_NS, as the simulators and services would."""
    bus = make_bus("sim")
    pubs = [
        (bus.publisher(t), make)
        for t, make in ((SIM_TRUTH, truth), (RANGES, ranges), (ESTIMATE, estimate), (FORCE, force))
    ]
    stop = threading.Event()

    def loop() -> None:
        while not stop.wait(PERIOD_S):
            for pub, make in pubs:
                pub.put(make(pub.header(stamp_ns=STAMP_NS)))

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    yield
    stop.set()
    thread.join(5)


@pytest.fixture
def client(
    make_bus: Callable[[str], Bus], robot_id: str, zenoh_settings: ZenohSettings
) -> Iterator[FoxgloveClient]:
    port = free_tcp_port()
    settings = VizSettings(robot_id=robot_id, zenoh=zenoh_settings, port=port)
    with running(serve, settings, make_bus("viz")), foxglove_client(f"ws://127.0.0.1:{port}") as c:
        yield c


def first(client: FoxgloveClient, topic: str) -> Received:
    found: list[Received] = client.wait_for(lambda: client.on(topic))
    return found[0]


EXACT = {"sec": 1_800_000_000, "nsec": 123_456_789}


def test_server_info_and_the_derived_channels_at_connect(client: FoxgloveClient) -> None:
    assert client.server_info is not None
    assert client.server_info["name"].startswith("lfr ")
    client.wait_for(lambda: len(client.channels) >= 3)
    names = {t: c["schemaName"] for t, c in client.topics().items()}
    assert names[SCENE_TOPIC] == "foxglove.SceneUpdate"
    assert names[TRANSFORM_TOPIC] == "foxglove.FrameTransform"
    assert names[BEHAVIOR_MAP_TOPIC] == "lfr.viz.BehaviorMap"


def test_every_key_is_a_channel_with_its_schema_and_exact_times(
    client: FoxgloveClient, publishing: None, robot_id: str
) -> None:
    key = ESTIMATE.key(robot_id)
    got = first(client, key)
    channel = client.topics()[key]
    assert channel["schemaName"] == "IntentionEstimate"
    assert "stamp" in channel["schema"] and "stamp_ns" not in channel["schema"]
    assert got.timestamp_ns == STAMP_NS
    assert got.payload["header"]["stamp"] == EXACT
    assert got.payload["force_stamp"] == {"sec": 1_800_000_000, "nsec": 123_456_782}
    assert got.payload["step_length_stamp"] is None
    assert got.payload["behavior"] == "move"
    force_got = first(client, FORCE.key(robot_id))
    assert force_got.payload["fz_n"] == -2.0
    assert client.topics()[FORCE.key(robot_id)]["schemaName"] == "ForceSample"


def test_the_follower_in_its_world(client: FoxgloveClient, publishing: None, robot_id: str) -> None:
    tf = first(client, TRANSFORM_TOPIC).payload
    assert tf["timestamp"] == EXACT
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "follower")
    assert tf["translation"] == {"x": 1.5, "y": -0.5, "z": 0.0}
    assert tf["rotation"]["z"] == pytest.approx(math.sin(math.pi / 4))
    assert tf["rotation"]["w"] == pytest.approx(math.cos(math.pi / 4))

    def entities() -> dict[str, dict[str, Any]]:
        return {e["id"]: e for r in client.on(SCENE_TOPIC) for e in r.payload["entities"]}

    found = client.wait_for(lambda: {"obstacles", "follower", "ranges"} <= set(entities()))
    assert found
    scene = entities()
    obstacles = scene["obstacles"]
    assert obstacles["frame_id"] == "world"
    assert [c["pose"]["position"]["x"] for c in obstacles["cylinders"]] == [2.5, 0.0]
    assert obstacles["cylinders"][0]["size"]["x"] == pytest.approx(0.6)
    body = scene["follower"]
    assert body["frame_id"] == "follower" and body["timestamp"] == EXACT
    assert body["cubes"][0]["size"]["x"] == pytest.approx(0.25)  # depth along the heading
    assert len(body["lines"]) == 4  # one cone per sensor
    shown = scene["ranges"]
    assert [t["text"] for t in shown["texts"]] == ["front 0.80 m"]  # back: out of range
    ray = shown["lines"][0]["points"]
    assert ray[0]["x"] == pytest.approx(0.125) and ray[1]["x"] == pytest.approx(0.925)


def test_the_behavior_map_channel(client: FoxgloveClient, publishing: None) -> None:
    point = first(client, BEHAVIOR_MAP_TOPIC)
    assert point.timestamp_ns == STAMP_NS
    assert point.payload == {
        "timestamp": EXACT,
        "movement": 0.6,
        "arm": -0.2,
        "risk": 0.1,
        "movement_corrected": 0.55,
        "arm_corrected": -0.1,
        "risk_corrected": 0.2,
        "behavior": "move",
        "behavior_code": 0,
        "raw_behavior": "avoid_during_movement",
        "raw_behavior_code": 1,
        "stale": False,
    }


def test_a_port_in_use_is_a_device_exit(
    hub_endpoint: str, robot_id: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        monkeypatch.setenv("VIZ_PORT", str(taken.getsockname()[1]))
        monkeypatch.setenv("VIZ_ROBOT_ID", robot_id)
        monkeypatch.setenv("VIZ_ZENOH__CONNECT", json.dumps([hub_endpoint]))
        assert run_service("viz", VizSettings, serve, argv=[]) == EXIT_DEVICE
