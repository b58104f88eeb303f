"""What the recorder reads off a raw Zenoh sample, and the metadata it writes.

- Schema name: publishers declare the encoding ``application/json;<SchemaName>`` (zenoh
  ``Encoding.APPLICATION_JSON.with_schema``, services/common/bus.py); the part after ``;`` names
  the pydantic model, hence the JSON Schema of the channel.
- Publish time and sequence: every wire message carries ``header: {stamp_ns [ns], seq}``
  (schemas/messages.py). A payload without a readable header is still recorded as it came, with
  publish time = receive time and sequence 0, and is counted as unstamped.
- Metadata: MCAP metadata records map str → str, so nested settings are flattened to dotted keys
  with JSON-encoded leaf values (``zenoh.connect`` → ``["tcp/127.0.0.1:7447"]``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

JSON_ENCODING = "application/json"


@dataclass(frozen=True)
class Stamp:
    """Header time and sequence of one payload, or the receive-time fallback."""

    publish_time_ns: int
    sequence: int
    from_header: bool


def schema_name(encoding: str) -> str | None:
    """``application/json;ForceSample`` → ``ForceSample``; None for other or bare encodings."""
    media_type, _, schema = encoding.partition(";")
    if media_type.strip() != JSON_ENCODING or not schema.strip():
        return None
    return schema.strip()


def stamp(payload: bytes, recv_ns: int) -> Stamp:
    """The payload's ``header.stamp_ns`` and ``header.seq``; receive time and 0 if absent."""
    try:
        header = json.loads(payload).get("header")
        stamp_ns, seq = header["stamp_ns"], header["seq"]
    except (ValueError, AttributeError, TypeError, KeyError, RecursionError):
        # RecursionError: deeply nested JSON ('[' * 100_000) exhausts the stdlib parser.
        return Stamp(recv_ns, 0, from_header=False)
    if not _is_uint(stamp_ns) or not _is_uint(seq):
        return Stamp(recv_ns, 0, from_header=False)
    return Stamp(stamp_ns, seq, from_header=True)


def _is_uint(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**64


def flatten(record: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested settings → ``{"a.b": json(leaf)}``; strings stay unquoted for readability."""
    flat: dict[str, str] = {}
    for key, value in record.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value if isinstance(value, str) else json.dumps(value, default=str)
    return flat
