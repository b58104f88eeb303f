"""Sans-IO codec for the Leptrino 6-axis force/torque sensor serial protocol (bytes in, frames out).

Protocol (Leptrino "通信フォーマット仕様書" Ver1.13, SPEC113 §2–7, as summarised in
``docs/sources.md`` §1):

* Frame on the wire: ``DLE STX <body, DLE-stuffed> DLE ETX <BCC>`` with DLE = 0x10,
  STX = 0x02, ETX = 0x03. A body byte 0x10 is sent twice (``10 10``). ``DLE NAK`` (``10 15``)
  is a negative acknowledge sent by the sensor when a command had a bad BCC.
* BCC = XOR of every *unstuffed* body byte and the ETX byte (0x03); the stuffing DLEs and the
  DLE before ETX are excluded (SPEC113 §2.3(2)). The BCC byte itself is not stuffed.
* Command body ``[len][0xFF][cmd][0x00][data…]``; response body ``[len][0xFF][cmd echo]
  [result][data…]``, ``len`` counting the whole body. Maximum body 128 bytes. Little-endian.
* Data frame (cmd 0x32 streaming, 0x30 handshake): 20-byte body, six int16 counts Fx Fy Fz
  Mx My Mz at offsets 4–15, status at offset 18 (bit0 ROM calibration error, bit1 sensor error,
  bit2 load beyond rating, bit5 external input on newer models).
* Counts: 0 = no load, ±10000 = ± rated value from command 0x2B (N, N·m); saturation at ±32000
  (SPEC113 §6.1). ``value = count × rated / 10000``.

The decoder resynchronises on the next ``DLE STX`` after any fault and never raises on input
bytes; everything it drops is counted by reason in :class:`DecoderStats`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum

DLE = 0x10
STX = 0x02
ETX = 0x03
NAK = 0x15
SENSOR_NO = 0xFF
MAX_BODY_LEN = 128  # SPEC113 §2.1: maximum message length
COUNTS_AT_RATED = 10000  # SPEC113 §6.1: ±10000 counts = ± rated load
COUNTS_SATURATION = 32000  # SPEC113 §6.1: output saturates at about 3.2 × rated
DATA_FRAME_LEN = 20
PRODUCT_INFO_V113_LEN = 32
PRODUCT_INFO_V131_LEN = 38
RATED_VALUES_LEN = 28
FILTER_REPLY_LEN = 8
ACK_LEN = 4

Counts = tuple[int, int, int, int, int, int]
Six = tuple[float, float, float, float, float, float]

_COUNTS = struct.Struct("<6h")
_RATED = struct.Struct("<6f")


class Command(IntEnum):
    """Command codes (SPEC113 §4–7)."""

    PRODUCT_INFO = 0x2A
    RATED_VALUES = 0x2B
    HANDSHAKE = 0x30
    START = 0x32
    STOP = 0x33
    SET_FILTER = 0xA6
    READ_FILTER = 0xB6


class Result(IntEnum):
    """Response result codes (SPEC113 §3)."""

    OK = 0x00
    BAD_LENGTH = 0x01
    UNDEFINED_COMMAND = 0x02
    BAD_SETTING = 0x03
    BAD_STATE = 0x04


class FilterCode(IntEnum):
    """Digital filter settings per SPEC113 (model-dependent; read back with 0xB6)."""

    OFF = 0
    HZ_10 = 1
    HZ_100 = 2
    HZ_200 = 3


class LeptrinoError(Exception):
    """Base of every error raised by this codec."""


class EncodeError(LeptrinoError):
    """A message that cannot be put on the wire (too long, value out of range)."""


class ParseError(LeptrinoError):
    """A well-framed body whose content does not match any known reply layout."""


# --------------------------------------------------------------------------- encoding


def bcc(body: bytes) -> int:
    """Block check character over an unstuffed body: XOR of all bytes and ETX."""
    value = ETX
    for byte in body:
        value ^= byte
    return value


def stuff(body: bytes) -> bytes:
    """Double every DLE byte (JIS X5002 code-independent mode)."""
    return body.replace(b"\x10", b"\x10\x10")


def encode_frame(body: bytes) -> bytes:
    """Wrap an unstuffed body into wire bytes ``DLE STX body DLE ETX BCC``."""
    if not 0 < len(body) <= MAX_BODY_LEN:
        raise EncodeError(f"body length {len(body)} outside 1..{MAX_BODY_LEN}")
    return b"\x10\x02" + stuff(body) + bytes((DLE, ETX, bcc(body)))


def encode_message(cmd: int, status: int = 0, data: bytes = b"") -> bytes:
    """Wire bytes for a body ``[len][0xFF][cmd][status][data]`` (command or reply)."""
    length = 4 + len(data)
    if length > MAX_BODY_LEN:
        raise EncodeError(f"message length {length} above {MAX_BODY_LEN}")
    return encode_frame(bytes((length, SENSOR_NO, cmd & 0xFF, status & 0xFF)) + data)


def request(cmd: Command) -> bytes:
    """A plain 4-byte command (product info, rated values, start, stop, read filter, sample)."""
    return encode_message(cmd)


def set_filter_request(code: int) -> bytes:
    """Set-filter command ``08 FF A6 00 <f> 00 00 00``; takes effect after a power cycle."""
    if not 0 <= code <= 0xFF:
        raise EncodeError(f"filter code {code} is not a byte")
    return encode_message(Command.SET_FILTER, 0, bytes((code, 0, 0, 0)))


# --------------------------------------------------------------------------- decoding


@dataclass(frozen=True, slots=True)
class Message:
    """One framed, BCC-checked, length-checked body (unstuffed)."""

    body: bytes


@dataclass(frozen=True, slots=True)
class Nak:
    """``DLE NAK``: the sensor rejected our last command's BCC; resend it."""


