"""Host <-> follower serial protocol: a sans-IO codec (bytes in, frames out; no port, no clock).

Byte-by-byte specification, with golden frames, in ``docs/protocol.md``. In short:

* A frame on the wire is ``COBS(body) 0x00``: Consistent Overhead Byte Stuffing (Cheshire &
  Baker 1999) removes every zero from the body, so one ``0x00`` delimits frames and a receiver
  resynchronises at the next zero after any garbage.
* ``body = type:u8 | seq:u16 | payload | crc:u16``. Every multi-byte field is little-endian,
  *the CRC included*. The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected,
  no final xor; check value 0x29B1 for b"123456789") over ``type | seq | payload``; in Python
  that is ``binascii.crc_hqx(data, 0xFFFF)`` (docs/sources.md §4).
* Payloads have one fixed length per frame type, fields packed without padding. Floats are
  IEEE-754 binary32 little-endian (avr-gcc's ``float``/``double`` on the Mega); they must be
  finite. Type values with the high bit set travel follower -> host.
* The longest frame (TELEMETRY) is 44 bytes on the wire, inside the Mega's 64-byte RX buffer
  (docs/sources.md §4), so a receiver may discard any run longer than 64 bytes.

``encode(frame, seq)`` returns the delimited bytes; ``Decoder.feed(data)`` returns the frames
completed by ``data`` and counts each rejected chunk by reason. ``feed`` never raises.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, fields
from enum import IntEnum, IntFlag, StrEnum
from typing import Any, NamedTuple

from cobs import cobs as _cobs

PROTOCOL_VERSION = 1
DELIMITER = 0x00
MAX_ENCODED_LEN = 64  # bytes between delimiters a receiver keeps (the Mega's RX buffer)
SEQ_MODULUS = 1 << 16
SENSOR_POSITIONS = ("front", "back", "left", "right")  # order of the four ToF fields
RANGE_OUT_OF_RANGE_MM = 8190  # VL53L0X: >= 8190 means no target (docs/sources.md §2)
MAX_SPEED_MM_S = 10_000.0  # protocol bound on any commanded or measured speed
MAX_POSITION_MM = 100_000.0  # protocol bound on any reported position


class FrameType(IntEnum):
    """First body byte. High bit set: follower -> host."""

    MOTION_COMMAND = 0x01
    STOP = 0x02
    TELEMETRY = 0x81
    READY = 0x82


class Outrigger(IntEnum):
    """Outrigger command in MOTION_COMMAND."""

    HOLD = 0
    RETRACT = 1
    DEPLOY = 2


class OutriggerState(IntEnum):
    """Outrigger state in TELEMETRY."""

    UNKNOWN = 0
    RETRACTED = 1
    DEPLOYED = 2
    MOVING = 3


class CommandFlags(IntFlag):
    """MOTION_COMMAND flags; bits not named here are reserved and must be zero."""

    NONE = 0
    EMERGENCY_STOP = 0x01  # stop every axis at maximum deceleration, ignore the set-points
    CLEAR_FAULTS = 0x02  # ask the firmware to clear latched fault bits


class Fault(IntFlag):
    """TELEMETRY fault bits (u16). Bits not named here are reserved, sent as zero."""

    NONE = 0
    WATCHDOG_TRIPPED = 0x0001  # no valid MOTION_COMMAND for 250 ms: all motors stopped
    EMERGENCY_STOP = 0x0002  # STOP frame or EMERGENCY_STOP flag being obeyed
    WHEEL_DRIVER = 0x0004  # an L6470 on a wheel reports UVLO/TH_SD/OCD/STEP_LOSS
    LIFT_DRIVER = 0x0008  # lift servo driver alarm
    ARM_DRIVER = 0x0010  # arm L6470 alarm
    OUTRIGGER_DRIVER = 0x0020  # outrigger L6470 alarm
    TOF_FAILED = 0x0040  # a VL53L0X did not initialise or stopped answering
    RX_REJECTED = 0x0080  # firmware rejected a frame since the previous TELEMETRY
    LIMIT_REACHED = 0x0100  # an axis sits on a travel limit
    # reset cause of the current boot (none set: external reset), latched until CLEAR_FAULTS
    WATCHDOG_RESET = 0x0200  # the MCU was reset by its hardware watchdog
    BROWN_OUT_RESET = 0x0400  # the supply dipped below the brown-out level
    POWER_ON_RESET = 0x0800  # cold start: power applied, RAM lost


class StopReason(IntEnum):
    """Why the host sent STOP (for the follower's log and the simulator's counters)."""

    REQUESTED = 0
    STREAM_STALE = 1
    EMERGENCY = 2
    SHUTDOWN = 3


class RejectReason(StrEnum):
    """Why the decoder dropped a chunk of bytes."""

    BAD_COBS = "bad_cobs"
    BAD_CRC = "bad_crc"
    BAD_LENGTH = "bad_length"
    UNKNOWN_TYPE = "unknown_type"
    BAD_VALUE = "bad_value"
    OVERFLOW = "overflow"


@dataclass(frozen=True, slots=True)
class MotionFrame:
    """Host -> follower set-points. Speeds in mm/s; each re-arms the follower's watchdog."""

    left_wheel_mm_s: float
    right_wheel_mm_s: float
    lift_mm_s: float  # up positive
    arm_mm_s: float  # extension positive
    outrigger: Outrigger = Outrigger.HOLD
    flags: CommandFlags = CommandFlags.NONE


