"""The I/O side of the Leptrino link: a thin loop between a pyserial port and the session.

The port is whatever ``serial.serial_for_url(url, baudrate=460800, timeout=read_timeout_s)``
returns: ``/dev/ttyACM0`` on hardware (460800 8N1, SPEC113 §2.1; ignored by USB-CDC) or
``socket://host:port`` for the simulator. A read returns as soon as bytes arrive, with all
that have, or empty after ``read_timeout_s``: pyserial's own ``read(n)`` with a timeout waits
for all ``n`` bytes or the whole timeout (a 5 ms wait at 1.2 kHz is a 2.5 ms mean delay on
every frame), so the port is opened non-blocking and the wait is a ``select`` on its file
descriptor (:class:`WaitingPort`; ``in_waiting`` is 0/1 on ``socket://``, so reads are never
sized from it). A URL without a file descriptor (``loop://``, ``rfc2217://``) keeps
pyserial's timeout read. All protocol logic lives in
:class:`~services.leader_sensor.session.SensorSession`; this module only moves bytes, reads
the monotonic clock and turns port failures into :class:`PortLost`.

Frame stamps: USB delivers several frames per read, all seen at the same instant. The last
frame of a read gets the read time; earlier ones are spaced back by the nominal sample period
(from the product-info output rate, default 1.2 kHz), never earlier than the previous stamp.
"""

from __future__ import annotations

import contextlib
import select
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import serial

from services.leader_sensor import leptrino as lp
from services.leader_sensor.session import Phase, SensorSession, SessionParams
from services.serial_port import close_serial

BAUDRATE = 460800
READ_CHUNK = 4096
DEFAULT_RATE_HZ = 1200.0


class DriverError(Exception):
    """Base of errors raised by the driver."""


class PortLost(DriverError):
    """The serial port could not be opened, or failed while in use."""


class StartCancelled(DriverError):
    """The caller asked to stop while start-up was still running."""


class SerialPort(Protocol):
    """The part of a pyserial ``Serial`` the driver uses."""

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...

    def close(self) -> None: ...


class WaitingPort:
    """A non-blocking pyserial port whose ``read`` waits for the first byte, not for ``size``."""

    def __init__(self, port: serial.SerialBase, fd: int, timeout_s: float) -> None:
        self._port, self._fd, self._timeout_s = port, fd, timeout_s

    def read(self, size: int = 1) -> bytes:
        ready, _, _ = select.select([self._fd], [], [], self._timeout_s)
        return bytes(self._port.read(size)) if ready else b""

    def write(self, data: bytes, /) -> int | None:
        written: int | None = self._port.write(data)
        return written

    def close(self) -> None:
        close_serial(self._port)


def open_port(url: str, read_timeout_s: float) -> SerialPort:
    """Open a pyserial URL; :class:`PortLost` if it will not open."""
    try:
        port = serial.serial_for_url(url, baudrate=BAUDRATE, timeout=0)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise PortLost(f"{url}: {exc}") from exc
    try:
        fd = int(port.fileno())
    except (AttributeError, OSError, ValueError, serial.SerialException):
        port.timeout = read_timeout_s
        blocking: SerialPort = port
        return blocking
    return WaitingPort(port, fd, read_timeout_s)


@dataclass(frozen=True, slots=True)
class StampedFrame:
    """A data frame with its monotonic receive stamp."""

    mono_ns: int
    frame: lp.DataFrame


class LeptrinoDriver:
    """Start-up and streaming over one open port."""

    def __init__(
        self,
        port: SerialPort,
        params: SessionParams | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.port = port
        self.session = SensorSession(params or SessionParams())
        self._clock = clock
        self._period_ns = round(1e9 / DEFAULT_RATE_HZ)
        self._last_stamp_ns = 0
        self._early: list[StampedFrame] = []

    def start(
        self, timeout_s: float = 10.0, cancelled: Callable[[], bool] = lambda: False
    ) -> tuple[lp.ProductInfo, lp.RatedValues]:
        """Run the start-up sequence until streaming; product info and rated values.

        Raises :class:`~services.leader_sensor.session.StartupFailed` (sensor refused),
        :class:`PortLost` (port failure or ``timeout_s`` passed) or :class:`StartCancelled`;
        frames that arrive with the start ack are kept for :meth:`read`.
        """
        deadline = self._clock() + round(timeout_s * 1e9)
        self.session.begin(self._clock())
        self._flush()
        while self.session.phase != Phase.STREAMING:
            if self._clock() > deadline:
                raise PortLost(f"start-up not complete after {timeout_s} s")
            if cancelled():
                raise StartCancelled("start-up cancelled")
            self._early += self.read()
        info, rated = self.session.product_info, self.session.rated_values
        assert info is not None and rated is not None  # set before STREAMING by construction
        if info.output_rate_hz:
            self._period_ns = round(1e9 / info.output_rate_hz)
        return info, rated

    def read(self) -> list[StampedFrame]:
        """One port read: the data frames it completed (empty before streaming)."""
        if self._early:
            early, self._early = self._early, []
            return early
        data = self._read()
        now = self._clock()
        frames = self.session.receive(data, now)
        self.session.poll(now)
        self._flush()
        return self._stamp(frames, now)

    def close(self) -> None:
        """Stop streaming (best effort) and close the port."""
        self.session.stop()
        with contextlib.suppress(PortLost):  # a port already gone only needs closing
            self._flush()
        self.port.close()

    def _read(self) -> bytes:
        try:
            return self.port.read(READ_CHUNK)
        except (serial.SerialException, OSError) as exc:
            raise PortLost(str(exc)) from exc

    def _flush(self) -> None:
        out = self.session.data_to_send()
        if not out:
            return
        try:
            self.port.write(out)
        except (serial.SerialException, OSError) as exc:
            raise PortLost(str(exc)) from exc

    def _stamp(self, frames: list[lp.DataFrame], now_ns: int) -> list[StampedFrame]:
        n = len(frames)
        out = []
        for i, frame in enumerate(frames):
            stamp = max(self._last_stamp_ns + 1, now_ns - (n - 1 - i) * self._period_ns)
            self._last_stamp_ns = stamp
            out.append(StampedFrame(stamp, frame))
        return out
