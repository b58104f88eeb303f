"""A simulated serial device's end of the line: one TCP port, one client, newest wins.

The drivers open a simulator exactly as they open hardware, through pyserial's
``socket://host:port`` URL; this is the simulator's side of that socket (sim_leptrino,
sim_follower). Everything is non-blocking, so a simulator's own loop sets the pace:

* :meth:`SocketDevice.accept` takes a waiting connection; a newer one replaces the current
  client, as re-plugging a USB cable (or a second ``open`` of a Mega's port) would.
* :meth:`SocketDevice.read` returns what the client sent (at most ``max_bytes``, so a host
  flooding the port cannot hold the loop); a closed client is dropped.
* :meth:`SocketDevice.write` sends or drops: with ``lossy`` (a UART with a small buffer) bytes
  that do not fit the socket's buffer are lost and counted in ``tx_dropped``; otherwise the
  write waits until the client took them all.

``on_drop`` is called whenever the client goes (replaced, closed, or a failed send), so the
device model can return to its power-on state.
"""

from __future__ import annotations

import logging
import select
import socket
from collections.abc import Callable, Sequence

log = logging.getLogger("lfr.socket_device")
RECV_CHUNK = 4096


class SocketDevice:
    """A listening socket and at most one client."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        lossy: bool = True,
        on_drop: Callable[[], None] | None = None,
    ) -> None:
        """Listen on ``host:port`` (0: any free port); raises OSError when it cannot."""
        self.listener = socket.create_server((host, port), reuse_port=False)
        self.listener.setblocking(False)
        self.host = host
        self.lossy = lossy
        self.on_drop = on_drop
        self.client: socket.socket | None = None
        self.connections = 0
        self.tx_dropped = 0  # lossy writes that did not fit whole

    @property
    def port(self) -> int:
        return int(self.listener.getsockname()[1])

    @property
    def url(self) -> str:
        """The pyserial URL a driver opens."""
        return f"socket://{self.host}:{self.port}"

    def wait(self, timeout_s: float, others: Sequence[socket.socket] = ()) -> list[socket.socket]:
        """Sleep until a connection or client bytes arrive, or ``timeout_s``; the ``others``
        that became readable meanwhile (a simulator's own extra sockets)."""
        readers = [self.listener, *others]
        if self.client is not None:
            readers.append(self.client)
        ready, _, _ = select.select(readers, [], [], timeout_s)
        return [s for s in ready if s in others]

    def accept(self) -> bool:
        """Take a waiting connection (replacing the current one); True if there was one."""
        try:
            conn, peer = self.listener.accept()
        except BlockingIOError:
            return False
        self.drop()
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = conn
        self.connections += 1
        log.info("host connected from %s:%s (connection %d)", *peer[:2], self.connections)
        return True

    def read(self, max_bytes: int | None = None) -> bytes:
        """What the client sent since the last read (at most about ``max_bytes``)."""
        chunks: list[bytes] = []
        total = 0
        while self.client is not None and (max_bytes is None or total < max_bytes):
            try:
                data = self.client.recv(RECV_CHUNK)
            except BlockingIOError:
                break
            except OSError:
                data = b""
            if not data:
                log.info("host disconnected")
                self.drop()
                break
            chunks.append(data)
            total += len(data)
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        """Send ``data`` to the client, if any (see the module docstring for ``lossy``)."""
        if self.client is None or not data:
            return
        try:
            if self.lossy:
                sent = self.client.send(data)
            else:
                self.client.setblocking(True)
                self.client.sendall(data)
                self.client.setblocking(False)
                sent = len(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            self.drop()
            return
        if sent < len(data):
            self.tx_dropped += 1

    def drop(self) -> None:
        """Close the current client, if any."""
        if self.client is not None:
            self.client.close()
            self.client = None
            if self.on_drop is not None:
                self.on_drop()

    def close(self) -> None:
        self.drop()
        self.listener.close()
