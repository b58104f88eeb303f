"""Serial codec: golden bytes from docs/protocol.md, COBS vectors, corruption and resync."""

from __future__ import annotations

import binascii
import json
import math
import struct
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.gateway import protocol as p


def crc_ccitt_false_bitwise(data: bytes) -> int:
    """Independent CRC-16/CCITT-FALSE from its definition (poly 0x1021, init 0xFFFF)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def h(text: str) -> bytes:
    return bytes.fromhex(text)


MOTION = p.MotionFrame(250.0, -250.0, 10.5, 0.0, p.Outrigger.DEPLOY, p.CommandFlags.NONE)
STOP = p.StopFrame(p.StopReason.STREAM_STALE)
READY = p.ReadyFrame(1)
TELEMETRY = p.TelemetryFrame(
    ranges_mm=(350, 8190, 1200, 65535),
    range_status=(0, 2, 0, 4),
    left_wheel_mm_s=249.5,
    right_wheel_mm_s=-250.0,
    lift_position_mm=120.0,
    arm_position_mm=3.5,
    outrigger=p.OutriggerState.DEPLOYED,
    faults=p.Fault.WATCHDOG_TRIPPED,
    uptime_ms=123456,
    last_command_seq=7,
)

# (frame, seq, body, wire) exactly as written in docs/protocol.md §4
GOLDEN: list[tuple[p.Frame, int, str, str]] = [
    (
        MOTION,
        0x1234,
        "01 34 12 00 00 7a 43 00 00 7a c3 00 00 28 41 00 00 00 00 02 00 88 2e",
        "04 01 34 12 01 03 7a 43 01 03 7a c3 01 03 28 41 01 01 01 02 02 03 88 2e 00",
    ),
    (STOP, 0x1234, "02 34 12 01 fd 05", "07 02 34 12 01 fd 05 00"),
    (READY, 0, "82 00 00 01 b1 a4", "02 82 01 04 01 b1 a4 00"),
    (
        TELEMETRY,
        0x1234,
        "81 34 12 5e 01 fe 1f b0 04 ff ff 00 02 00 04 00 80 79 43 00 00 7a c3 00 00 f0 42"
        " 00 00 60 40 02 01 00 40 e2 01 00 07 00 fc df",
        "0c 81 34 12 5e 01 fe 1f b0 04 ff ff 02 02 02 04 04 80 79 43 01 03 7a c3 01 03 f0 42"
        " 01 05 60 40 02 01 04 40 e2 01 02 07 03 fc df 00",
    ),
]


def test_crc_check_value_and_independent_implementation_agree() -> None:
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1
    assert crc_ccitt_false_bitwise(b"123456789") == 0x29B1


@pytest.mark.parametrize(("frame", "seq", "body", "wire"), GOLDEN)
def test_golden_body_and_wire_bytes(frame: p.Frame, seq: int, body: str, wire: str) -> None:
    assert p.encode_body(frame, seq) == h(body)
    assert p.encode(frame, seq) == h(wire)


@pytest.mark.parametrize(("frame", "seq", "body", "wire"), GOLDEN)
def test_golden_crc_is_little_endian_ccitt_false(
    frame: p.Frame, seq: int, body: str, wire: str
) -> None:
    raw = h(body)
    assert struct.unpack("<H", raw[-2:])[0] == crc_ccitt_false_bitwise(raw[:-2])


@pytest.mark.parametrize(("frame", "seq", "body", "wire"), GOLDEN)
def test_golden_wire_decodes_to_frame(frame: p.Frame, seq: int, body: str, wire: str) -> None:
    dec = p.Decoder()
    assert dec.feed(h(wire)) == [p.Decoded(seq, frame)]
    assert dec.rejected_total == 0


def test_frame_sizes_fit_the_mega_rx_buffer() -> None:
    sizes = {type(f).__name__: len(p.encode(f, 0xFFFF)) for f, *_ in GOLDEN}
    assert sizes == {"MotionFrame": 25, "StopFrame": 8, "ReadyFrame": 8, "TelemetryFrame": 44}
    assert max(sizes.values()) <= p.MAX_ENCODED_LEN


# --- COBS ---------------------------------------------------------------------------

COBS_VECTORS = [  # Cheshire & Baker / Wikipedia examples (without the delimiter)
    ("00", "01 01"),
    ("00 00", "01 01 01"),
    ("00 11 00", "01 02 11 01"),
    ("11 22 00 33", "03 11 22 02 33"),
    ("11 22 33 44", "05 11 22 33 44"),
    ("11 00 00 00", "02 11 01 01 01"),
]


@pytest.mark.parametrize(("raw", "enc"), COBS_VECTORS)
def test_cobs_published_vectors(raw: str, enc: str) -> None:
    assert p.cobs_encode(h(raw)) == h(enc)
    assert p.cobs_decode(h(enc)) == h(raw)


def test_cobs_long_blocks() -> None:
    block254 = bytes(range(1, 255))
    assert p.cobs_encode(block254) == b"\xff" + block254
    assert p.cobs_encode(b"\x00" + block254) == b"\x01\xff" + block254
    block255 = bytes(range(1, 256))
    assert p.cobs_encode(block255) == b"\xff" + block255[:254] + b"\x02\xff"
    assert p.cobs_decode(b"\xff" + block254) == block254
    assert p.cobs_decode(b"\xff" + block254 + b"\x01\x01") == block254 + b"\x00"


@settings(deadline=None)
@given(st.binary(max_size=600))
def test_cobs_round_trip_and_no_zero(data: bytes) -> None:
    enc = p.cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert p.cobs_decode(enc) == data


@pytest.mark.parametrize("bad", ["05 11 22", "00", "02 11 00", "03 11"])
def test_cobs_rejects_malformed(bad: str) -> None:
    with pytest.raises(p.CobsError):
        p.cobs_decode(h(bad))


# --- encoding errors -----------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [
        p.MotionFrame(math.nan, 0.0, 0.0, 0.0),
        p.MotionFrame(0.0, math.inf, 0.0, 0.0),
        p.MotionFrame(0.0, 0.0, 10_001.0, 0.0),
        p.MotionFrame(0.0, 0.0, 0.0, 0.0, flags=p.CommandFlags(0x04)),
        p.MotionFrame(0.0, 0.0, 0.0, 0.0, outrigger=7),  # type: ignore[arg-type]
        p.StopFrame(reason=9),  # type: ignore[arg-type]
        p.ReadyFrame(256),
        replace(TELEMETRY, ranges_mm=(0, 0, 0, 70000)),
        replace(TELEMETRY, range_status=(0, 0, 256, 0)),
        replace(TELEMETRY, faults=p.Fault(0x8000)),
        replace(TELEMETRY, uptime_ms=1 << 32),
        replace(TELEMETRY, last_command_seq=-1),
        replace(TELEMETRY, arm_position_mm=math.nan),
    ],
)
def test_encode_rejects_unrepresentable_fields(frame: p.Frame) -> None:
    with pytest.raises(p.EncodeError):
        p.encode(frame, 0)


@pytest.mark.parametrize("seq", [-1, 65536])
def test_encode_rejects_bad_seq(seq: int) -> None:
    with pytest.raises(p.EncodeError):
        p.encode(STOP, seq)


def test_seq_arithmetic_wraps() -> None:
    assert p.next_seq(65535) == 0
    assert p.seq_delta(0, 65535) == 1
    assert p.seq_delta(65535, 0) == -1
    assert p.seq_delta(5, 5) == 0
    assert p.seq_delta(32767, 0) == 32767
    assert p.seq_delta(32768, 0) == -32768


# --- decoder rejection reasons -------------------------------------------------------


def _wire_of_body(body: bytes) -> bytes:
    return p.cobs_encode(body) + b"\x00"


def _with_crc(data: bytes) -> bytes:
    return data + struct.pack("<H", binascii.crc_hqx(data, 0xFFFF))


MOTION_HDR = b"\x01\x00\x00"
NAN_MOTION = struct.pack("<ffffBB", math.nan, 0, 0, 0, 0, 0)
BAD_OUTRIGGER = struct.pack("<ffffBB", 0, 0, 0, 0, 3, 0)


@pytest.mark.parametrize(
    ("wire", "reason"),
    [
        (h("05 11 22 00"), p.RejectReason.BAD_COBS),
        (_wire_of_body(h("01 00 00")), p.RejectReason.BAD_LENGTH),
        (_wire_of_body(h(GOLDEN[1][2])[:-1] + b"\x06"), p.RejectReason.BAD_CRC),
        (_wire_of_body(_with_crc(h("7f 00 00 01"))), p.RejectReason.UNKNOWN_TYPE),
        (_wire_of_body(_with_crc(h("02 00 00 01 01"))), p.RejectReason.BAD_LENGTH),
        (_wire_of_body(_with_crc(h("02 00 00 09"))), p.RejectReason.BAD_VALUE),
        (_wire_of_body(_with_crc(MOTION_HDR + NAN_MOTION)), p.RejectReason.BAD_VALUE),
        (_wire_of_body(_with_crc(MOTION_HDR + BAD_OUTRIGGER)), p.RejectReason.BAD_VALUE),
        (b"\x01" * 65 + b"\x00", p.RejectReason.OVERFLOW),
    ],
)
def test_decoder_counts_each_reason(wire: bytes, reason: p.RejectReason) -> None:
    dec = p.Decoder()
    assert dec.feed(wire) == []
    assert dec.rejected == {reason: 1}


def test_decoder_ignores_empty_frames() -> None:
    dec = p.Decoder()
    assert dec.feed(b"\x00\x00" + p.encode(STOP, 1) + b"\x00") == [p.Decoded(1, STOP)]
    assert dec.rejected_total == 0


def test_overflow_discards_to_next_delimiter_across_feeds() -> None:
    dec = p.Decoder()
    for _ in range(10):
        assert dec.feed(b"\x01" * 30) == []
    good = p.encode(READY, 3)
    assert dec.feed(b"\x01\x01\x00" + good) == [p.Decoded(3, READY)]
    assert dec.rejected == {p.RejectReason.OVERFLOW: 1}


def test_byte_at_a_time_equals_one_feed() -> None:
    stream = b"".join(p.encode(f, i) for i, (f, *_) in enumerate(GOLDEN * 3))
    whole = p.Decoder().feed(stream)
    dec = p.Decoder()
    single = [d for i in range(len(stream)) for d in dec.feed(stream[i : i + 1])]
    assert single == whole
    assert len(whole) == len(GOLDEN) * 3


# --- corruption: exhaustive on the golden frames ---------------------------------------


def _accepted(wire: bytes) -> list[p.Decoded]:
    dec = p.Decoder()
    return dec.feed(wire + b"\x00")  # trailing delimiter closes any split-off remainder


@pytest.mark.parametrize(("frame", "seq", "body", "wire"), GOLDEN)
def test_every_single_byte_change_is_rejected(
    frame: p.Frame, seq: int, body: str, wire: str
) -> None:
    good = h(wire)
    for i in range(len(good) - 1):  # every byte but the delimiter
        for value in range(256):
            if value == good[i]:
                continue
            bad = good[:i] + bytes([value]) + good[i + 1 :]
            assert _accepted(bad) == [], (i, value)


@pytest.mark.parametrize(("frame", "seq", "body", "wire"), GOLDEN)
def test_every_bit_flip_is_rejected(frame: p.Frame, seq: int, body: str, wire: str) -> None:
    good = h(wire)
    for bit in range((len(good) - 1) * 8):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        assert _accepted(bytes(bad)) == [], bit


# --- property tests: random frames ----------------------------------------------------

f32 = st.floats(min_value=-10_000, max_value=10_000, width=32, allow_nan=False)
u16 = st.integers(0, 0xFFFF)
u8 = st.integers(0, 0xFF)

motion_frames = st.builds(
    p.MotionFrame,
    f32,
    f32,
    f32,
    f32,
    st.sampled_from(p.Outrigger),
    st.sampled_from(
        [p.CommandFlags.NONE, p.CommandFlags.EMERGENCY_STOP, p.CommandFlags.CLEAR_FAULTS]
    ),
)
telemetry_frames = st.builds(
    p.TelemetryFrame,
    st.tuples(u16, u16, u16, u16),
    st.tuples(u8, u8, u8, u8),
    f32,
    f32,
    f32,
    f32,
    st.sampled_from(p.OutriggerState),
    st.integers(0, 0x1FF).map(p.Fault),
    st.integers(0, 0xFFFF_FFFF),
    u16,
)
frames = st.one_of(
    motion_frames,
    telemetry_frames,
    st.builds(p.StopFrame, st.sampled_from(p.StopReason)),
    st.builds(p.ReadyFrame, u8),
)


@settings(deadline=None)
@given(frames, u16)
def test_round_trip(frame: p.Frame, seq: int) -> None:
    assert p.Decoder().feed(p.encode(frame, seq)) == [p.Decoded(seq, frame)]


@settings(deadline=None)
@given(frames, u16, st.data())
def test_random_single_byte_change_rejected(frame: p.Frame, seq: int, data: st.DataObject) -> None:
    good = p.encode(frame, seq)
    i = data.draw(st.integers(0, len(good) - 2))
    value = data.draw(st.integers(0, 255).filter(lambda v: v != good[i]))
    assert _accepted(good[:i] + bytes([value]) + good[i + 1 :]) == []


@settings(deadline=None)
@given(frames, u16, st.data())
def test_random_bit_flips_rejected(frame: p.Frame, seq: int, data: st.DataObject) -> None:
    good = bytearray(p.encode(frame, seq))
    bit = data.draw(st.integers(0, (len(good) - 1) * 8 - 1))
    good[bit // 8] ^= 1 << (bit % 8)
    assert _accepted(bytes(good)) == []


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(frames, u16), min_size=2, max_size=8),
    st.binary(min_size=1, max_size=80),
    st.data(),
)
def test_resync_after_garbage_loses_at_most_the_hit_frame(
    sent: list[tuple[p.Frame, int]], garbage: bytes, data: st.DataObject
) -> None:
    wires = [p.encode(f, s) for f, s in sent]
    stream = b"".join(wires)
    at = data.draw(st.integers(0, len(stream)))
    dirty = stream[:at] + garbage + stream[at:]
    chunking = data.draw(st.lists(st.integers(1, 40), max_size=20))
    dec = p.Decoder()
    got: list[p.Decoded] = []
    pos = 0
    for size in chunking:
        got += dec.feed(dirty[pos : pos + size])
        pos += size
    got += dec.feed(dirty[pos:])
    expected = [p.Decoded(s, f) for f, s in sent]
    # every accepted frame is one that was sent, in order (no garbage accepted) ...
    it = iter(expected)
    assert all(any(g == e for e in it) for g in got)
    # ... and at most the one frame the garbage landed in (or was glued to) is missing
    assert len(got) >= len(expected) - 1


@settings(deadline=None)
@given(st.lists(st.binary(max_size=100), max_size=20))
def test_feed_never_raises_and_buffer_stays_bounded(chunks: list[bytes]) -> None:
    dec = p.Decoder()
    for c in chunks:
        dec.feed(c)
        assert len(dec._buf) <= p.MAX_ENCODED_LEN


# --- firmware/vectors.json: the golden vectors the firmware's C tests read too ----------

VECTORS = json.loads(
    (Path(__file__).resolve().parents[2] / "firmware" / "vectors.json").read_text()
)
_KINDS: dict[str, type] = {
    "motion": p.MotionFrame,
    "stop": p.StopFrame,
    "telemetry": p.TelemetryFrame,
    "ready": p.ReadyFrame,
}


def _frame_of(kind: str, fields: dict[str, object]) -> p.Frame:
    args = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
    frame = _KINDS[kind](**args)
    assert isinstance(frame, p.MotionFrame | p.StopFrame | p.TelemetryFrame | p.ReadyFrame)
    return frame


def _named(decoded: list[p.Decoded]) -> list[str]:
    by_value = {(f["seq"], _frame_of(f["kind"], f["fields"])): f["name"] for f in VECTORS["frames"]}
    names = []
    for d in decoded:
        name = by_value.get((d.seq, d.frame))
        if name is None and d.frame == p.StopFrame(p.StopReason.EMERGENCY):
            name = f"stop_emergency_{d.seq:04x}"
        names.append(name or f"unnamed {d}")
    return names


def test_vectors_cover_every_type_and_reason() -> None:
    assert {f["type"] for f in VECTORS["frames"]} == {int(t) for t in p.FrameType}
    reasons = {r["host_reason"] for r in VECTORS["rejected"]} - {None}
    assert reasons == {str(r) for r in p.RejectReason}
    assert binascii.crc_hqx(VECTORS["crc_check"]["ascii"].encode(), 0xFFFF) == 0x29B1


@pytest.mark.parametrize("vec", VECTORS["frames"], ids=lambda v: v["name"])
def test_vector_frame_encodes_and_decodes(vec: dict[str, Any]) -> None:
    frame = _frame_of(vec["kind"], vec["fields"])
    assert p.encode_body(frame, vec["seq"]).hex() == vec["body"]
    assert p.encode(frame, vec["seq"]).hex() == vec["wire"]
    assert (
        crc_ccitt_false_bitwise(h(vec["body"])[:-2]) == struct.unpack("<H", h(vec["body"])[-2:])[0]
    )
    assert p.Decoder().feed(h(vec["wire"])) == [p.Decoded(vec["seq"], frame)]


@pytest.mark.parametrize("vec", VECTORS["rejected"], ids=lambda v: v["name"])
def test_vector_rejected_chunk_has_its_reason(vec: dict[str, Any]) -> None:
    dec = p.Decoder()
    out = dec.feed(h(vec["wire"]))
    if vec["host_reason"] is None:
        assert len(out) == 1 and dec.rejected_total == 0
    else:
        assert out == [] and dec.rejected == {p.RejectReason(vec["host_reason"]): 1}


@pytest.mark.parametrize("vec", VECTORS["streams"], ids=lambda v: v["name"])
def test_vector_stream_host_decoder(vec: dict[str, Any]) -> None:
    for step in (len(h(vec["wire"])), 1, 7):  # one feed, byte by byte, odd slices
        data, dec, out = h(vec["wire"]), p.Decoder(), []
        for i in range(0, len(data), step):
            out += dec.feed(data[i : i + step])
        assert _named(out) == vec["host"]["frames"]
        assert dict(dec.rejected) == vec["host"]["rejected"]


def test_decoder_obey_bad_stop_returns_an_emergency_stop_and_counts_it() -> None:
    bad = _wire_of_body(_with_crc(h("02 42 00 09")))
    dec = p.Decoder(obey_bad_stop=True)
    assert dec.feed(bad) == [p.Decoded(0x0042, p.StopFrame(p.StopReason.EMERGENCY))]
    assert dec.rejected == {p.RejectReason.BAD_VALUE: 1}
    assert p.Decoder().feed(bad) == []


@pytest.mark.parametrize("speed", [10_000.001, -10_000.001, 3.0e38])
def test_decoder_rejects_speeds_beyond_the_protocol_bound(speed: float) -> None:
    wire = _wire_of_body(_with_crc(MOTION_HDR + struct.pack("<ffffBB", 0, 0, speed, 0, 0, 0)))
    dec = p.Decoder()
    assert dec.feed(wire) == [] and dec.rejected == {p.RejectReason.BAD_VALUE: 1}
    edge = _wire_of_body(_with_crc(MOTION_HDR + struct.pack("<ffffBB", 0, 0, 10_000.0, 0, 0, 0)))
    assert len(p.Decoder().feed(edge)) == 1


def test_reset_cause_fault_bits_round_trip_and_bit_12_is_reserved() -> None:
    causes = p.Fault.WATCHDOG_RESET | p.Fault.BROWN_OUT_RESET | p.Fault.POWER_ON_RESET
    assert int(causes) == 0x0E00
    t = replace(TELEMETRY, faults=causes | p.Fault.WATCHDOG_TRIPPED)
    assert p.Decoder().feed(p.encode(t, 1)) == [p.Decoded(1, t)]
    with pytest.raises(p.EncodeError):
        p.encode(replace(TELEMETRY, faults=p.Fault(0x1000)), 1)
