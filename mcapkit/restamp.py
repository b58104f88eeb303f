"""Moving a recorded payload's time stamps, so a replayed recording reads as fresh."""

from __future__ import annotations

import json


def restamp(payload: bytes, shift_ns: int) -> bytes:
    """The payload with its time stamps moved ``shift_ns`` later.

    Live consumers judge inputs by their age, so a recording replayed into a live pipeline
    must carry stamps of now: ``header.stamp_ns`` and every top-level ``*_stamp_ns`` and
    ``deadline_ns`` integer move together, keeping their recorded spacing. A payload that is
    not a JSON object (the recorder keeps malformed ones) passes through unchanged.
    """
    try:
        message = json.loads(payload)
    except (ValueError, RecursionError):
        return payload
    if not isinstance(message, dict):
        return payload
    header = message.get("header")
    if isinstance(header, dict):
        _shift(header, "stamp_ns", shift_ns)
    for name in [k for k in message if k.endswith("_stamp_ns") or k == "deadline_ns"]:
        _shift(message, name, shift_ns)
    return json.dumps(message, separators=(",", ":")).encode()


def _shift(record: dict[str, object], name: str, shift_ns: int) -> None:
    value = record.get(name)
    if isinstance(value, int) and not isinstance(value, bool):
        record[name] = value + shift_ns
