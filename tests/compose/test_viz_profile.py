"""The viz profile under compose: the simulated pipeline seen in Foxglove's WebSocket protocol.

The sim profile's services and the viz container run; the host reaches the viz only on
127.0.0.1 (its published port, ``LFR_VIZ_PORT``). A Foxglove WebSocket client
(tests/foxglove_ws.py) connects there, subscribes to every advertised channel and validates
each message against its schema: the sim's keys, the follower's scene and transform, and the
behavior map.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from schemas.topics import ESTIMATE, FORCE, SIM_TRUTH
from services.viz.scene import BEHAVIOR_MAP_TOPIC, SCENE_TOPIC, TRANSFORM_TOPIC
from tests.compose.conftest import Compose
from tests.foxglove_ws import FoxgloveClient, foxglove_client
from tests.helpers import free_tcp_port

ROBOT = "r1"


@pytest.fixture
def viz_port(compose: Compose) -> Iterator[int]:
    port = free_tcp_port()
    compose.env["LFR_VIZ_PORT"] = str(port)
    try:
        compose.up(profiles=["sim", "viz"], timeout_s=180)  # every service of both profiles
        yield port
    finally:
        compose.env.pop("LFR_VIZ_PORT")


def test_the_port_is_published_on_loopback_only(compose: Compose, viz_port: int) -> None:
    published = compose.run("port", "viz", "8765").stdout.split()
    assert published == [f"127.0.0.1:{viz_port}"]


def test_foxglove_sees_the_sim_run(viz_port: int) -> None:
    client: FoxgloveClient
    wanted = {SIM_TRUTH.key(ROBOT), ESTIMATE.key(ROBOT), SCENE_TOPIC, TRANSFORM_TOPIC}
    wanted.add(BEHAVIOR_MAP_TOPIC)
    url = f"ws://127.0.0.1:{viz_port}"
    with foxglove_client(url, open_timeout_s=30, only=frozenset(wanted)) as client:
        assert client.server_info is not None
        assert client.server_info["name"] == f"lfr {ROBOT}"
        client.wait_for(lambda: wanted <= {r.topic for r in client.received}, timeout_s=60)
        # Every key is advertised, subscribed or not.
        client.wait_for(lambda: FORCE.key(ROBOT) in client.topics())
        # The scene comes in parts (ranges with each reading, the follower and the obstacles
        # with the truth): the first scene message may carry only one of them.
        client.wait_for(lambda: {"obstacles", "follower"} <= _scene_entities(client))
    topics = client.topics()
    assert topics[SIM_TRUTH.key(ROBOT)]["schemaName"] == "SimTruth"
    assert topics[SCENE_TOPIC]["schemaName"] == "foxglove.SceneUpdate"
    truth = client.on(SIM_TRUTH.key(ROBOT))[-1]
    stamp = truth.payload["header"]["stamp"]
    assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == truth.timestamp_ns
    assert {"obstacles", "follower"} <= _scene_entities(client)
    behaviors = {r.payload["behavior"] for r in client.on(BEHAVIOR_MAP_TOPIC)}
    assert behaviors  # the sim's estimates arrive as behavior-map points


def _scene_entities(client: FoxgloveClient) -> set[str]:
    """The ids of every entity the scene messages received so far carried."""
    return {e["id"] for r in client.on(SCENE_TOPIC) for e in r.payload["entities"]}
