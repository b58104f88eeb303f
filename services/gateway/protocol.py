"""Host <-> follower serial protocol: a sans-IO codec (bytes in, frames out; no port, no clock).

Byte-by-byte specification, with golden frames, in ``docs/protocol.md``. In short:

* A frame on the wire is ``COBS(body) 0x00``: Consistent Overhead Byte Stuffing (Cheshire &
  Baker 1999) removes every zero from the body, so one ``0x00`` delimits frames and a receiver
  resynchronises at the next zero after any garbage.
* ``body = type:u8 | seq:u16 | payload | crc:u16``. Every multi-byte field is little-endian,
  *the CRC included*. The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected,
  no final xor; check value 0x29B1 for b"123456789") over ``type | seq | payload``; in Python
  that is ``binascii.crc_hqx(data, 0xFFFF)`` (reference/hardware.md §4.1).
* Payloads have one fixed length per frame type, fields packed without padding. Floats are
  IEEE-754 binary32 little-endian (avr-gcc's ``float``/``double`` on the Mega); they must be
  finite. Type values with the high bit set travel follower -> host.
* The longest frame (TELEMETRY) is 44 bytes on the wire, inside the Mega's 64-byte RX buffer
  (reference/hardware.md §4.1), so a receiver may discard any run longer than 64 bytes.

``encode(frame, seq)`` returns the delimited bytes; ``Decoder.feed(data)`` returns the frames
completed by ``data`` and counts each rejected chunk by reason. ``feed`` never raises.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum
from typing import NamedTuple, TypeVar

_E = TypeVar("_E", bound=IntEnum)

PROTOCOL_VERSION = 1
DELIMITER = 0x00
MAX_ENCODED_LEN = 64  # bytes between delimiters a receiver keeps (the Mega's RX buffer)
SEQ_MODULUS = 1 << 16
SENSOR_POSITIONS = ("front", "back", "left", "right")  # order of the four ToF fields
RANGE_OUT_OF_RANGE_MM = 8190  # VL53L0X: >= 8190 means no target (reference/hardware.md §2)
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


_HEADER = struct.Struct("<BH")
_CRC = struct.Struct("<H")
_MOTION = struct.Struct("<ffffBB")
_STOP = struct.Struct("<B")
_TELEMETRY = struct.Struct("<4H4BffffBHIH")
_READY = struct.Struct("<B")
_PAYLOAD_LEN = {
    FrameType.MOTION_COMMAND: _MOTION.size,
    FrameType.STOP: _STOP.size,
    FrameType.TELEMETRY: _TELEMETRY.size,
    FrameType.READY: _READY.size,
}
_MIN_BODY = _HEADER.size + _CRC.size
_VALID_FLAGS = int(CommandFlags.EMERGENCY_STOP | CommandFlags.CLEAR_FAULTS)
_VALID_FAULTS = (1 << 9) - 1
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
_KINDS = {int(k): k for k in FrameType}


# --- COBS -----------------------------------------------------------------------------

_CODE = tuple(bytes([i]) for i in range(256))


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no delimiter added). Output has no zero byte."""
    if len(data) < 254:  # every frame of ours: no block can reach the 254-byte limit
        return b"".join([_CODE[len(c) + 1] + c for c in data.split(b"\x00")])
    out = bytearray()
    chunks = data.split(b"\x00")
    last = len(chunks) - 1
    for i, chunk in enumerate(chunks):
        while len(chunk) >= 254:
            out.append(0xFF)
            out += chunk[:254]
            chunk = chunk[254:]
            if not chunk and i == last:
                return bytes(out)  # a final full block needs no trailing code byte
        out.append(len(chunk) + 1)
        out += chunk
    return bytes(out)


