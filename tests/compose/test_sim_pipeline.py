"""The sim profile under compose: every service's messages flow and match their JSON Schemas,
and killing a container on the command path stops the simulated follower's wheels.

The test process joins the bus as a Zenoh client of the router's published loopback port,
like an external check would (``lfr/r1/**``).
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, RawSample
from services.common.settings import ZenohSettings
from tests.compose.conftest import Compose

SCHEMAS = Path(__file__).resolve().parents[2] / "schemas" / "json"
ROBOT = "r1"
PIPELINE_KEYS = (
    "leader/force",
    "leader/force_status",
    "leader/step_length",
    "leader/camera_status",
    "follower/ranges",
    "follower/obstacle",
    "follower/state",
    "follower/link",
    "intention/estimate",
    "motion/command",
    "sim/truth",
)
SERVICES = (
    "intention",
    "motion",
    "sim_leptrino",
    "sim_follower",
    "leader_sensor",
    "vision",
    "gateway",
)
WATCHDOG_S = 0.25
# Observation slack: one world step (100 Hz) plus one sim/truth period (100 Hz in compose).
SLACK_S = 0.02


@pytest.fixture
def sim(compose: Compose) -> Iterator[Bus]:
    compose.up(profiles=["sim"], timeout_s=120)
    endpoint = f"tcp/127.0.0.1:{compose.port('router', 7447)}"
    bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), ROBOT, "compose-test")
    try:
        yield bus
    finally:
        bus.close()


def _collect(bus: Bus, seconds: float) -> dict[str, list[RawSample]]:
    inbox = bus.subscribe_raw(f"lfr/{ROBOT}/**", capacity=1_000_000)
    by_key: dict[str, list[RawSample]] = defaultdict(list)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.wait(0.5)
        for sample in inbox.poll():
            by_key[sample.key.removeprefix(f"lfr/{ROBOT}/")].append(sample)
    return by_key


def _schema(name: str) -> dict[str, Any]:
    schema: dict[str, Any] = json.loads((SCHEMAS / f"{name}.json").read_text())
    return schema


def test_sim_profile_messages_flow_and_validate(sim: Bus, compose: Compose) -> None:
    by_key = _collect(sim, 20.0)
    missing = [k for k in PIPELINE_KEYS if not by_key.get(k)]
    assert not missing, f"no messages on {missing}; got {sorted(by_key)}\n{compose.logs()}"
    for key in PIPELINE_KEYS:
        samples = by_key[key]
        schema_name = samples[0].encoding.split(";", 1)[1]
        validator = jsonschema.Draft202012Validator(_schema(schema_name))
        for sample in samples[:: max(1, len(samples) // 50)]:
            assert sample.encoding == f"application/json;{schema_name}"
            validator.validate(json.loads(sample.payload))
    # The force sensor streams at its 1.2 kHz rate through the real driver.
    assert len(by_key["leader/force"]) > 20.0 * 1200 * 0.5
    # Once inputs flow the estimator is fresh, not stale.
    estimates = [json.loads(s.payload) for s in by_key["intention/estimate"]]
    assert any(not e["stale"] for e in estimates), estimates[-3:]
    alive = {
        str(r.ok.key_expr).rsplit("/", 1)[1]
        for r in sim.session.liveliness().get(f"lfr/{ROBOT}/alive/*", timeout=5.0)
        if r.ok is not None
    }
    assert set(SERVICES) <= alive, f"liveliness tokens: {sorted(alive)}"


def _moving(truth: SimTruth) -> bool:
    return abs(truth.left_wheel_mps) + abs(truth.right_wheel_mps) > 0.02


def _poll_for(inbox, seconds: float, bus: Bus) -> list[SimTruth]:
    out: list[SimTruth] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.wait(0.1)
        out += [r.msg for r in inbox.poll()]
    return out


def _wait_until_moving(inbox, bus: Bus, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        bus.wait(0.1)
        if any(_moving(r.msg) for r in inbox.poll()):
            return
    raise AssertionError("the simulated follower never moved in the sim scenario")


@pytest.mark.parametrize("victim", ["motion", "gateway"])
def test_killing_the_command_path_stops_the_wheels(sim: Bus, compose: Compose, victim: str) -> None:
    inbox = sim.subscribe(SIM_TRUTH, capacity=100_000)
    _wait_until_moving(inbox, sim)
    compose.kill(victim)
    # (truth, its command age) for every truth that has one
    truths = [
        (t, t.last_command_age_s)
        for t in _poll_for(inbox, 3.0, sim)
        if t.last_command_age_s is not None
    ]
    assert truths, "no ground truth after the kill"
    # Every observation with no valid command for longer than the watchdog (plus the
    # observation slack) must show the wheels stopped.
    late = [(t, age) for t, age in truths if age > WATCHDOG_S + SLACK_S]
    assert late, "commands kept arriving after the kill"
    rolling = [age for t, age in late if _moving(t)]
    assert not rolling, f"wheels still turning {rolling[0]:.3f} s after the last command"
    # Stop time: from the last valid command the follower received to the first still
    # observation after it.
    last_command_ns = max(t.header.stamp_ns - round(age * 1e9) for t, age in truths)
    still = [t for t, _ in truths if t.header.stamp_ns > last_command_ns and not _moving(t)]
    first_stop = (min(t.header.stamp_ns for t in still) - last_command_ns) / 1e9
    print(
        f"\n{victim} killed: wheels stopped {first_stop * 1000:.0f} ms after the last valid command"
    )