@dataclass(frozen=True, slots=True)
class StopFrame:
    """Host -> follower: stop every axis now. Does not re-arm the watchdog."""

    reason: StopReason = StopReason.REQUESTED


@dataclass(frozen=True, slots=True)
class TelemetryFrame:
    """Follower -> host state. Ranges and status in SENSOR_POSITIONS order."""

    ranges_mm: tuple[int, int, int, int]
    range_status: tuple[int, int, int, int]
    left_wheel_mm_s: float
    right_wheel_mm_s: float
    lift_position_mm: float
    arm_position_mm: float
    outrigger: OutriggerState
    faults: Fault
    uptime_ms: int  # u32, wraps after 49.7 days
    last_command_seq: int  # seq of the last MOTION_COMMAND accepted


@dataclass(frozen=True, slots=True)
class ReadyFrame:
    """Follower -> host, once after boot (opening a Mega's USB port resets it)."""

    protocol_version: int = PROTOCOL_VERSION


Frame = MotionFrame | StopFrame | TelemetryFrame | ReadyFrame


class Decoded(NamedTuple):
    """One accepted frame and the sequence number it carried."""

    seq: int
    frame: Frame


class ProtocolError(Exception):
    """Base of every error this module raises."""

    reason: RejectReason = RejectReason.BAD_VALUE


class EncodeError(ProtocolError):
    """A frame field or sequence number cannot be represented on the wire."""


class CobsError(ProtocolError):
    """The chunk is not valid COBS."""

    reason = RejectReason.BAD_COBS


class CrcError(ProtocolError):
    """The CRC does not match the body."""

    reason = RejectReason.BAD_CRC


class LengthError(ProtocolError):
    """The body is shorter than a header+CRC, or its payload length does not fit its type."""

    reason = RejectReason.BAD_LENGTH


class UnknownTypeError(ProtocolError):
    """The type byte names no frame type."""

    reason = RejectReason.UNKNOWN_TYPE


class FieldError(ProtocolError):
    """A decoded field is out of its documented domain (enum, reserved bits, non-finite)."""

    reason = RejectReason.BAD_VALUE


class StopReasonError(FieldError):
    """A STOP whose reason byte is unknown (the follower still obeys it: Decoder(obey_bad_stop))."""

    def __init__(self, message: str, seq: int = 0) -> None:
        super().__init__(message)
        self.seq = seq