Frame = Message | Nak


@dataclass(slots=True)
class DecoderStats:
    """Counters of what the decoder accepted and rejected, by reason."""

    messages: int = 0
    naks: int = 0
    bad_bcc: int = 0
    bad_length: int = 0
    bad_escape: int = 0
    truncated: int = 0
    overlong: int = 0
    garbage_bytes: int = 0

    @property
    def rejected(self) -> int:
        """Frames started but not accepted, all reasons together."""
        return self.bad_bcc + self.bad_length + self.bad_escape + self.truncated + self.overlong


_IDLE, _IDLE_DLE, _BODY, _BODY_DLE, _BCC = range(5)


@dataclass(slots=True)
class FrameDecoder:
    """Incremental DLE-STX/DLE-ETX deframer; :meth:`feed` never raises on any input."""

    stats: DecoderStats = field(default_factory=DecoderStats)
    _state: int = _IDLE
    _body: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[Frame]:
        """Consume received bytes and return the complete frames they finish, in order."""
        out: list[Frame] = []
        i, n = 0, len(data)
        while i < n:
            if self._state == _BODY:
                i = self._copy_body(data, i)
                continue
            self._step(data[i], out)
            i += 1
        return out

    def _copy_body(self, data: bytes, i: int) -> int:
        # Fast path: copy everything up to the next DLE in one slice.
        j = data.find(b"\x10", i)
        end = len(data) if j < 0 else j
        self._body += data[i:end]
        if len(self._body) > MAX_BODY_LEN:
            self.stats.overlong += 1
            self._reset()
        elif j >= 0:
            self._state = _BODY_DLE
            return j + 1
        return end

    def _step(self, byte: int, out: list[Frame]) -> None:
        state = self._state
        if state == _IDLE:
            self._idle(byte)
        elif state == _IDLE_DLE:
            self._idle_dle(byte, out)
        elif state == _BODY_DLE:
            self._body_dle(byte)
        else:
            self._check(byte, out)

    def _idle(self, byte: int) -> None:
        if byte == DLE:
            self._state = _IDLE_DLE
        else:
            self.stats.garbage_bytes += 1

    def _idle_dle(self, byte: int, out: list[Frame]) -> None:
        if byte == STX:
            self._body.clear()
            self._state = _BODY
            return
        if byte == NAK:
            self.stats.naks += 1
            out.append(Nak())
        elif byte == DLE:
            # No stuffed pair exists outside a frame: the first DLE was stray, and this one
            # may open the next frame (a frame whose BCC is 0x10 ends with DLE).
            self.stats.garbage_bytes += 1
            return
        else:
            # A stray control code outside a frame: not a start.
            self.stats.garbage_bytes += 2
        self._state = _IDLE

    def _body_dle(self, byte: int) -> None:
        if byte == DLE:
            self._body.append(DLE)
            self._state = _BODY
        elif byte == ETX:
            self._state = _BCC
        elif byte == STX:
            # SPEC113 drivers restart on DLE STX where ETX was expected.
            self.stats.truncated += 1
            self._body.clear()
            self._state = _BODY
        else:
            self.stats.bad_escape += 1
            self._reset()

    def _check(self, byte: int, out: list[Frame]) -> None:
        body = bytes(self._body)
        self._reset()
        if byte != bcc(body):
            self.stats.bad_bcc += 1
        elif len(body) > MAX_BODY_LEN:
            self.stats.overlong += 1
        elif len(body) < ACK_LEN or body[0] != len(body):
            self.stats.bad_length += 1
        else:
            self.stats.messages += 1
            out.append(Message(body))

    def _reset(self) -> None:
        self._body.clear()
        self._state = _IDLE


