"""A test client of the Foxglove WebSocket protocol, on the ``websockets`` package.

It speaks the protocol as documented (foxglove/ws-protocol, docs/spec.md): the server sends
``serverInfo`` on connect and ``advertise`` for its channels (id, topic, encoding, schemaName,
schema, schemaEncoding), the client sends ``subscribe`` with ``{id, channelId}`` pairs, and
each message arrives as a binary frame: opcode 0x01, u32 subscription id, u64 timestamp [ns],
payload (all little-endian). The SDK's server names this protocol ``foxglove.sdk.v1`` (the
same messages as ``foxglove.websocket.v1``, whose name it no longer accepts); the client
offers both, as the Foxglove app does.

Every channel it sees must be a JSON channel with a JSON Schema of ``"type": "object"`` whose
``$ref`` s are internal, and every message it receives is validated against its channel's
schema on arrival (jsonschema), so a test that received a message knows it is valid.
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import jsonschema
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")  # opcode, subscription id, timestamp


@dataclass(frozen=True)
class Received:
    topic: str
    timestamp_ns: int  # the binary frame's u64, exact
    payload: dict[str, Any]


def _refs(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "$ref":
                yield value
            else:
                yield from _refs(value)
    elif isinstance(node, list):
        for item in node:
            yield from _refs(item)


def check_channel(channel: dict[str, Any]) -> dict[str, Any]:
    """The channel's parsed schema, after checking what the protocol asks of a JSON channel."""
    assert channel["encoding"] == "json", channel
    assert channel["schemaEncoding"] == "jsonschema", channel
    schema: dict[str, Any] = json.loads(channel["schema"])
    assert schema["type"] == "object", channel["topic"]
    assert all(ref.startswith("#/$defs/") for ref in _refs(schema)), channel["topic"]
    assert schema.get("title", channel["schemaName"]) == channel["schemaName"]
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


@dataclass
class FoxgloveClient:
    """A connected client: what the server said, and every message received, validated."""

    ws: ClientConnection
    server_info: dict[str, Any] | None = None
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)  # by channel id
    validators: dict[int, jsonschema.Draft202012Validator] = field(default_factory=dict)
    received: list[Received] = field(default_factory=list)
    # Subscribe to each channel as it is advertised: all, or those of these topics (a Python
    # client validating 1.2 kHz of force samples falls behind on a loaded host).
    only: frozenset[str] | None = None
    _subscriptions: dict[int, int] = field(default_factory=dict)  # subscription → channel

    def topics(self) -> dict[str, dict[str, Any]]:
        return {c["topic"]: c for c in self.channels.values()}

    def subscribe(self, channel_ids: list[int]) -> None:
        pairs = []
        for channel_id in channel_ids:
            sub_id = len(self._subscriptions)
            self._subscriptions[sub_id] = channel_id
            pairs.append({"id": sub_id, "channelId": channel_id})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": pairs}))

    def _on_text(self, message: dict[str, Any]) -> None:
        if message["op"] == "serverInfo":
            self.server_info = message
        elif message["op"] == "advertise":
            new = [c for c in message["channels"] if c["id"] not in self.channels]
            for channel in new:
                self.validators[channel["id"]] = jsonschema.Draft202012Validator(
                    check_channel(channel)
                )
                self.channels[channel["id"]] = channel
            wanted = [c["id"] for c in new if self.only is None or c["topic"] in self.only]
            if wanted:
                self.subscribe(wanted)

    def _on_binary(self, frame: bytes) -> None:
        opcode, sub_id, timestamp_ns = _HEADER.unpack_from(frame)
        assert opcode == MESSAGE_DATA, opcode
        channel_id = self._subscriptions[sub_id]
        payload = json.loads(frame[_HEADER.size :])
        self.validators[channel_id].validate(payload)
        self.received.append(Received(self.channels[channel_id]["topic"], timestamp_ns, payload))

    def pump(self, timeout_s: float) -> None:
        """Handle what arrives within ``timeout_s``."""
        try:
            frame = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return
        if isinstance(frame, bytes):
            self._on_binary(frame)
        else:
            self._on_text(json.loads(frame))

    def wait_for(self, predicate: Callable[[], Any], timeout_s: float = 10.0) -> Any:
        """Pump until ``predicate()`` is truthy; fail after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = predicate()
            if found:
                return found
            self.pump(0.05)
        raise AssertionError(f"not seen within {timeout_s} s; channels: {sorted(self.topics())}")

    def on(self, topic: str) -> list[Received]:
        return [r for r in self.received if r.topic == topic]


@contextmanager
def foxglove_client(
    url: str, open_timeout_s: float = 10.0, only: frozenset[str] | None = None
) -> Iterator[FoxgloveClient]:
    """Connect (retrying while the server starts) and wait for its serverInfo."""
    deadline = time.monotonic() + open_timeout_s
    while True:
        try:
            # No keepalive pings: the server answers them, but behind the data it has queued
            # for us, which on a loaded host can take longer than any ping timeout.
            ws = connect(
                url,
                subprotocols=list(SUBPROTOCOLS),  # type: ignore[arg-type]
                open_timeout=2.0,
                close_timeout=1.0,
                ping_interval=None,
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    with ws:
        assert ws.subprotocol in SUBPROTOCOLS
        client = FoxgloveClient(ws, only=only)
        client.wait_for(lambda: client.server_info)
        yield client