def _cobs_unstuff(data: bytes) -> bytes:
    """COBS-decode ``data`` known to hold no zero byte (a chunk split at delimiters)."""
    parts = []
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        end = i + code
        if end > n:
            raise CobsError(f"code {code} at {i} overruns {n} bytes")
        parts.append(data[i + 1 : end])
        i = end
        if code != 0xFF and i < n:
            parts.append(b"\x00")
    return b"".join(parts)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS block sequence (no delimiter). Raises CobsError if malformed."""
    if 0 in data:
        raise CobsError("zero byte inside COBS data")
    return _cobs_unstuff(data)


# --- sequence numbers -----------------------------------------------------------------


def next_seq(seq: int) -> int:
    """The sequence number after ``seq`` (u16, wraps to 0)."""
    return (seq + 1) % SEQ_MODULUS


def seq_delta(new: int, old: int) -> int:
    """Signed distance ``new - old`` modulo 2**16, in -32768..32767 (RFC 1982 style)."""
    d = (new - old) % SEQ_MODULUS
    return d - SEQ_MODULUS if d >= SEQ_MODULUS // 2 else d


# --- encoding -------------------------------------------------------------------------
# Integer ranges are enforced by struct itself (struct.error becomes EncodeError); floats by
# one chained comparison each, which is False for NaN and for ±inf as well as out of bounds.


def _enum_value(kind: type[_E], value: int, name: str) -> _E:
    try:
        return kind(value)
    except ValueError:
        raise EncodeError(f"{name}={value!r} is not a {kind.__name__}") from None


def _check_int(value: int, hi: int, name: str) -> None:
    if not 0 <= value <= hi:
        raise EncodeError(f"{name}={value!r} outside 0..{hi}")


def _motion_payload(f: MotionFrame) -> bytes:
    b = MAX_SPEED_MM_S
    left, right, lift, arm = f.left_wheel_mm_s, f.right_wheel_mm_s, f.lift_mm_s, f.arm_mm_s
    if not (-b <= left <= b and -b <= right <= b and -b <= lift <= b and -b <= arm <= b):
        raise EncodeError(f"speeds {left, right, lift, arm} not finite within ±{b} mm/s")
    flags = int(f.flags)
    if flags & ~_VALID_FLAGS:
        raise EncodeError(f"reserved flag bits set: {flags:#x}")
    if f.outrigger not in _OUTRIGGER_VALUES:
        raise EncodeError(f"outrigger={f.outrigger!r} is not an Outrigger")
    return _MOTION.pack(left, right, lift, arm, f.outrigger, flags)


def _telemetry_payload(f: TelemetryFrame) -> bytes:
    if len(f.ranges_mm) != 4 or len(f.range_status) != 4:
        raise EncodeError("telemetry needs exactly four ranges and four statuses")
    v, x = MAX_SPEED_MM_S, MAX_POSITION_MM
    if not (-v <= f.left_wheel_mm_s <= v and -v <= f.right_wheel_mm_s <= v
            and -x <= f.lift_position_mm <= x and -x <= f.arm_position_mm <= x):  # fmt: skip
        raise EncodeError(f"telemetry float out of range or not finite: {f}")
    faults = int(f.faults)
    if faults & ~_VALID_FAULTS or f.outrigger not in _OUTRIGGER_STATE_VALUES:
        raise EncodeError(f"faults={faults:#x} outrigger={f.outrigger!r}")
    try:
        return _TELEMETRY.pack(
            *f.ranges_mm, *f.range_status, f.left_wheel_mm_s, f.right_wheel_mm_s,
            f.lift_position_mm, f.arm_position_mm, f.outrigger, faults, f.uptime_ms,
            f.last_command_seq,
        )  # fmt: skip
    except struct.error as exc:
        raise EncodeError(f"telemetry integer out of range: {exc}") from None


def _payload(frame: Frame) -> tuple[FrameType, bytes]:
    if isinstance(frame, MotionFrame):
        return FrameType.MOTION_COMMAND, _motion_payload(frame)
    if isinstance(frame, TelemetryFrame):
        return FrameType.TELEMETRY, _telemetry_payload(frame)
    if isinstance(frame, StopFrame):
        return FrameType.STOP, _STOP.pack(_enum_value(StopReason, frame.reason, "reason"))
    if isinstance(frame, ReadyFrame):
        _check_int(frame.protocol_version, 0xFF, "protocol_version")
        return FrameType.READY, _READY.pack(frame.protocol_version)
    raise EncodeError(f"not a frame: {frame!r}")


def encode_body(frame: Frame, seq: int) -> bytes:
    """``type | seq | payload | crc`` before COBS; raises EncodeError on a bad field."""
    _check_int(seq, SEQ_MODULUS - 1, "seq")
    ftype, payload = _payload(frame)
    data = _HEADER.pack(ftype, seq) + payload
    return data + _CRC.pack(binascii.crc_hqx(data, 0xFFFF))


def encode(frame: Frame, seq: int) -> bytes:
    """The frame as it goes on the wire: ``COBS(body)`` followed by the 0x00 delimiter."""
    return cobs_encode(encode_body(frame, seq)) + b"\x00"


# --- decoding -------------------------------------------------------------------------


def _finite(a: float, b: float, c: float, d: float) -> None:
    # NaN or ±inf in any term makes the sum NaN or ±inf, and that times 0 is NaN (!= 0);
    # four binary32 values cannot overflow a double, so finite inputs always give 0.0.
    if (a + b + c + d) * 0.0 != 0.0:
        raise FieldError("non-finite float")


def _decode_motion(p: bytes) -> MotionFrame:
    left, right, lift, arm, outrigger, flags = _MOTION.unpack(p)
    _finite(left, right, lift, arm)
    if outrigger > _MAX_OUTRIGGER or flags & ~_VALID_FLAGS:
        raise FieldError(f"outrigger={outrigger} flags={flags:#x}")
    return MotionFrame(left, right, lift, arm, _OUTRIGGERS[outrigger], _FLAGS[flags])


def _decode_telemetry(p: bytes) -> TelemetryFrame:
    v = _TELEMETRY.unpack(p)
    _finite(v[8], v[9], v[10], v[11])
    outrigger, faults = v[12], v[13]
    if outrigger > _MAX_OUTRIGGER_STATE or faults & ~_VALID_FAULTS:
        raise FieldError(f"outrigger={outrigger} faults={faults:#x}")
    return TelemetryFrame(
        (v[0], v[1], v[2], v[3]), (v[4], v[5], v[6], v[7]), v[8], v[9], v[10], v[11],
        _OUTRIGGER_STATES[outrigger], _FAULTS[faults], v[14], v[15],
    )  # fmt: skip


def _decode_stop(p: bytes) -> StopFrame:
    (reason,) = _STOP.unpack(p)
    if reason > _MAX_STOP_REASON:
        raise FieldError(f"stop reason {reason}")
    return StopFrame(StopReason(reason))


def _decode_ready(p: bytes) -> ReadyFrame:
    return ReadyFrame(_READY.unpack(p)[0])


_DECODERS: dict[FrameType, Callable[[bytes], Frame]] = {
    FrameType.MOTION_COMMAND: _decode_motion,
    FrameType.STOP: _decode_stop,
    FrameType.TELEMETRY: _decode_telemetry,
    FrameType.READY: _decode_ready,
}


def decode_body(body: bytes) -> Decoded:
    """Check and parse one un-stuffed body. Raises a ProtocolError subclass when invalid."""
    if len(body) < _MIN_BODY:
        raise LengthError(f"{len(body)} bytes is shorter than header + CRC")
    data, (crc,) = body[:-2], _CRC.unpack_from(body, len(body) - 2)
    if binascii.crc_hqx(data, 0xFFFF) != crc:
        raise CrcError(f"crc {crc:#06x} does not match")
    ftype, seq = _HEADER.unpack_from(data)
    kind = _KINDS.get(ftype)
    if kind is None:
        raise UnknownTypeError(f"type {ftype:#04x}")
    payload = data[_HEADER.size :]
    if len(payload) != _PAYLOAD_LEN[kind]:
        raise LengthError(f"{kind.name} payload is {len(payload)} bytes")
    return Decoded(seq, _DECODERS[kind](payload))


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
    """

    def __init__(self) -> None:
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
        parts = bytes(data).split(b"\x00")
        out: list[Decoded] = []
        first = parts[0]
        if self._discarding:
            self._discarding = False
            self._buf.clear()
        else:
            self._buf += first
            self._take(bytes(self._buf), out)
            self._buf.clear()
        for chunk in parts[1:-1]:
            self._take(chunk, out)
        self._append(parts[-1])
        return out

    def _append(self, data: bytes) -> None:
        if self._discarding:
            return
        self._buf += data
        if len(self._buf) > MAX_ENCODED_LEN:
            self.rejected[RejectReason.OVERFLOW] += 1
            self._discarding = True
            self._buf.clear()

    def _take(self, chunk: bytes, out: list[Decoded]) -> None:
        if not chunk:
            return
        if len(chunk) > MAX_ENCODED_LEN:
            self.rejected[RejectReason.OVERFLOW] += 1
            return
        try:
            out.append(decode_body(_cobs_unstuff(chunk)))
        except ProtocolError as exc:
            self.rejected[exc.reason] += 1
            return
        self.accepted += 1
