"""What both serial drivers need beyond pyserial's API: a ``socket://`` port that really closes.

pyserial 3.5, its last release, closes a ``socket://`` port by ``shutdown()`` then
``close()`` of its socket inside one ``try``, so when ``shutdown()`` fails, as it does once the
peer has gone, the socket is dropped unclosed: a leaked descriptor per reconnect to a
simulator that went away. Both drivers close their ports here instead.
"""

from __future__ import annotations

import socket

import serial


def close_serial(port: serial.SerialBase) -> None:
    """Close ``port`` and, for a ``socket://`` port, its socket, whatever ``shutdown`` did."""
    sock = getattr(port, "_socket", None)  # pyserial keeps it private; None on a tty
    try:
        port.close()
    finally:
        if isinstance(sock, socket.socket):
            sock.close()  # a no-op when pyserial closed it
