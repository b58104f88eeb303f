"""The topic registry: valid, unique, single-publisher keys bound to wire models."""

from __future__ import annotations

import pytest
import zenoh

from schemas.messages import MESSAGE_MODELS
from schemas.topics import TOPICS, alive_key, robot_prefix, topic_by_suffix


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
