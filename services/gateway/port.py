"""The follower's serial port: pyserial, non-blocking, Nagle off on the simulator's socket.

``/dev/ttyACM0`` at 115200 on hardware, ``socket://host:port`` in the sim. Opened with
``timeout=0`` so the gateway's loop polls it; a write waits at most ``write_timeout_s``.
"""

from __future__ import annotations

import logging
import socket

import serial

from services.serial_port import close_serial

log = logging.getLogger("lfr.gateway")

# What a failing port raises; the gateway treats them all as a lost link.
PORT_ERRORS: tuple[type[Exception], ...] = (serial.SerialException, OSError)
OPEN_ERRORS: tuple[type[Exception], ...] = (*PORT_ERRORS, ValueError)  # ValueError: bad URL


def open_port(url: str, baudrate: int, write_timeout_s: float) -> serial.SerialBase:
    """Open ``url``; raises one of OPEN_ERRORS."""
    port = serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=write_timeout_s)
    _no_delay(port)
    return port


def close_port(port: serial.SerialBase, url: str) -> None:
    """Close ``port``; a port that fails even to close is only worth a warning."""
    try:
        close_serial(port)
    except PORT_ERRORS as exc:
        log.warning("closing %s: %s", url, exc)


def _no_delay(port: serial.SerialBase) -> None:
    """Turn Nagle off on a ``socket://`` port (the simulator; a tty has no such thing).

    Nagle holds a small write until the previous one is acknowledged, and the follower's own
    TELEMETRY stream puts the receiver into delayed-ACK mode, so without this a command can
    wait ~10-40 ms on loopback. pyserial offers no option for it, hence its ``_socket``.
    """
    sock = getattr(port, "_socket", None)
    if isinstance(sock, socket.socket):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