_HEADER = struct.Struct("<BH")
_CRC = struct.Struct("<H")
_MOTION = struct.Struct("<ffffBB")
_STOP = struct.Struct("<B")
_TELEMETRY = struct.Struct("<4H4BffffBHIH")
_READY = struct.Struct("<B")
# header and payload in one pack: one call, one bytes object, and 'H' range-checks seq
_MOTION_DATA = struct.Struct("<BH" + _MOTION.format[1:])
_TELEMETRY_DATA = struct.Struct("<BH" + _TELEMETRY.format[1:])
_BYTE_DATA = struct.Struct("<BHB")  # STOP and READY: header + one u8
_MIN_BODY = _HEADER.size + _CRC.size
_VALID_FLAGS = int(CommandFlags.EMERGENCY_STOP | CommandFlags.CLEAR_FAULTS)
_VALID_FAULTS = (1 << 12) - 1
_MAX_OUTRIGGER = max(Outrigger)
_MAX_OUTRIGGER_STATE = max(OutriggerState)
_MAX_STOP_REASON = max(StopReason)
# lookup tables: constructing an IntEnum/IntFlag per field costs more than the whole unpack
_OUTRIGGERS = tuple(Outrigger)
_OUTRIGGER_STATES = tuple(OutriggerState)
_OUTRIGGER_VALUES = frozenset(int(o) for o in Outrigger)
_OUTRIGGER_STATE_VALUES = frozenset(int(o) for o in OutriggerState)
_FLAGS = tuple(CommandFlags(i) for i in range(_VALID_FLAGS + 1))
_FAULTS = tuple(Fault(i) for i in range(_VALID_FAULTS + 1))


# --- COBS -----------------------------------------------------------------------------
# Basic COBS from the ``cobs`` package (its C extension; pure Python where that cannot build):
# about ten times the hand-written stuffing it replaced (docs/benchmarks.md, bench_protocol).
# The package is untyped: these name what its two functions take and give.

_stuff: Callable[[bytes], bytes] = _cobs.encode
_unstuff: Callable[[bytes], bytes] = _cobs.decode


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no delimiter added). Output has no zero byte."""
    return _stuff(data)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS block sequence (no delimiter). Raises CobsError if malformed."""
    try:
        return _unstuff(data)
    except _cobs.DecodeError as exc:  # a zero byte inside, or a code past the end
        raise CobsError(str(exc)) from None


# --- sequence numbers -----------------------------------------------------------------


def next_seq(seq: int) -> int:
    """The sequence number after ``seq`` (u16, wraps to 0)."""
    return (seq + 1) % SEQ_MODULUS


def seq_delta(new: int, old: int) -> int:
    """Signed distance ``new - old`` modulo 2**16, in -32768..32767 (RFC 1982 style)."""
    d = (new - old) % SEQ_MODULUS
    return d - SEQ_MODULUS if d >= SEQ_MODULUS // 2 else d


# --- encoding -------------------------------------------------------------------------
# Each encoder returns ``type | seq | payload`` from one struct pack. Integer ranges (seq
# included) are enforced by struct itself (struct.error becomes EncodeError); floats by one
# chained comparison each, which is False for NaN and for ±inf as well as out of bounds.


def _check_int(value: int, hi: int, name: str) -> None:
    if not 0 <= value <= hi:
        raise EncodeError(f"{name}={value!r} outside 0..{hi}")


def _pack(fmt: struct.Struct, what: str, *values: object) -> bytes:
    """The slow path's pack: names the frame when an integer (seq included) is out of range."""
    try:
        return fmt.pack(*values)
    except struct.error as exc:
        raise EncodeError(f"{what}: seq or integer field out of range: {exc}") from None


