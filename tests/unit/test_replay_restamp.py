"""Re-stamping replayed payloads so live consumers take them as fresh."""

from __future__ import annotations

import json

from mcapkit.restamp import restamp


def test_header_and_named_stamps_move_together_and_nothing_else_does():
    payload = json.dumps(
        {
            "header": {"stamp_ns": 1_000, "seq": 7, "source": "gateway"},
            "force_stamp_ns": 900,
            "deadline_ns": 1_100,
            "step_length_stamp_ns": None,
            "fx_n": 3.0,
            "count_ns_like": 5,
        }
    ).encode()
    out = json.loads(restamp(payload, 10_000))
    assert out["header"] == {"stamp_ns": 11_000, "seq": 7, "source": "gateway"}
    assert (out["force_stamp_ns"], out["deadline_ns"]) == (10_900, 11_100)
    assert out["step_length_stamp_ns"] is None
    assert (out["fx_n"], out["count_ns_like"]) == (3.0, 5)


def test_payloads_that_are_not_json_objects_pass_unchanged():
    for payload in (b"{not json", b"[1, 2]", b"null", b"[" * 50_000, b"\xff\x00"):
        assert restamp(payload, 5) == payload
    assert json.loads(restamp(b'{"header": "x", "a": 1}', 5)) == {"header": "x", "a": 1}
