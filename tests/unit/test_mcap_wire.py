"""Recorder wire helpers: schema names from encodings, header stamps, metadata flattening."""

from __future__ import annotations

import json

from mcapkit.wire import Stamp, flatten, schema_name, stamp


def test_schema_name_from_the_zenoh_encoding() -> None:
    assert schema_name("application/json;ForceSample") == "ForceSample"
    assert schema_name("application/json") is None
    assert schema_name("application/json;") is None
    assert schema_name("text/plain;ForceSample") is None


def test_stamp_reads_the_header_and_falls_back_to_receive_time() -> None:
    good = json.dumps({"header": {"stamp_ns": 12, "seq": 3, "source": "x"}, "v": 1}).encode()
    assert stamp(good, 99) == Stamp(12, 3, from_header=True)
    for bad in (
        b"{not json",
        b"[]",
        b'{"header": 3}',
        b'{"header": {"seq": 1}}',
        b'{"header": {"stamp_ns": -5, "seq": 1}}',
        b'{"header": {"stamp_ns": true, "seq": 1}}',
        b"\xff\xfe",
    ):
        assert stamp(bad, 99) == Stamp(99, 0, from_header=False), bad


def test_flatten_nested_settings() -> None:
    nested = {
        "robot_id": "r1",
        "zenoh": {"connect": ["tcp/a:1"], "mode": "peer"},
        "rate": 5.0,
        "x": None,
    }
    assert flatten(nested) == {
        "robot_id": "r1",
        "zenoh.connect": '["tcp/a:1"]',
        "zenoh.mode": "peer",
        "rate": "5.0",
        "x": "null",
    }