def _motion_data(f: MotionFrame, seq: int) -> bytes:
    b = MAX_SPEED_MM_S
    left, right, lift, arm = f.left_wheel_mm_s, f.right_wheel_mm_s, f.lift_mm_s, f.arm_mm_s
    if not (-b <= left <= b and -b <= right <= b and -b <= lift <= b and -b <= arm <= b):
        raise EncodeError(f"speeds {left, right, lift, arm} not finite within ±{b} mm/s")
    flags = int(f.flags)
    if flags & ~_VALID_FLAGS:
        raise EncodeError(f"reserved flag bits set: {flags:#x}")
    if f.outrigger not in _OUTRIGGER_VALUES:
        raise EncodeError(f"outrigger={f.outrigger!r} is not an Outrigger")
    try:
        return _MOTION_DATA.pack(0x01, seq, left, right, lift, arm, f.outrigger, flags)
    except struct.error as exc:  # seq out of range, or a non-integer outrigger
        raise EncodeError(f"seq={seq!r} outrigger={f.outrigger!r}: {exc}") from None


def _telemetry_data(f: TelemetryFrame, seq: int) -> bytes:
    if len(f.ranges_mm) != 4 or len(f.range_status) != 4:
        raise EncodeError("telemetry needs exactly four ranges and four statuses")
    v, x = MAX_SPEED_MM_S, MAX_POSITION_MM
    if not (
        -v <= f.left_wheel_mm_s <= v
        and -v <= f.right_wheel_mm_s <= v
        and -x <= f.lift_position_mm <= x
        and -x <= f.arm_position_mm <= x
    ):
        raise EncodeError(f"telemetry float out of range or not finite: {f}")
    faults = int(f.faults)
    if faults & ~_VALID_FAULTS or f.outrigger not in _OUTRIGGER_STATE_VALUES:
        raise EncodeError(f"faults={faults:#x} outrigger={f.outrigger!r}")
    return _pack(
        _TELEMETRY_DATA,
        "telemetry",
        0x81,
        seq,
        *f.ranges_mm,
        *f.range_status,
        f.left_wheel_mm_s,
        f.right_wheel_mm_s,
        f.lift_position_mm,
        f.arm_position_mm,
        f.outrigger,
        faults,
        f.uptime_ms,
        f.last_command_seq,
    )


def _stop_data(f: StopFrame, seq: int) -> bytes:
    try:
        reason = StopReason(f.reason)
    except ValueError:
        raise EncodeError(f"reason={f.reason!r} is not a StopReason") from None
    return _pack(_BYTE_DATA, "stop", 0x02, seq, reason)


def _ready_data(f: ReadyFrame, seq: int) -> bytes:
    _check_int(f.protocol_version, 0xFF, "protocol_version")
    return _pack(_BYTE_DATA, "ready", 0x82, seq, f.protocol_version)


_ENCODERS: dict[type, Callable[[Any, int], bytes]] = {
    MotionFrame: _motion_data,
    TelemetryFrame: _telemetry_data,
    StopFrame: _stop_data,
    ReadyFrame: _ready_data,
}


def _encoder(frame: Frame) -> Callable[[Any, int], bytes]:
    encoder = _ENCODERS.get(type(frame))
    if encoder is None:  # a subclass of a frame type, or not a frame at all
        encoder = next((e for k, e in _ENCODERS.items() if isinstance(frame, k)), None)
        if encoder is None:
            raise EncodeError(f"not a frame: {frame!r}")
    return encoder


def encode_body(frame: Frame, seq: int) -> bytes:
    """``type | seq | payload | crc`` before COBS; raises EncodeError on a bad field."""
    data = (_ENCODERS.get(type(frame)) or _encoder(frame))(frame, seq)
    return data + _CRC.pack(binascii.crc_hqx(data, 0xFFFF))


def encode(frame: Frame, seq: int) -> bytes:
    """The frame as it goes on the wire: ``COBS(body)`` followed by the 0x00 delimiter."""
    return _stuff(encode_body(frame, seq)) + b"\x00"


# --- decoding -------------------------------------------------------------------------
# Parsers read straight from the un-stuffed buffer at an offset (no payload slice), and
# build the frozen frames through their slot descriptors: a frozen dataclass's __init__
# assigns every field through object.__setattr__ by name, which costs more than the parse.

