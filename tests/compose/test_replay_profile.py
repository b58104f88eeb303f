"""The replay profile under compose: a shipped recording (recordings/, mounted read-only at
/app/shipped-recordings) replayed into the live intention service.

``LFR_REPLAY_DIR=/app/shipped-recordings LFR_REPLAY_FILE=scenario3_obstacle.mcap`` selects it;
the replay service republishes the recording's leader and follower keys, their stamps moved to
the replay time, and the live intention service, a core service, answers on
intention/estimate. The test joins the bus as a Zenoh client of the router's published
loopback port.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.compose.conftest import Compose

ROBOT = "r1"
NAME = "scenario3_obstacle"
SHIPPED = Path(__file__).resolve().parents[2] / "recordings" / f"{NAME}.mcap"
LISTEN_S = 10.0  # the replay's own start-up (imports, zenoh) is in the first seconds


def recorded_force_seqs() -> set[int]:
    with SHIPPED.open("rb") as stream:
        reader = make_reader(stream)
        return {
            json.loads(message.data)["header"]["seq"]
            for _, _, message in reader.iter_messages(topics=[f"lfr/{ROBOT}/leader/force"])
        }


REPLAY_ENV = {
    "LFR_REPLAY_DIR": "/app/shipped-recordings",
    "LFR_REPLAY_FILE": f"{NAME}.mcap",
    "LFR_REPLAY_LOOP": "true",  # keeps playing however long the rest takes to come up
}


@pytest.fixture
def replaying(compose: Compose) -> Iterator[Bus]:
    compose.env.update(REPLAY_ENV)
    try:
        compose.up("router", "intention", "motion", profiles=["replay"], timeout_s=120)
        endpoint = f"tcp/127.0.0.1:{compose.port('router', 7447)}"
        bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), ROBOT, "compose-test")
        try:
            compose.run("up", "-d", "replay")  # no health wait: a replay may end before a check
            yield bus
        finally:
            bus.close()
    finally:
        for key in REPLAY_ENV:
            compose.env.pop(key)


def listen(bus: Bus, seconds: float) -> dict[str, list[dict[str, Any]]]:
    inbox = bus.subscribe_raw(f"lfr/{ROBOT}/**", capacity=1_000_000)
    by_key: dict[str, list[dict[str, Any]]] = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.wait(0.5)
        for sample in inbox.poll():
            key = sample.key.removeprefix(f"lfr/{ROBOT}/")
            by_key.setdefault(key, []).append(json.loads(sample.payload))
    return by_key


def test_shipped_recording_replayed_into_the_live_intention_service(replaying: Bus) -> None:
    seen = listen(replaying, LISTEN_S)
    # The replay plays the recording's inputs, and only those (REPLAY_KEYS).
    assert {"leader/force", "leader/step_length", "follower/obstacle"} <= set(seen)
    assert "sim/truth" not in seen
    forces = seen["leader/force"]
    assert {m["header"]["seq"] for m in forces} <= recorded_force_seqs()
    # Re-stamped to the replay time: fresh, not the recording's hour.
    newest_s = max(m["header"]["stamp_ns"] for m in forces) / 1e9
    assert abs(time.time() - newest_s) < LISTEN_S + 5.0
    # The live service answers at its 5 Hz from the replayed inputs: the force its estimates
    # name is one of the replayed samples.
    estimates = seen["intention/estimate"]
    assert len(estimates) >= 0.6 * 5 * LISTEN_S
    assert all(e["header"]["source"] == "intention" for e in estimates)
    named = [e["force_stamp_ns"] for e in estimates if e["force_stamp_ns"] is not None]
    assert named and set(named) <= {m["header"]["stamp_ns"] for m in forces}


def test_replayed_estimates_are_fresh_and_follow_the_recording(replaying: Bus) -> None:
    estimates = listen(replaying, LISTEN_S)["intention/estimate"]
    fresh = [e for e in estimates if not e["stale"]]
    assert len(fresh) >= 0.6 * len(estimates)
    assert {"move", "avoid_during_movement"} & {e["behavior"] for e in fresh}
