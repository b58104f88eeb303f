"""The simavr harness's control protocol (services/sim_follower/simavr_link.py) and the body's
conversions of driver step rates, without a harness."""

from __future__ import annotations

import struct

import pytest

from services.sim_follower import mechanics as mech
from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_body import axis_speeds


def _status(speeds: tuple[float, ...], cycle: int = 16_000) -> bytes:
    head = struct.pack("<QIIIHHII", cycle, 10, 1, 44, 1, 1, 7, 1234)
    drivers = b"".join(struct.pack("<fiHH", v, 128, 0x7E03, 0) for v in speeds)
    tofs = b"".join(struct.pack("<BBH", 0x30 + i, 0x0F, 3) for i in range(4))
    payload = head + drivers + tofs + bytes([3, 15, 31, 0]) + (99).to_bytes(8, "little")
    return struct.pack("<BH", ord("S"), len(payload)) + payload


def test_decoder_splits_records_across_feeds_and_counts_bad_ones() -> None:
    data = (
        struct.pack("<BH", ord("H"), 9)
        + struct.pack("<BII", 1, 16_000_000, 2000)
        + struct.pack("<BH", ord("U"), 10)
        + (123).to_bytes(8, "little")
        + b"\x02\x82"
        + struct.pack("<BH", ord("Z"), 1)
        + b"\x00"  # unknown type: counted, skipped
        + _status((1.0, 2.0, 3.0, 4.0, 5.0))
    )
    dec = link.RecordDecoder()
    out = [r for i in range(len(data)) for r in dec.feed(data[i : i + 1])]
    assert out[0] == link.Hello(1, 16_000_000, 2000)
    assert out[1] == link.UartOut(123, b"\x02\x82")
    st = out[2]
    assert isinstance(st, link.Status)
    assert st.cycle == 16_000 and st.rx_fed == 10 and st.boots == 1 and st.xon
    assert [d.speed_steps_s for d in st.drivers] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert [t.addr for t in st.tofs] == [0x30, 0x31, 0x32, 0x33]
    assert st.tofs[0].ready and st.pink == 3 and st.cs == 31 and st.last_feed_cycle == 99
    assert dec.errors == 1


def test_encoders() -> None:
    assert link.uart(b"") == b""
    big = link.uart(bytes(5000))
    assert big[:3] == b"U\x00\x10" and big[3 + 4096 : 3 + 4096 + 3] == b"U\x88\x03"
    assert link.reset() == b"X\x00\x00"
    assert link.reset(200_000) == b"X\x04\x00" + struct.pack("<I", 200_000)
    assert link.switches(True, False) == b"K\x01\x00\x01"
    r = link.ranges([(350, 0), (8190, 2), (70000, 3), (-5, 9)])
    assert r == b"R\x0c\x00" + struct.pack("<HBHBHBHB", 350, 11, 8190, 4, 65535, 8, 0, 0)
    with pytest.raises(ValueError):
        link.ranges([(1, 0)])


def test_axis_speeds_use_the_firmware_constants() -> None:
    steps = tuple(s * 100.0 for s in mech.STEPS_PER_MM)  # 100 mm/s on every axis
    dec = link.RecordDecoder()
    (st,) = dec.feed(_status(steps))
    assert isinstance(st, link.Status)
    v = axis_speeds(st)
    for got in (v.left_mps, v.right_mps, v.lift_mps, v.arm_mps, v.outrigger_mps):
        assert got == pytest.approx(0.1, rel=1e-6)