_Buffer = bytes | bytearray
_new = object.__new__


def _slot_setters(cls: type) -> tuple[Callable[[object, object], None], ...]:
    """The ``__set__`` of each field's slot, in field order (bypasses the frozen guard)."""
    return tuple(getattr(cls, f.name).__set__ for f in fields(cls))


_SET_MOTION = _slot_setters(MotionFrame)
_SET_TELEMETRY = _slot_setters(TelemetryFrame)


def _parse_motion(b: _Buffer, at: int) -> MotionFrame:
    left, right, lift, arm, outrigger, flags = _MOTION.unpack_from(b, at)
    m = MAX_SPEED_MM_S  # chained comparisons are False for NaN as well as out of bounds
    if not (-m <= left <= m and -m <= right <= m and -m <= lift <= m and -m <= arm <= m):
        raise FieldError(f"speeds {left, right, lift, arm} not finite within ±{m} mm/s")
    if outrigger > _MAX_OUTRIGGER or flags & ~_VALID_FLAGS:
        raise FieldError(f"outrigger={outrigger} flags={flags:#x}")
    f = _new(MotionFrame)
    s0, s1, s2, s3, s4, s5 = _SET_MOTION
    s0(f, left)
    s1(f, right)
    s2(f, lift)
    s3(f, arm)
    s4(f, _OUTRIGGERS[outrigger])
    s5(f, _FLAGS[flags])
    return f


def _parse_telemetry(b: _Buffer, at: int) -> TelemetryFrame:
    v = _TELEMETRY.unpack_from(b, at)
    m, x = MAX_SPEED_MM_S, MAX_POSITION_MM  # bounds and finiteness, as in _parse_motion
    if not (-m <= v[8] <= m and -m <= v[9] <= m and -x <= v[10] <= x and -x <= v[11] <= x):
        raise FieldError(f"telemetry floats {v[8:12]} not finite or out of bounds")
    outrigger, faults = v[12], v[13]
    if outrigger > _MAX_OUTRIGGER_STATE or faults & ~_VALID_FAULTS:
        raise FieldError(f"outrigger={outrigger} faults={faults:#x}")
    f = _new(TelemetryFrame)
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9 = _SET_TELEMETRY
    s0(f, v[0:4])
    s1(f, v[4:8])
    s2(f, v[8])
    s3(f, v[9])
    s4(f, v[10])
    s5(f, v[11])
    s6(f, _OUTRIGGER_STATES[outrigger])
    s7(f, _FAULTS[faults])
    s8(f, v[14])
    s9(f, v[15])
    return f


def _parse_stop(b: _Buffer, at: int) -> StopFrame:
    reason = b[at]
    if reason > _MAX_STOP_REASON:
        raise StopReasonError(f"stop reason {reason}", b[at - 2] | b[at - 1] << 8)
    return StopFrame(StopReason(reason))


def _parse_ready(b: _Buffer, at: int) -> ReadyFrame:
    return ReadyFrame(b[at])


# type byte -> (type, payload length, parser)
_PARSERS: dict[int, tuple[FrameType, int, Callable[[_Buffer, int], Frame]]] = {
    FrameType.MOTION_COMMAND: (FrameType.MOTION_COMMAND, _MOTION.size, _parse_motion),
    FrameType.STOP: (FrameType.STOP, _STOP.size, _parse_stop),
    FrameType.TELEMETRY: (FrameType.TELEMETRY, _TELEMETRY.size, _parse_telemetry),
    FrameType.READY: (FrameType.READY, _READY.size, _parse_ready),
}
_tuple_new = tuple.__new__
_EMERGENCY_STOP = StopFrame(StopReason.EMERGENCY)


