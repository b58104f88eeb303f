"""The topic registry: valid, unique, single-publisher keys bound to wire models."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import zenoh

from schemas.messages import MESSAGE_MODELS, DeviceStatus
from schemas.topics import TOPICS, Priority, Qos, alive_key, robot_prefix, topic_by_suffix
from services.common.bus import BLOCK_WAIT_BEFORE_CLOSE_US, Bus, zenoh_config
from services.common.settings import ZenohSettings


def test_every_key_is_a_valid_concrete_zenoh_key():
    for topic in TOPICS:
        key = topic.key("r1")
        assert str(zenoh.KeyExpr(key)) == key
        assert "*" not in key and "$" not in key and "@" not in key
        assert key == key.lower()


def test_keys_are_unique_and_each_has_one_publisher():
    suffixes = [t.suffix for t in TOPICS]
    assert len(suffixes) == len(set(suffixes))
    for topic in TOPICS:
        assert topic.publisher, topic.suffix


def test_registry_covers_every_model():
    assert {t.model for t in TOPICS} == set(MESSAGE_MODELS)


def test_default_prefix_and_lookup():
    assert topic_by_suffix("intention/estimate").key() == "lfr/r1/intention/estimate"
    assert alive_key("intention") == "lfr/r1/alive/intention"


@pytest.mark.parametrize("bad", ["R1", "r/1", "r*", "", "r 1"])
def test_robot_id_must_be_one_lowercase_chunk(bad):
    with pytest.raises(ValueError):
        robot_prefix(bad)


# --- QoS: the registry is the one home, docs/reliability.md says why -------------------------

_DOCS = Path(__file__).resolve().parents[2] / "docs" / "reliability.md"
_ROW = re.compile(r"^\| `([a-z0-9_/]+)` \| (\w+) \| (BLOCK|DROP) \| (yes|no) \| (.+) \|$")


def _documented_qos() -> dict[str, tuple[str, bool, bool]]:
    """The "QoS per key" table: key suffix → (priority name, block, express)."""
    text = _DOCS.read_text()
    section = text[text.index("## QoS per key") :]
    rows = {}
    for line in section.splitlines():
        if line.startswith("## ") and not line.startswith("## QoS per key"):
            break
        match = _ROW.match(line)
        if match:
            key, priority, cc, express, why = match.groups()
            assert why.strip(), key
            rows[key] = (priority, cc == "BLOCK", express == "yes")
    return rows


def test_every_topic_has_its_qos_and_the_docs_table_says_the_same():
    documented = _documented_qos()
    assert set(documented) == {t.suffix for t in TOPICS}
    for topic in TOPICS:
        assert isinstance(topic.qos, Qos) and isinstance(topic.qos.priority, Priority)
        qos = topic.qos
        assert documented[topic.suffix] == (qos.priority.name, qos.block, qos.express), topic


def test_the_no_drop_and_high_priority_sets_are_the_documented_ones():
    documented = _documented_qos()
    no_drop = {t.suffix for t in TOPICS if t.qos.block}
    assert no_drop == {k for k, (_p, block, _e) in documented.items() if block}
    assert {t.suffix for t in TOPICS if not t.qos.block} == {"leader/force", "sim/truth"}
    # The command goes first; every status is BLOCK and above bulk data.
    assert topic_by_suffix("motion/command").qos.priority is Priority.REAL_TIME
    assert min(TOPICS, key=lambda t: t.qos.priority).suffix == "motion/command"
    for topic in TOPICS:
        if topic.model is DeviceStatus:
            assert topic.qos.block and topic.qos.priority <= Priority.INTERACTIVE_HIGH


def test_priorities_are_zenohs_own_and_blocking_overrides_only_congestion_control():
    for priority in Priority:
        assert int(getattr(zenoh.Priority, priority.name)) == priority.value
    force = topic_by_suffix("leader/force").qos
    assert force.blocking() == Qos(force.priority, block=True, express=force.express)


def test_the_bus_declares_each_publisher_with_its_topics_qos():
    bus = Bus.open(ZenohSettings(mode="peer", connect=(), listen=("tcp/127.0.0.1:0",)))
    try:
        for topic in TOPICS:
            declared = bus.publisher(topic)._zpub
            assert declared.priority == getattr(zenoh.Priority, topic.qos.priority.name)
            cc = zenoh.CongestionControl.BLOCK if topic.qos.block else zenoh.CongestionControl.DROP
            assert declared.congestion_control == cc, topic.suffix
        forced = bus.publisher(TOPICS[0], qos=TOPICS[0].qos.blocking())._zpub
        assert forced.congestion_control == zenoh.CongestionControl.BLOCK
    finally:
        bus.close()


def test_every_session_bounds_how_long_a_blocked_put_waits():
    config = zenoh_config(ZenohSettings())
    key = "transport/link/tx/queue/congestion_control/block/wait_before_close"
    assert json.loads(config.get_json(key)) == BLOCK_WAIT_BEFORE_CLOSE_US
    assert BLOCK_WAIT_BEFORE_CLOSE_US < 5_000_000  # tighter than zenoh's 5 s default
