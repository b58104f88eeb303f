"""Leptrino codec: golden bytes (docs/sources.md §1.4), framing faults, typed replies, scaling."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.leader_sensor import leptrino as lp

# docs/sources.md §1.4 (the start and stop frames are also literals in open-source drivers).
GOLDEN = {
    lp.Command.PRODUCT_INFO: "10 02 04 FF 2A 00 10 03 D2",
    lp.Command.RATED_VALUES: "10 02 04 FF 2B 00 10 03 D3",
    lp.Command.HANDSHAKE: "10 02 04 FF 30 00 10 03 C8",
    lp.Command.START: "10 02 04 FF 32 00 10 03 CA",
    lp.Command.STOP: "10 02 04 FF 33 00 10 03 CB",
    lp.Command.READ_FILTER: "10 02 04 FF B6 00 10 03 4E",
}
GOLDEN_FILTER = {0: 0x52, 1: 0x53, 2: 0x50, 3: 0x51}

RATED = lp.RatedValues((500.0, 500.0, 500.0), (4.0, 4.0, 4.0))


@pytest.mark.parametrize(("cmd", "wire"), list(GOLDEN.items()))
def test_plain_commands_match_golden_bytes(cmd: lp.Command, wire: str) -> None:
    assert lp.request(cmd) == bytes.fromhex(wire)


@pytest.mark.parametrize(("code", "check"), list(GOLDEN_FILTER.items()))
def test_set_filter_matches_golden_bytes(code: int, check: int) -> None:
    expected = bytes.fromhex(f"10 02 08 FF A6 00 0{code} 00 00 00 10 03") + bytes((check,))
    assert lp.set_filter_request(code) == expected


@pytest.mark.parametrize("wire", [*GOLDEN.values()])
def test_golden_commands_decode_back(wire: str) -> None:
    dec = lp.FrameDecoder()
    frames = dec.feed(bytes.fromhex(wire))
    assert frames == [lp.Message(bytes.fromhex(wire)[2:6])]


def test_dle_in_body_is_stuffed_and_excluded_from_bcc() -> None:
    # Fx = 0x1010 puts two DLE bytes in the body.
    body = lp.encode_data_body((0x1010, 0, 0, 0, 0, 0), status=0)
    wire = lp.encode_frame(body)
    assert b"\x10\x10\x10\x10" in wire
    assert len(wire) == 25 + 2  # docs/sources.md §1.5: 25 bytes plus one per DLE in the body
    assert wire[-1] == lp.bcc(body)
    assert lp.FrameDecoder().feed(wire) == [lp.Message(body)]


def test_bcc_follows_spec_not_the_strip_every_dle_variant() -> None:
    body = bytes((0x05, 0xFF, 0x10, 0x00, 0x01))
    assert lp.bcc(body) == 0xE8  # 03^05^FF^10^00^01 by hand
    assert lp.encode_frame(body)[-1] == 0xE8
    # The disagreeing sample dropped every 0x10 before XOR; that would differ here.
    assert lp.bcc(body) != lp.bcc(body.replace(b"\x10", b""))


def test_data_frame_round_trip_with_status_bits() -> None:
    counts: lp.Counts = (10000, -10000, 32000, -32000, 1, 0x1010)
    wire = lp.encode_data_frame(counts, status=0b0010_0111)
    (frame,) = lp.FrameDecoder().feed(wire)
    assert isinstance(frame, lp.Message)
    reply = lp.parse_reply(frame.body)
    assert isinstance(reply, lp.DataFrame)
    assert reply.counts == counts
    st_ = reply.status
    assert (st_.calibration_error, st_.sensor_error, st_.over_rated, st_.external_input) == (
        True,
        True,
        True,
        True,
    )
    assert lp.parse_data_body(frame.body) == reply


def test_status_bits_individually() -> None:
    assert lp.SensorStatus(0x04).over_rated and not lp.SensorStatus(0x04).fault
    assert lp.SensorStatus(0x02).sensor_error and lp.SensorStatus(0x02).fault
    assert lp.SensorStatus(0x01).calibration_error and lp.SensorStatus(0x01).fault
    assert not lp.SensorStatus(0x00).fault


def test_product_info_v113_and_v131() -> None:
    for rate in (None, "1200"):
        info = lp.ProductInfo("FFS055YA501U6", "AB123456", "1.31", rate)
        (frame,) = lp.FrameDecoder().feed(lp.encode_product_info(info))
        assert isinstance(frame, lp.Message)
        assert frame.body[0] == (32 if rate is None else 38)
        assert lp.parse_reply(frame.body) == info
    assert lp.ProductInfo("m", "s", "f", "1200").output_rate_hz == 1200.0
    assert lp.ProductInfo("m", "s", "f", "abc").output_rate_hz is None


def test_rated_values_reply_layout() -> None:
    wire = lp.encode_rated_values(RATED)
    (frame,) = lp.FrameDecoder().feed(wire)
    assert isinstance(frame, lp.Message)
    assert frame.body[:4] == bytes.fromhex("1C FF 2B 00")
    assert struct.unpack("<6f", frame.body[4:]) == RATED.all
    assert lp.parse_reply(frame.body) == RATED


def test_acks_errors_and_filter_replies() -> None:
    assert lp.parse_reply(bytes.fromhex("04 FF 32 00")) == lp.Ack(0x32)
    assert lp.parse_reply(bytes.fromhex("04 FF 33 00")) == lp.Ack(0x33)
    assert lp.parse_reply(bytes.fromhex("04 FF 2A 04")) == lp.ErrorReply(0x2A, 4)
    assert lp.parse_reply(bytes.fromhex("08 FF B6 00 02 00 00 00")) == lp.FilterSetting(2)


@pytest.mark.parametrize(
    "body",
    [
        "05 FF 2A 00",  # length byte disagrees
        "04 00 2A 00",  # not sensor 0xFF
        "05 FF 2A 04 00",  # error reply carrying data
        "0A FF 2A 00 00 00 00 00 00 00",  # product info of a wrong size
        "04 FF 99 00",  # unknown command
        "05 FF 2B 00 00",  # rated values too short
    ],
)
def test_parse_reply_rejects_bad_layouts(body: str) -> None:
    with pytest.raises(lp.ParseError):
        lp.parse_reply(bytes.fromhex(body))


def test_counts_to_si_uses_rated_values() -> None:
    si = lp.counts_to_si((10000, -5000, 0, 10000, -2500, 1), RATED)
    assert si == pytest.approx((500.0, -250.0, 0.0, 4.0, -1.0, 4e-4))


def test_si_to_counts_saturates_and_flags_over_rated() -> None:
    counts, status = lp.si_to_counts((100.0, 0.0, 0.0, 0.0, 0.0, 0.5), RATED)
    assert counts == (2000, 0, 0, 0, 0, 1250) and status == 0
    counts, status = lp.si_to_counts((2000.0, 0.0, -600.0, 0.0, 0.0, 0.0), RATED)
    assert counts == (32000, 0, -12000, 0, 0, 0) and status == lp.STATUS_OVER_RATED


# --------------------------------------------------------------------------- framing faults


def _stream(*parts: bytes) -> bytes:
    return b"".join(parts)


GOOD = lp.encode_data_frame((1, 2, 3, 4, 5, 6))
GOOD_BODY = lp.encode_data_body((1, 2, 3, 4, 5, 6))


def test_bad_bcc_rejected_and_stream_resyncs() -> None:
    bad = GOOD[:-1] + bytes((GOOD[-1] ^ 0x01,))
    dec = lp.FrameDecoder()
    assert dec.feed(_stream(bad, GOOD)) == [lp.Message(GOOD_BODY)]
    assert dec.stats.bad_bcc == 1 and dec.stats.messages == 1


def test_truncated_frame_restarts_on_dle_stx() -> None:
    dec = lp.FrameDecoder()
    assert dec.feed(_stream(GOOD[:11], GOOD)) == [lp.Message(GOOD_BODY)]
    assert dec.stats.truncated == 1


def test_garbage_between_frames_is_counted() -> None:
    dec = lp.FrameDecoder()
    frames = dec.feed(_stream(b"\xaa\x55\x03", GOOD, b"\x10\x10\x00", GOOD))
    assert frames == [lp.Message(GOOD_BODY)] * 2
    assert dec.stats.garbage_bytes == 6


def test_nak_reported_outside_frames_bad_escape_inside() -> None:
    dec = lp.FrameDecoder()
    assert dec.feed(b"\x10\x15") == [lp.Nak()]
    assert dec.feed(b"\x10\x02\x04\xff\x10\x15\x00") == []
    assert dec.stats.naks == 1 and dec.stats.bad_escape == 1


def test_length_byte_mismatch_rejected_even_with_good_bcc() -> None:
    body = bytes.fromhex("05 FF 32 00")
    dec = lp.FrameDecoder()
    assert dec.feed(lp.encode_frame(body)) == []
    assert dec.stats.bad_length == 1


def test_overlong_body_rejected() -> None:
    dec = lp.FrameDecoder()
    assert dec.feed(b"\x10\x02" + b"\x01" * 200 + b"\x10\x03\x00" + GOOD) == [lp.Message(GOOD_BODY)]
    assert dec.stats.overlong == 1


def test_byte_at_a_time_equals_bulk() -> None:
    wire = _stream(GOOD, lp.encode_data_frame((0x1010, -1, 0, 0, 0, 0x10)), GOOD)
    bulk = lp.FrameDecoder().feed(wire)
    dec = lp.FrameDecoder()
    single = [f for b in wire for f in dec.feed(bytes((b,)))]
    assert single == bulk and len(bulk) == 3


def test_encode_rejects_out_of_range() -> None:
    with pytest.raises(lp.EncodeError):
        lp.encode_frame(b"")
    with pytest.raises(lp.EncodeError):
        lp.encode_message(0x2A, 0, bytes(125))
    with pytest.raises(lp.EncodeError):
        lp.encode_data_body((40000, 0, 0, 0, 0, 0))
    with pytest.raises(lp.EncodeError):
        lp.set_filter_request(256)


# --------------------------------------------------------------------------- properties

int16 = st.integers(-32768, 32767)
counts_st = st.tuples(int16, int16, int16, int16, int16, int16)
bodies = st.builds(lambda c, s: lp.encode_data_body(c, s), counts_st, st.integers(0, 255))
byte_flip = st.integers(1, 255)
no_dle_garbage = st.binary(max_size=40).map(lambda b: b.replace(b"\x10", b""))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(no_dle_garbage, bodies), max_size=12), st.integers(1, 64))
def test_valid_frames_amid_garbage_are_all_recovered(
    parts: list[tuple[bytes, bytes]], chunk: int
) -> None:
    wire = b"".join(g + lp.encode_frame(b) for g, b in parts)
    dec = lp.FrameDecoder()
    out = [f for i in range(0, len(wire), chunk) for f in dec.feed(wire[i : i + chunk])]
    assert out == [lp.Message(b) for _, b in parts]
    assert dec.stats.rejected == 0


@settings(max_examples=120, deadline=None)
@given(
    st.lists(
        st.tuples(no_dle_garbage, bodies, st.none() | st.tuples(st.integers(0), byte_flip)),
        min_size=1,
        max_size=10,
    )
)
def test_corrupted_frames_are_never_accepted(
    parts: list[tuple[bytes, bytes, tuple[int, int] | None]],
) -> None:
    """Each frame is intact or has one byte XOR-ed; intact frames after an intact one survive."""
    wire = bytearray()
    expected: list[bytes] = []
    previous_intact = True
    for garbage, body, hit in parts:
        frame = bytearray(lp.encode_frame(body))
        if hit is not None:
            frame[hit[0] % len(frame)] ^= hit[1]
        elif previous_intact:
            expected.append(body)
        previous_intact = hit is None
        wire += garbage + frame
    out = lp.FrameDecoder().feed(bytes(wire))
    intact = {b for _, b, hit in parts if hit is None}
    accepted = [f.body for f in out if isinstance(f, lp.Message)]
    assert all(b in intact for b in accepted)
    remaining = iter(accepted)
    assert all(any(e == a for a in remaining) for e in expected)  # expected ⊆ accepted, in order


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=600))
def test_arbitrary_bytes_never_raise_and_accept_only_checked_frames(data: bytes) -> None:
    dec = lp.FrameDecoder()
    for f in dec.feed(data):
        if isinstance(f, lp.Message):
            assert f.body[0] == len(f.body) <= lp.MAX_BODY_LEN
            assert lp.encode_frame(f.body)[2:-3].replace(b"\x10\x10", b"\x10") == f.body
    s = dec.stats
    assert s.garbage_bytes <= len(data)