def _parse(b: _Buffer, at: int) -> Decoded:
    """Check and parse the body ``b[at:]``; raises a ProtocolError subclass when invalid.

    Checks run in a fixed order (length, CRC, type, payload length, fields), so a chunk
    with several faults is always counted under the same reason.
    """
    size = len(b) - at
    if size < _MIN_BODY:
        raise LengthError(f"{size} bytes is shorter than header + CRC")
    end = len(b) - 2
    if binascii.crc_hqx(b[at:end], 0xFFFF) != b[end] | b[end + 1] << 8:
        raise CrcError(f"crc {b[end] | b[end + 1] << 8:#06x} does not match")
    spec = _PARSERS.get(b[at])
    if spec is None:
        raise UnknownTypeError(f"type {b[at]:#04x}")
    kind, payload_len, parse = spec
    if size - _MIN_BODY != payload_len:
        raise LengthError(f"{kind.name} payload is {size - _MIN_BODY} bytes")
    return _tuple_new(Decoded, (b[at + 1] | b[at + 2] << 8, parse(b, at + 3)))


def decode_body(body: bytes) -> Decoded:
    """Check and parse one un-stuffed body. Raises a ProtocolError subclass when invalid."""
    return _parse(body, 0)


def decode_chunk(chunk: bytes) -> Decoded:
    """Decode one chunk taken from between two delimiters (COBS included)."""
    if len(chunk) > MAX_ENCODED_LEN:
        raise LengthError(f"{len(chunk)} bytes exceed {MAX_ENCODED_LEN}")
    return decode_body(cobs_decode(chunk))


class Decoder:
    """Incremental receiver: feed it any slices of the byte stream, get whole frames back.

    Empty chunks (two delimiters in a row, or a leading delimiter sent to flush line noise)
    are ignored silently. A run longer than MAX_ENCODED_LEN is dropped up to the next
    delimiter and counted once as OVERFLOW, so the buffer never exceeds that bound.

    ``obey_bad_stop`` (the follower's receiver): a STOP whose only fault is an unknown reason
    byte is counted as BAD_VALUE *and* returned as ``StopFrame(StopReason.EMERGENCY)``,
    because a frame asking to stop is obeyed even when its reason is unknown.
    """

    def __init__(self, obey_bad_stop: bool = False) -> None:
        self.obey_bad_stop = obey_bad_stop
        self._buf = bytearray()
        self._discarding = False
        self.rejected: Counter[RejectReason] = Counter()
        self.accepted = 0

    @property
    def rejected_total(self) -> int:
        """Chunks rejected for any reason."""
        return sum(self.rejected.values())

    def feed(self, data: bytes) -> list[Decoded]:
        """Consume ``data``; return the frames it completed, in order. Never raises."""
        if b"\x00" not in data:
            self._append(data)
            return []
        chunks = bytes(data).split(b"\x00")
        tail = chunks.pop()  # bytes after the last delimiter: the start of the next frame
        if self._discarding:  # the first chunk ends an overflowed run: drop it
            self._discarding = False
            self._buf.clear()
            chunks[0] = b""
        elif self._buf:
            self._buf += chunks[0]
            chunks[0] = bytes(self._buf)
            self._buf.clear()
        out: list[Decoded] = []
        accepted = 0
        for chunk in chunks:
            if not chunk:
                continue
            if len(chunk) > MAX_ENCODED_LEN:
                self.rejected[RejectReason.OVERFLOW] += 1
                continue
            try:
                out.append(_parse(cobs_decode(chunk), 0))
            except StopReasonError as exc:
                self.rejected[exc.reason] += 1
                if self.obey_bad_stop:
                    out.append(_tuple_new(Decoded, (exc.seq, _EMERGENCY_STOP)))
                continue
            except ProtocolError as exc:
                self.rejected[exc.reason] += 1
                continue
            accepted += 1
        self.accepted += accepted
        if tail:
            self._append(tail)
        return out

    def _append(self, data: bytes) -> None:
        if self._discarding:
            return
        self._buf += data
        if len(self._buf) > MAX_ENCODED_LEN:
            self.rejected[RejectReason.OVERFLOW] += 1
            self._discarding = True
            self._buf.clear()