# --------------------------------------------------------------------------- typed replies


@dataclass(frozen=True, slots=True)
class SensorStatus:
    """Status byte of a data frame (SPEC113 §6.1; bit5 per newer docs)."""

    raw: int

    @property
    def calibration_error(self) -> bool:
        """Bit0: ROM calibration data error."""
        return bool(self.raw & 0x01)

    @property
    def sensor_error(self) -> bool:
        """Bit1: sensor error."""
        return bool(self.raw & 0x02)

    @property
    def over_rated(self) -> bool:
        """Bit2: load beyond the rated range."""
        return bool(self.raw & 0x04)

    @property
    def external_input(self) -> bool:
        """Bit5: external input detected (supported models only)."""
        return bool(self.raw & 0x20)

    @property
    def fault(self) -> bool:
        """True when the reading must not be trusted (calibration or sensor error)."""
        return bool(self.raw & 0x03)


STATUS_CALIBRATION_ERROR = 0x01
STATUS_SENSOR_ERROR = 0x02
STATUS_OVER_RATED = 0x04


@dataclass(frozen=True, slots=True)
class Ack:
    """A 4-byte OK reply (start, stop, set filter)."""

    cmd: int


@dataclass(frozen=True, slots=True)
class ErrorReply:
    """A reply whose result is not OK; no data follows (SPEC113 §3)."""

    cmd: int
    result: int


@dataclass(frozen=True, slots=True)
class ProductInfo:
    """Reply to 0x2A: ASCII model, serial, firmware and (v1.31) output rate."""

    model: str
    serial: str
    firmware: str
    output_rate: str | None = None

    @property
    def output_rate_hz(self) -> float | None:
        """The output-rate field as a number [Hz], ``None`` when absent or not numeric."""
        if self.output_rate is None:
            return None
        try:
            return float(self.output_rate)
        except ValueError:
            return None


@dataclass(frozen=True, slots=True)
class RatedValues:
    """Reply to 0x2B: rated load per axis, Fx Fy Fz [N] then Mx My Mz [N·m]."""

    force_n: tuple[float, float, float]
    moment_nm: tuple[float, float, float]

    @property
    def all(self) -> Six:
        """The six values in wire order."""
        return (*self.force_n, *self.moment_nm)


@dataclass(frozen=True, slots=True)
class FilterSetting:
    """Reply to 0xB6: the current digital filter code."""

    code: int


@dataclass(frozen=True, slots=True)
class DataFrame:
    """One sample: six raw counts Fx Fy Fz Mx My Mz and the status byte."""

    counts: Counts
    status: SensorStatus
    cmd: int = Command.START


Reply = Ack | ErrorReply | ProductInfo | RatedValues | FilterSetting | DataFrame


def _ascii(raw: bytes) -> str:
    return raw.decode("ascii", errors="replace").rstrip(" \x00")


def _parse_product_info(body: bytes) -> ProductInfo:
    if len(body) not in (PRODUCT_INFO_V113_LEN, PRODUCT_INFO_V131_LEN):
        raise ParseError(f"product info length {len(body)}")
    rate = _ascii(body[32:38]).strip() if len(body) == PRODUCT_INFO_V131_LEN else None
    return ProductInfo(_ascii(body[4:20]), _ascii(body[20:28]), _ascii(body[28:32]), rate)


def _parse_rated(body: bytes) -> RatedValues:
    if len(body) != RATED_VALUES_LEN:
        raise ParseError(f"rated values length {len(body)}")
    v = _RATED.unpack_from(body, 4)
    return RatedValues((v[0], v[1], v[2]), (v[3], v[4], v[5]))


def _parse_data(body: bytes) -> DataFrame:
    if len(body) != DATA_FRAME_LEN:
        raise ParseError(f"data frame length {len(body)}")
    counts: Counts = _COUNTS.unpack_from(body, 4)
    return DataFrame(counts, SensorStatus(body[18]), body[2])


def _parse_filter(body: bytes) -> FilterSetting:
    if len(body) != FILTER_REPLY_LEN:
        raise ParseError(f"filter reply length {len(body)}")
    return FilterSetting(body[4])


_DATA_PARSERS: dict[int, Callable[[bytes], Reply]] = {
    Command.PRODUCT_INFO: _parse_product_info,
    Command.RATED_VALUES: _parse_rated,
    Command.READ_FILTER: _parse_filter,
    Command.HANDSHAKE: _parse_data,
}


