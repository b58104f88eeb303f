"""The simulated sensor's fault-control channel: one ASCII command per line, one JSON reply.

A second TCP port beside the data port (``corrupt 5``, ``disconnect``, ``stats``, ... see
``SimSensor.control``); every reply is ``{"ok": true, <counters>}`` or
``{"ok": false, "error": ...}``. :class:`ControlPort` serves it from the simulator's loop
(non-blocking, any number of clients); :func:`control_command` is the client.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Callable

from services.sim_leptrino.sensor import ControlError

Handler = Callable[[str], dict[str, object]]


def reply_line(handler: Handler, line: bytes) -> bytes:
    """The JSON reply line for one command line (a ControlError becomes ``ok: false``)."""
    try:
        reply: dict[str, object] = {"ok": True, **handler(line.decode("ascii", errors="replace"))}
    except ControlError as exc:
        reply = {"ok": False, "error": str(exc)}
    return (json.dumps(reply) + "\n").encode()


class ControlPort:
    """A listening socket and its clients, each with a buffer of its partial line."""

    def __init__(self, host: str, port: int, handler: Handler) -> None:
        self.listener = socket.create_server((host, port), reuse_port=False)
        self.listener.setblocking(False)
        self.handler = handler
        self.clients: dict[socket.socket, bytearray] = {}

    @property
    def port(self) -> int:
        return int(self.listener.getsockname()[1])

    def sockets(self) -> list[socket.socket]:
        """What to wait on for this port's work."""
        return [self.listener, *self.clients]

    def on_readable(self, sock: socket.socket) -> None:
        """Accept a client, or answer the complete lines one has sent."""
        if sock is self.listener:
            try:
                conn, _ = self.listener.accept()
            except BlockingIOError:
                return
            self.clients[conn] = bytearray()
            return
        buf = self.clients.get(sock)
        if buf is None:
            return
        try:
            data = sock.recv(4096)
        except OSError:
            data = b""
        if not data:
            del self.clients[sock]
            sock.close()
            return
        buf += data
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            sock.sendall(reply_line(self.handler, line))

    def close(self) -> None:
        for sock in (self.listener, *self.clients):
            sock.close()
        self.clients.clear()


def control_command(host: str, port: int, line: str, timeout_s: float = 2.0) -> dict[str, object]:
    """Send one control line to a running server and return its JSON reply."""
    with socket.create_connection((host, port), timeout=timeout_s) as sock:
        sock.sendall(line.encode("ascii") + b"\n")
        reply = b""
        while not reply.endswith(b"\n"):
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
    result: dict[str, object] = json.loads(reply)
    return result
