"""The simavr harness's board models, byte by byte, through a probe firmware on the real
simulated ATmega2560 (firmware/sim/test/probe.c): L6470 on SPI (commands, ramps, the CS
rule), VL53L0X on TWI (XSHUT, address change, continuous ranging), end switches, reset."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_process import Harness
from tests.firmware.simavr_helpers import HARNESS, PROBE, Pump, build_harness

SPD_PER_STEP_S = 67.108864


@pytest.fixture(scope="module")
def built() -> None:
    build_harness()


@pytest.fixture
def probe(built: None) -> Iterator[Pump]:
    h = Harness(PROBE, HARNESS, speed=0, report_us=1000)
    p = Pump(h)
    p.until(lambda: bytes(p.uart[:2]) == b"P\x00")
    del p.uart[:]
    try:
        yield p
    finally:
        h.close()


def req(p: Pump, op: str, payload: list[int]) -> bytes:
    """One probe request; its reply payload."""
    start = len(p.uart)
    p.h.send(link.uart(bytes([ord(op), len(payload), *payload])))
    p.until(lambda: len(p.uart) >= start + 2 and len(p.uart) >= start + 2 + p.uart[start + 1])
    reply = bytes(p.uart[start:])
    assert reply[0] == ord(op)
    return reply[2 : 2 + reply[1]]


def spi(p: Pump, cs: int, data: list[int], hold: bool = False) -> bytes:
    return req(p, "S", [cs | (0x80 if hold else 0), *data])


def run(p: Pump, motor: int, steps_s: float, forward: bool = True) -> None:
    spd = round(steps_s * SPD_PER_STEP_S)
    spi(p, motor, [0x50 | int(forward), spd >> 16 & 0xFF, spd >> 8 & 0xFF, spd & 0xFF])


def settle(p: Pump, sim_s: float) -> None:
    t0 = p.sim_s()
    p.until(lambda: p.sim_s() >= t0 + sim_s)


def test_l6470_get_status_flags_uvlo_at_power_up_then_clears(probe: Pump) -> None:
    first = spi(probe, 0, [0xD0, 0, 0])
    second = spi(probe, 0, [0xD0, 0, 0])
    s1, s2 = first[1] << 8 | first[2], second[1] << 8 | second[2]
    assert s1 & 0x0001  # HiZ after power-up
    assert not s1 & 0x0200  # UVLO active (low) from the power-up
    assert s2 & 0x0200  # cleared by the first GetStatus
    assert s2 & 0x1800 == 0x1800  # no thermal shutdown, no overcurrent


def test_l6470_run_ramps_on_acc_and_clamps_to_max_speed(probe: Pump) -> None:
    # MAX_SPEED to 2000 step/s (reg 132 -> 2014 step/s), ACC 1000 step/s^2 (reg 69).
    spi(probe, 1, [0x07, 0, 132])
    spi(probe, 1, [0x05, 0, 69])
    run(probe, 1, 1500)
    settle(probe, 0.5)
    v_mid = probe.last.drivers[1].speed_steps_s
    assert 300 < v_mid < 1000, v_mid  # ramping at ~1004 step/s^2, not there yet
    settle(probe, 1.2)
    assert probe.last.drivers[1].speed_steps_s == pytest.approx(1500, abs=0.1)
    run(probe, 1, 5000)  # beyond MAX_SPEED
    settle(probe, 1.0)
    assert probe.last.drivers[1].speed_steps_s == pytest.approx(132 / 0.065536, rel=1e-3)
    got = spi(probe, 1, [0x24, 0, 0, 0])  # GetParam SPEED
    assert (got[1] << 16 | got[2] << 8 | got[3]) == pytest.approx(132 * 1024, abs=2)


def test_l6470_softstop_ramps_down_hardstop_is_immediate(probe: Pump) -> None:
    for m in (0, 2):
        spi(probe, m, [0x06, 0x00, 0x45])  # DEC ~1004 step/s^2 (written while stopped)
        run(probe, m, 900)
    settle(probe, 1.2)
    spi(probe, 0, [0xB0])  # SoftStop
    spi(probe, 2, [0xB8])  # HardStop
    settle(probe, 0.3)
    assert probe.last.drivers[2].speed_steps_s == 0.0
    assert 300 < probe.last.drivers[0].speed_steps_s < 900  # still decelerating
    settle(probe, 1.0)
    assert probe.last.drivers[0].speed_steps_s == 0.0
    pos = spi(probe, 0, [0x21, 0, 0, 0])  # GetParam ABS_POS, microsteps
    abs_pos = pos[1] << 16 | pos[2] << 8 | pos[3]
    assert abs_pos == probe.last.drivers[0].abs_pos > 0


def test_l6470_cs_held_low_across_bytes_only_echoes(probe: Pump) -> None:
    run(probe, 3, 500)
    settle(probe, 1.0)
    echoed = spi(probe, 3, [0xB8, 0x00], hold=True)  # HardStop, but CS never rises between
    settle(probe, 0.05)
    assert echoed[1] == 0xB8  # the first byte came straight back
    assert probe.last.drivers[3].speed_steps_s > 400  # and the stop did not happen
    assert probe.last.drivers[3].echoed >= 1
    spi(probe, 3, [0xB8])
    settle(probe, 0.01)
    assert probe.last.drivers[3].speed_steps_s == 0.0


def test_l6470_run_reverses_on_the_fly_and_hardhiz(probe: Pump) -> None:
    run(probe, 4, 400)
    settle(probe, 1.0)
    run(probe, 4, 400, forward=False)
    settle(probe, 2.0)
    assert probe.last.drivers[4].speed_steps_s == pytest.approx(-400, abs=0.1)
    spi(probe, 4, [0xA8])
    settle(probe, 0.01)
    assert probe.last.drivers[4].speed_steps_s == 0.0 and probe.last.drivers[4].hiz


def test_vl53l0x_xshut_address_change_and_continuous_ranging(probe: Pump) -> None:
    # tBOOT (1.2 ms) after power-up: unpaced, a request can reach the MCU sooner than that
    # in simulated time when the host is slow to send it.
    settle(probe, 0.002)
    assert req(probe, "R", [0x29, 0xC0, 1]) == b"\x00\xee"  # all four up at 0x29 (floating)
    req(probe, "A", [0x0F, 0x00])  # every XSHUT low: all in reset
    settle(probe, 0.002)
    assert req(probe, "R", [0x29, 0xC0, 1])[0] == 1  # nobody answers
    for i in range(4):  # release one at a time, as the firmware must
        req(probe, "A", [0x0F, (1 << (i + 1)) - 1])
        settle(probe, 0.002)  # tBOOT 1.2 ms
        assert req(probe, "W", [0x29, 0x8A, 0x30 + i]) == b"\x00"
    settle(probe, 0.002)
    assert [t.addr for t in probe.last.tofs] == [0x30, 0x31, 0x32, 0x33]
    assert req(probe, "R", [0x29, 0xC0, 1])[0] == 1
    probe.h.send(link.ranges([(350, 0), (8190, 2), (1200, 0), (40, 3)]))
    assert req(probe, "R", [0x30, 0x13, 1]) == b"\x00\x00"  # not ranging: no sample
    assert probe.last.tofs[0].samples == 0 and not probe.last.tofs[0].continuous
    for i in range(4):
        assert req(probe, "W", [0x30 + i, 0x00, 0x02]) == b"\x00"  # continuous
    settle(probe, 0.04)
    got = [req(probe, "R", [0x30 + i, 0x13, 13]) for i in range(4)]
    assert all(g[1] & 0x07 for g in got)  # sample ready
    ranges = [g[12] << 8 | g[13] for g in got]  # 0x1E..0x1F, auto-increment from 0x13
    assert ranges == [350, 8190, 1200, 40]
    assert [(g[2] >> 3) & 0x0F for g in got] == [11, 4, 11, 8]  # device status bits 6:3
    a = probe.last
    req(probe, "W", [0x31, 0x00, 0x00])  # back sensor stopped
    req(probe, "W", [0x31, 0x0B, 0x01])  # SYSTEM_INTERRUPT_CLEAR
    assert req(probe, "R", [0x31, 0x13, 1]) == b"\x00\x00"
    settle(probe, 0.5)
    b = probe.last
    expected = (b.cycle - a.cycle) / 16e6 / 0.033  # one sample every 33 ms simulated
    assert abs(b.tofs[0].samples - a.tofs[0].samples - expected) <= 1
    req(probe, "A", [0x0F, 0x0E])  # front back into reset: it forgets its address
    settle(probe, 0.002)
    assert req(probe, "R", [0x30, 0xC0, 1])[0] == 1


def test_switches_and_reset(probe: Pump) -> None:
    assert req(probe, "K", []) == b"\x03"  # both open: pulled up
    probe.h.send(link.switches(True, False))
    assert req(probe, "K", []) == b"\x02"
    probe.h.send(link.switches(False, True))
    assert req(probe, "K", []) == b"\x01"
    boots = probe.last.boots
    start = len(probe.uart)
    probe.h.send(link.reset(hold_us=50_000))
    probe.until(lambda: bytes(probe.uart[start : start + 2]) == b"P\x00")
    probe.until(lambda: probe.last.boots == boots + 1)
    assert probe.last.cycle / 16e6 >= 0.05  # held in reset for the bootloader's time
    assert req(probe, "K", []) == b"\x01"  # the switch level survives the reset
