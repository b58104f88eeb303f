"""The control protocol of the simavr harness (firmware/sim/lfr_simavr.c), sans-IO.

Records both ways: ``type:u8 length:u16-LE payload``. The harness runs the follower's ELF on
simavr with the board's L6470 drivers, VL53L0X sensors and end switches modelled around it;
this module encodes what Python sends and decodes what the harness reports. No pipes, no
process, no clock: bytes in, records out (docs/firmware.md, "Running under simavr").

Python -> harness: ``U`` UART bytes for the MCU, ``R`` four (range mm, device status) pairs,
``K`` end switches, ``X`` MCU reset, ``P`` pace factor, ``F`` driver faults, ``Q`` quit.
Harness -> Python: ``H`` hello, ``U`` (cycle, bytes from the MCU), ``S`` status at a steady
rate of simulated time, ``E`` (cycle, text) events.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

PROTOCOL_VERSION = 1
MAX_PAYLOAD = 4096  # what one U record carries from Python (the harness buffers 16 KiB)
N_DRIVERS = 5
N_TOF = 4
# Motor index = board.h BOARD_MOTOR_*.
LEFT_WHEEL, RIGHT_WHEEL, LIFT, ARM, OUTRIGGER = range(N_DRIVERS)

# VL53L0X: the API range status (docs/protocol.md, TELEMETRY) the world model produces, as the
# device status code in RESULT_RANGE_STATUS bits 6:3 that ST's API maps back to it
# (VL53L0X_get_pal_range_status: 11 valid, 4 signal fail, 8 min range, 6 phase, 1-3 hardware).
# Sigma fail comes from the sigma estimate, not a device code: sent as signal fail.
DEVICE_STATUS = {0: 11, 1: 4, 2: 4, 3: 8, 4: 6, 5: 1}
DEVICE_STATUS_NONE = 0

_HEAD = struct.Struct("<BH")
_STATUS_HEAD = struct.Struct("<QIIIHHII")
_DRIVER = struct.Struct("<fiHH")
_TOF = struct.Struct("<BBH")
_STATUS_LEN = _STATUS_HEAD.size + N_DRIVERS * _DRIVER.size + N_TOF * _TOF.size + 4 + 8


class LinkError(ValueError):
    """A record the harness should never send (bad length, unknown type)."""


@dataclass(frozen=True, slots=True)
class Hello:
    version: int
    frequency_hz: int
    report_us: int


@dataclass(frozen=True, slots=True)
class UartOut:
    cycle: int
    data: bytes


@dataclass(frozen=True, slots=True)
class Event:
    cycle: int
    text: str


@dataclass(frozen=True, slots=True)
class Driver:
    """One L6470 as the harness models it."""

    speed_steps_s: float  # signed full steps/s (DIR forward positive)
    abs_pos: int  # microsteps, sign-extended 22-bit ABS_POS
    status: int  # STATUS register as GetParam reads it (no clearing)
    echoed: int  # bytes it only echoed (CS held low across bytes), mod 2**16

    @property
    def hiz(self) -> bool:
        return bool(self.status & 0x0001)


@dataclass(frozen=True, slots=True)
class Tof:
    addr: int
    powered: bool
    booted: bool
    continuous: bool
    ready: bool
    samples: int


@dataclass(frozen=True, slots=True)
class Status:
    cycle: int
    rx_fed: int  # host bytes handed to the MCU's UART
    rx_dropped: int  # host bytes lost (receiver off, queue full)
    tx_total: int  # bytes the MCU sent
    boots: int  # resets seen (harness, watchdog, jump to 0), counting the power-on
    xon: bool
    rx_pending: bool
    wdr_count: int  # wdr instructions executed
    wdr_max_gap_cycles: int  # longest gap between two wdr since the previous status
    drivers: tuple[Driver, ...]
    tofs: tuple[Tof, ...]
    pink: int  # PK1..0 as the MCU reads them (0 = switch closed)
    xshut: int  # PA3..0 levels
    cs: int  # PL4..0 levels
    last_feed_cycle: int  # when the last host byte entered the UART (read one byte time on)


Record = Hello | UartOut | Status | Event


def _record(kind: bytes, payload: bytes = b"") -> bytes:
    return _HEAD.pack(kind[0], len(payload)) + payload


def uart(data: bytes) -> bytes:
    """UART bytes for the MCU, split into records of at most MAX_PAYLOAD bytes."""
    return b"".join(
        _record(b"U", data[i : i + MAX_PAYLOAD]) for i in range(0, len(data), MAX_PAYLOAD)
    )


def ranges(readings: Sequence[tuple[int, int]]) -> bytes:
    """Four (range mm, API range status) pairs in protocol order front, back, left, right."""
    if len(readings) != N_TOF:
        raise ValueError(f"need {N_TOF} readings, got {len(readings)}")
    payload = b"".join(
        struct.pack("<HB", max(0, min(0xFFFF, mm)), DEVICE_STATUS.get(st, DEVICE_STATUS_NONE))
        for mm, st in readings
    )
    return _record(b"R", payload)


def switches(retracted_closed: bool, deployed_closed: bool) -> bytes:
    return _record(b"K", bytes([int(retracted_closed) | int(deployed_closed) << 1]))


def reset(hold_us: int = 0) -> bytes:
    """Reset the MCU and hold it in reset for ``hold_us`` of simulated time (a bootloader)."""
    return _record(b"X", struct.pack("<I", hold_us) if hold_us else b"")


def pace(factor: float) -> bytes:
    """Simulated seconds per wall second (0: as fast as the host can)."""
    return _record(b"P", struct.pack("<f", factor))


def fault(driver: int, bits: int) -> bytes:
    """Hold L6470 STATUS fault bits (UVLO, TH_SD, OCD, STEP_LOSS masks) active; 0 clears."""
    return _record(b"F", struct.pack("<BH", driver, bits))


def quit_() -> bytes:
    return _record(b"Q")


def _status(p: bytes) -> Status:
    if len(p) != _STATUS_LEN:
        raise LinkError(f"status record of {len(p)} bytes, want {_STATUS_LEN}")
    cycle, fed, dropped, tx, boots, flags, wdr_n, wdr_gap = _STATUS_HEAD.unpack_from(p)
    off = _STATUS_HEAD.size
    drivers = []
    for _ in range(N_DRIVERS):
        drivers.append(Driver(*_DRIVER.unpack_from(p, off)))
        off += _DRIVER.size
    tofs = []
    for _ in range(N_TOF):
        addr, st, samples = _TOF.unpack_from(p, off)
        tofs.append(Tof(addr, bool(st & 1), bool(st & 2), bool(st & 4), bool(st & 8), samples))
        off += _TOF.size
    pink, xshut, cs, _pad = p[off : off + 4]
    last_feed = int.from_bytes(p[off + 4 : off + 12], "little")
    return Status(
        cycle,
        fed,
        dropped,
        tx,
        boots,
        bool(flags & 1),
        bool(flags & 2),
        wdr_n,
        wdr_gap,
        tuple(drivers),
        tuple(tofs),
        pink,
        xshut,
        cs,
        last_feed,
    )


def _parse(kind: int, p: bytes) -> Record:
    if kind == ord("S"):
        return _status(p)
    if kind == ord("U"):
        if len(p) < 8:
            raise LinkError("uart record shorter than its cycle stamp")
        return UartOut(int.from_bytes(p[:8], "little"), p[8:])
    if kind == ord("E"):
        if len(p) < 8:
            raise LinkError("event record shorter than its cycle stamp")
        return Event(int.from_bytes(p[:8], "little"), p[8:].decode("utf-8", "replace"))
    if kind == ord("H"):
        if len(p) != 9:
            raise LinkError(f"hello record of {len(p)} bytes")
        version, freq, report_us = struct.unpack("<BII", p)
        return Hello(version, freq, report_us)
    raise LinkError(f"unknown record type 0x{kind:02x}")


class RecordDecoder:
    """Streaming decoder of the harness's output; bad records are counted and skipped."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors = 0

    def feed(self, data: bytes) -> list[Record]:
        self._buf += data
        out: list[Record] = []
        while len(self._buf) >= _HEAD.size:
            kind, length = _HEAD.unpack_from(self._buf)
            if len(self._buf) < _HEAD.size + length:
                break
            payload = bytes(self._buf[_HEAD.size : _HEAD.size + length])
            del self._buf[: _HEAD.size + length]
            try:
                out.append(_parse(kind, payload))
            except LinkError:
                self.errors += 1
        return out
