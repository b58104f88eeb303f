"""Fixtures for loopback integration tests: a hub peer and buses connected to it."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator

import pytest

from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port, peer_settings


@pytest.fixture
def robot_id() -> str:
    """A unique robot prefix per test so concurrent tests never hear each other."""
    return "t" + uuid.uuid4().hex[:10]


@pytest.fixture
def hub_endpoint() -> Iterator[str]:
    """A peer listening on a free loopback port, which every test bus connects to."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), source="hub")
    try:
        yield endpoint
    finally:
        hub.close()


@pytest.fixture
def zenoh_settings(hub_endpoint: str) -> ZenohSettings:
    return peer_settings(hub_endpoint)


@pytest.fixture
def make_bus(zenoh_settings: ZenohSettings, robot_id: str) -> Iterator[Callable[[str], Bus]]:
    """``make_bus(source)`` opens a Bus on the test's robot prefix; all closed at teardown."""
    buses: list[Bus] = []

    def factory(source: str) -> Bus:
        bus = Bus.open(zenoh_settings, robot_id, source=source)
        buses.append(bus)
        return bus

    yield factory
    for bus in buses:
        bus.close()
