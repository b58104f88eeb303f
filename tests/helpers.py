"""Shared test helpers: real Zenoh sessions on loopback, services run in threads, waiting."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from services.common.bus import Bus
from services.common.settings import ZenohSettings


def free_tcp_port() -> int:
    """A loopback TCP port nobody listens on right now (for the tests and the benches)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def peer_settings(hub_endpoint: str) -> ZenohSettings:
    """Peer mode on loopback, connecting to the test's hub, no multicast."""
    return ZenohSettings(mode="peer", connect=(hub_endpoint,), listen=("tcp/127.0.0.1:0",))


def wait_for(predicate: Callable[[], Any], timeout_s: float = 5.0, period_s: float = 0.01) -> Any:
    """Poll ``predicate`` until it returns something truthy; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period_s)
    raise AssertionError(f"condition not met within {timeout_s} s")


@contextmanager
def running(serve: Callable[..., None], settings: Any, bus: Bus) -> Iterator[threading.Event]:
    """Run a service's ``serve(settings, bus, stop)`` in a thread for the block's duration."""
    stop = threading.Event()
    errors: list[BaseException] = []

    def target() -> None:
        try:
            serve(settings, bus, stop)
        except BaseException as exc:
            errors.append(exc)
            raise

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    try:
        yield stop
    finally:
        stop.set()
        thread.join(timeout=10)
    assert not thread.is_alive(), "service did not stop within 10 s of its stop event"
    if errors:
        raise errors[0]


def write_open_world(directory: Path) -> Path:
    """A scenario with the operator standing and one wall 50 m away: nothing in ToF range."""
    scenario = {
        "name": "open",
        "segments": [
            {
                "label": "stop",
                "duration_s": 60.0,
                "intention": "stop",
                "force_n": [0, 0, 0],
                "step_length_mm": 100.0,
            }
        ],
        "world": {"walls": [{"x0_m": 50, "y0_m": -50, "x1_m": 50, "y1_m": 50}]},
    }
    path = directory / "open.yaml"
    path.write_text(yaml.safe_dump(scenario))
    return path
