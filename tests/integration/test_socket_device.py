"""The simulators' serial-over-TCP end: one client, newest wins, reads, lossy and whole writes."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

from services.common.socket_device import SocketDevice


def _until(cond: Callable[[], object], timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.005)
    raise AssertionError("condition not met in time")


def test_newest_client_wins_and_bytes_go_both_ways() -> None:
    drops: list[int] = []
    dev = SocketDevice("127.0.0.1", 0, on_drop=lambda: drops.append(1))
    try:
        assert dev.url == f"socket://127.0.0.1:{dev.port}" and not dev.accept()
        first = socket.create_connection(("127.0.0.1", dev.port))
        _until(dev.accept)
        first.sendall(b"hello")
        got = bytearray()

        def hello() -> bool:
            got.extend(dev.read())
            return bytes(got) == b"hello"

        _until(hello)
        dev.write(b"back")
        assert first.recv(16) == b"back"
        second = socket.create_connection(("127.0.0.1", dev.port))
        _until(dev.accept)
        assert dev.connections == 2 and drops == [1]  # the first was replaced
        assert first.recv(16) == b""  # ... and closed
        second.close()
        _until(lambda: dev.read() == b"" and dev.client is None)
        assert drops == [1, 1]
        first.close()
    finally:
        dev.close()


def test_read_is_bounded_and_lossy_writes_drop_what_does_not_fit() -> None:
    dev = SocketDevice("127.0.0.1", 0)
    try:
        host = socket.create_connection(("127.0.0.1", dev.port))
        host.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        _until(dev.accept)
        host.sendall(b"x" * 100_000)
        time.sleep(0.05)
        assert 0 < len(dev.read(max_bytes=8192)) < 100_000  # the rest waits in TCP
        for _ in range(200):  # the host never reads: the socket buffers fill up
            dev.write(b"y" * 65_536)
        assert dev.tx_dropped > 0 and dev.client is not None
        host.close()
    finally:
        dev.close()


def test_wait_reports_the_callers_own_sockets() -> None:
    dev = SocketDevice("127.0.0.1", 0, lossy=False)
    a, b = socket.socketpair()
    try:
        assert dev.wait(0.01, [a]) == []
        b.sendall(b"!")
        assert dev.wait(1.0, [a]) == [a]
    finally:
        a.close()
        b.close()
        dev.close()