def parse_reply(body: bytes) -> Reply:
    """Interpret a framed reply body by its cmd echo, result and length.

    Raises :class:`ParseError` when the layout does not match what the command returns.
    """
    if len(body) < ACK_LEN or body[0] != len(body) or body[1] != SENSOR_NO:
        raise ParseError(f"bad reply header {body[:4].hex(' ')}")
    cmd, result = body[2], body[3]
    if result != Result.OK:
        if len(body) != ACK_LEN:
            raise ParseError(f"error reply with data, length {len(body)}")
        return ErrorReply(cmd, result)
    if cmd == Command.START and len(body) == DATA_FRAME_LEN:
        return _parse_data(body)
    if len(body) == ACK_LEN and cmd in (Command.START, Command.STOP, Command.SET_FILTER):
        return Ack(cmd)
    parser = _DATA_PARSERS.get(cmd)
    if parser is None:
        raise ParseError(f"unexpected reply cmd 0x{cmd:02X} length {len(body)}")
    return parser(body)


def parse_data_body(body: bytes) -> DataFrame | None:
    """Fast path for streaming: the data frame in ``body``, or ``None`` if it is not one."""
    if len(body) != DATA_FRAME_LEN or body[3] != Result.OK or body[1] != SENSOR_NO:
        return None
    if body[2] not in (Command.START, Command.HANDSHAKE):
        return None
    return _parse_data(body)


# --------------------------------------------------------------------------- device side


def encode_ack(cmd: int, result: int = Result.OK) -> bytes:
    """A 4-byte reply (ack or error)."""
    return encode_message(cmd, result)


def encode_product_info(info: ProductInfo) -> bytes:
    """Reply to 0x2A; includes the v1.31 output-rate field when ``info.output_rate`` is set."""
    data = (
        info.model.encode("ascii").ljust(16)[:16]
        + info.serial.encode("ascii").ljust(8)[:8]
        + info.firmware.encode("ascii").ljust(4)[:4]
    )
    if info.output_rate is not None:
        data += info.output_rate.encode("ascii").rjust(6)[:6]
    return encode_message(Command.PRODUCT_INFO, Result.OK, data)


def encode_rated_values(rated: RatedValues) -> bytes:
    """Reply to 0x2B: six little-endian float32."""
    return encode_message(Command.RATED_VALUES, Result.OK, _RATED.pack(*rated.all))


def encode_filter_setting(code: int) -> bytes:
    """Reply to 0xB6."""
    return encode_message(Command.READ_FILTER, Result.OK, bytes((code & 0xFF, 0, 0, 0)))


def encode_data_body(counts: Counts, status: int = 0, cmd: int = Command.START) -> bytes:
    """The unstuffed 20-byte data body (reserved bytes zero)."""
    try:
        packed = _COUNTS.pack(*counts)
    except struct.error as exc:
        raise EncodeError(f"counts {counts} not int16") from exc
    return bytes((DATA_FRAME_LEN, SENSOR_NO, cmd, 0)) + packed + bytes((0, 0, status & 0xFF, 0))


def encode_data_frame(counts: Counts, status: int = 0, cmd: int = Command.START) -> bytes:
    """Wire bytes of one data frame."""
    return encode_frame(encode_data_body(counts, status, cmd))


# --------------------------------------------------------------------------- scaling


def counts_to_si(counts: Counts, rated: RatedValues) -> Six:
    """Counts → Fx Fy Fz [N], Mx My Mz [N·m] through the rated values (±10000 = rated)."""
    r = rated.all
    return (
        counts[0] * r[0] / COUNTS_AT_RATED,
        counts[1] * r[1] / COUNTS_AT_RATED,
        counts[2] * r[2] / COUNTS_AT_RATED,
        counts[3] * r[3] / COUNTS_AT_RATED,
        counts[4] * r[4] / COUNTS_AT_RATED,
        counts[5] * r[5] / COUNTS_AT_RATED,
    )


def si_to_counts(values: Six, rated: RatedValues) -> tuple[Counts, int]:
    """N / N·m → counts (rounded, saturated at ±32000) and the over-rated status bit."""
    raw = [v * COUNTS_AT_RATED / r for v, r in zip(values, rated.all, strict=True)]
    counts = tuple(max(-COUNTS_SATURATION, min(COUNTS_SATURATION, round(c))) for c in raw)
    over = any(abs(c) > COUNTS_AT_RATED for c in raw)
    return (counts[0], counts[1], counts[2], counts[3], counts[4], counts[5]), (
        STATUS_OVER_RATED if over else 0
    )
