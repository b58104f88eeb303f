"""The follower firmware's ELF, unmodified, on simavr with the board around it (firmware/sim/):
boot and READY, TELEMETRY rate, commands to L6470 speeds, the 250 ms watchdog, the three ways
of stopping, the ordering window, a latched driver fault and the outrigger run.

Paced at a quarter of the wall clock (speed 0.25) so that the commands keep their 20 ms period
in simulated time even when this process stalls on a loaded machine. docs/protocol.md
section 5 and docs/firmware.md are the spec.
"""

from __future__ import annotations

import random
from collections.abc import Iterator

import pytest

from services.gateway import protocol as p
from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_process import Harness
from tests.firmware.simavr_helpers import FREQ, HARNESS, Pump, build_firmware, build_harness

WHEEL_STEPS_PER_MM = 1000.0 / (3.14159265 * 150.0)  # firmware/src/mechanics.h
OCD = 0x1000  # L6470 STATUS overcurrent flag (active low on the chip)
SPEED = 0.25  # simulated seconds per wall second


@pytest.fixture(scope="module")
def elf() -> object:
    build_harness()
    return build_firmware()


class Rig:
    """A harness running the firmware, with the host side's decoder and a command stream."""

    def __init__(self, pump: Pump) -> None:
        self.p = pump
        self.dec = p.Decoder()
        self.frames: list[tuple[float, p.Decoded]] = []
        self.seen = 0
        self.seq = 100

    def pump(self) -> None:
        self.p.once(0.01)
        data = bytes(self.p.uart[self.seen :])
        self.seen = len(self.p.uart)
        t = self.p.sim_s() if self.p.statuses else 0.0
        self.frames += [(t, d) for d in self.dec.feed(data)]

    def settle(self, sim_s: float) -> None:
        end = self.now() + sim_s
        while self.now() < end:
            self.pump()

    def now(self) -> float:
        while not self.p.statuses:
            self.p.once(0.05)
        return self.p.sim_s()

    def send(self, frame: p.Frame, seq: int | None = None) -> int:
        if seq is None:
            seq, self.seq = self.seq, p.next_seq(self.seq)
        self.p.h.send(link.uart(p.encode(frame, seq)))
        return seq

    def drive(self, sim_s: float, frame: p.MotionFrame) -> None:
        """One command every 20 ms of simulated time for ``sim_s``."""
        end = self.now() + sim_s
        while self.now() < end:
            self.send(frame)
            self.settle(0.02)

    def telemetry(self) -> list[p.TelemetryFrame]:
        return [d.frame for _, d in self.frames if isinstance(d.frame, p.TelemetryFrame)]

    def drivers(self) -> tuple[link.Driver, ...]:
        return self.p.last.drivers


@pytest.fixture
def rig(elf: object) -> Iterator[Rig]:
    from tests.firmware.simavr_helpers import ELF

    h = Harness(ELF, HARNESS, speed=SPEED, report_us=1000)
    r = Rig(Pump(h))
    try:
        h.send(link.ranges([(350, 0), (8190, 2), (1200, 0), (500, 4)]))
        r.settle(0.1)
        yield r
    finally:
        h.close()


def test_boot_flushes_then_ready_then_telemetry_at_50_hz(rig: Rig) -> None:
    rig.settle(1.0)
    ready = p.encode(p.ReadyFrame(), 0)
    assert bytes(rig.p.uart[: 1 + len(ready)]) == b"\x00" + ready
    seqs = [d.seq for _, d in rig.frames]
    assert seqs == list(range(len(seqs)))  # READY is seq 0, then +1 per frame
    # every frame here is READY or TELEMETRY: their delimiters, timed by the UART records
    ends = [i for i, b in enumerate(rig.p.uart) if b == 0][2:]  # past the flush and READY
    times = [max(c for c, off in rig.p.uart_cycles if off <= i) / FREQ for i in ends]
    times = [t for t in times if t >= 0.2]
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert 48.5 <= rate <= 51.5
    t = rig.telemetry()[-1]
    assert t.ranges_mm == (350, 8190, 1200, 500) and t.range_status == (0, 2, 0, 4)
    assert t.faults & p.Fault.WATCHDOG_TRIPPED and t.last_command_seq == 0xFFFF
    assert not t.faults & p.Fault.TOF_FAILED
    assert rig.dec.rejected_total == 0


def test_commands_set_wheel_speeds_and_the_watchdog_stops_them(rig: Rig) -> None:
    rig.drive(0.5, p.MotionFrame(200.0, -200.0, 0.0, 0.0))
    d = rig.drivers()
    assert d[0].speed_steps_s == pytest.approx(200.0 * WHEEL_STEPS_PER_MM, rel=1e-3)
    assert d[1].speed_steps_s == pytest.approx(-200.0 * WHEEL_STEPS_PER_MM, rel=1e-3)
    t = rig.telemetry()[-1]
    assert (t.left_wheel_mm_s, t.right_wheel_mm_s) == pytest.approx((200.0, -200.0), rel=1e-3)
    assert not t.faults & p.Fault.WATCHDOG_TRIPPED
    assert -3 <= p.seq_delta(t.last_command_seq, rig.seq - 1) <= 0  # TELEMETRY lags <= 40 ms
    fed = rig.p.last.rx_fed
    rig.send(p.MotionFrame(200.0, -200.0, 0.0, 0.0))
    rig.settle(0.4)  # then silence
    arrival = next(s.cycle for s in rig.p.statuses if s.rx_fed >= fed + 25) / FREQ
    at_rest = [
        s
        for s in rig.p.statuses
        if s.cycle / FREQ > arrival and all(d.speed_steps_s == 0.0 for d in s.drivers)
    ]
    rest_s = at_rest[0].cycle / FREQ - arrival
    print(f"\nwatchdog: every motor at rest {rest_s * 1e3:.1f} ms (simulated) after the command")
    # Trips 246 ms after the command on the 1 ms clock (4 ms early: clock, one loop pass,
    # SPI), HardStop at once; the harness reports the drivers every 1 ms.
    assert 0.244 <= rest_s <= 0.250
    assert rig.telemetry()[-1].faults & p.Fault.WATCHDOG_TRIPPED


def test_stop_frame_and_emergency_flag_stop_at_once(rig: Rig) -> None:
    v = 300.0 * WHEEL_STEPS_PER_MM
    rig.drive(0.6, p.MotionFrame(300.0, 300.0, 0.0, 0.0))
    rig.send(p.StopFrame(p.StopReason.STREAM_STALE))
    rig.settle(0.01)
    assert rig.drivers()[0].speed_steps_s == 0.0  # HardStop, whatever the reason
    rig.settle(0.05)
    assert rig.telemetry()[-1].faults & p.Fault.EMERGENCY_STOP
    rig.drive(0.6, p.MotionFrame(300.0, 300.0, 0.0, 0.0))  # a command ends the stop
    assert rig.drivers()[0].speed_steps_s == pytest.approx(v, rel=1e-3)
    rig.send(p.MotionFrame(300.0, 300.0, 0.0, 0.0, flags=p.CommandFlags.EMERGENCY_STOP))
    rig.settle(0.01)
    assert rig.drivers()[0].speed_steps_s == 0.0  # HardStop
    rig.settle(0.05)
    assert rig.telemetry()[-1].faults & p.Fault.EMERGENCY_STOP


def test_duplicate_and_old_seqs_are_dropped(rig: Rig) -> None:
    rig.drive(0.3, p.MotionFrame(100.0, 100.0, 0.0, 0.0))
    last, before = rig.seq - 1, len(rig.telemetry())
    rig.send(p.MotionFrame(400.0, 400.0, 0.0, 0.0), seq=last)
    rig.send(p.MotionFrame(400.0, 400.0, 0.0, 0.0), seq=(last - 20) % 65536)
    rig.settle(0.1)
    assert rig.drivers()[0].speed_steps_s == pytest.approx(100.0 * WHEEL_STEPS_PER_MM, rel=1e-3)
    flagged = [bool(t.faults & p.Fault.RX_REJECTED) for t in rig.telemetry()[before:]]
    assert 1 <= flagged.count(True) <= 2 and not flagged[-1]  # one interval each, then clear
    assert rig.telemetry()[-1].last_command_seq == last
    rig.send(p.MotionFrame(400.0, 400.0, 0.0, 0.0), seq=0)  # a restarted host: accepted
    rig.settle(0.05)
    assert rig.telemetry()[-1].last_command_seq == 0


def test_driver_fault_latches_hiz_until_clear_faults(rig: Rig) -> None:
    go = p.MotionFrame(100.0, 100.0, 0.0, 0.0)
    rig.drive(0.3, go)
    rig.p.h.send(link.fault(1, OCD))  # right wheel overcurrent
    rig.drive(0.1, go)
    assert all(d.hiz for d in rig.drivers()[:2])  # both wheels off
    assert rig.telemetry()[-1].faults & p.Fault.WHEEL_DRIVER
    rig.p.h.send(link.fault(1, 0))
    rig.drive(0.1, go)
    assert rig.drivers()[0].hiz and rig.telemetry()[-1].faults & p.Fault.WHEEL_DRIVER
    rig.send(p.MotionFrame(100.0, 100.0, 0.0, 0.0, flags=p.CommandFlags.CLEAR_FAULTS))
    rig.drive(0.5, go)
    assert rig.drivers()[0].speed_steps_s == pytest.approx(100.0 * WHEEL_STEPS_PER_MM, rel=1e-3)
    assert not rig.telemetry()[-1].faults & p.Fault.WHEEL_DRIVER


def test_outriggers_run_to_the_deployed_switch(rig: Rig) -> None:
    rig.p.h.send(link.switches(True, False))
    deploy = p.MotionFrame(0.0, 0.0, 0.0, 0.0, p.Outrigger.DEPLOY)
    rig.drive(0.3, deploy)
    assert rig.drivers()[4].speed_steps_s > 0.0  # deploying: forward
    rig.p.h.send(link.switches(False, False))
    before = len(rig.telemetry())
    rig.drive(0.1, deploy)
    assert p.OutriggerState.MOVING in {t.outrigger for t in rig.telemetry()[before:]}
    rig.p.h.send(link.switches(False, True))
    rig.drive(0.1, deploy)
    assert rig.drivers()[4].speed_steps_s == 0.0  # HardStop on the switch
    assert rig.telemetry()[-1].outrigger is p.OutriggerState.DEPLOYED


def test_a_flood_of_garbage_neither_starves_commands_nor_resets_the_mcu(rig: Rig) -> None:
    """7.5 kB/s of random bytes between the commands (65 % of the line): nothing is lost."""
    rng = random.Random(7)
    go = p.MotionFrame(150.0, 150.0, 0.0, 0.0)
    rig.drive(0.3, go)
    before, boots, first = len(rig.telemetry()), rig.p.last.boots, len(rig.p.statuses)
    end = rig.now() + 1.0
    while rig.now() < end:
        junk = bytes(rng.randrange(256) for _ in range(150))
        rig.p.h.send(link.uart(junk + b"\x00"))  # the delimiter ends the junk's last chunk
        rig.send(go)
        rig.settle(0.02)
    after = rig.telemetry()[before:]
    assert len(after) >= 45
    assert not any(t.faults & p.Fault.WATCHDOG_TRIPPED for t in after)
    assert sum(bool(t.faults & p.Fault.RX_REJECTED) for t in after) >= len(after) // 2
    assert rig.drivers()[0].speed_steps_s == pytest.approx(150.0 * WHEEL_STEPS_PER_MM, rel=1e-3)
    assert rig.p.last.boots == boots  # the hardware watchdog never fired
    longest = max(st.wdr_max_gap_cycles for st in rig.p.statuses[first:])
    print(f"longest loop pass during the flood: {longest / FREQ * 1e3:.2f} ms")
    assert longest < 0.003 * FREQ  # loop passes stay short


def test_a_sensor_that_stops_sampling_reports_a_timeout_and_tof_failed(elf: object) -> None:
    """Samples 150 ms apart (the harness's --tof-period-us): past 100 ms without one, the
    firmware reports 65535 / status 5 and TOF_FAILED, and the next sample clears both."""
    from tests.firmware.simavr_helpers import ELF

    h = Harness(ELF, HARNESS, speed=SPEED, report_us=1000, extra_args=("--tof-period-us", "150000"))
    rig = Rig(Pump(h))
    try:
        h.send(link.ranges([(350, 0), (400, 0), (450, 0), (500, 0)]))
        rig.settle(1.2)
        tele = [d.frame for t, d in rig.frames if t > 0.3 and isinstance(d.frame, p.TelemetryFrame)]
        timed_out = [t for t in tele if t.ranges_mm[0] == 65535]
        fresh = [t for t in tele if t.ranges_mm == (350, 400, 450, 500)]
        assert timed_out and fresh  # both phases, alternating with the 150 ms samples
        assert all(t.range_status[0] == 5 and t.faults & p.Fault.TOF_FAILED for t in timed_out)
        assert all(t.range_status == (0, 0, 0, 0) for t in fresh)
        assert any(not t.faults & p.Fault.TOF_FAILED for t in fresh)
        assert 0.1 < len(timed_out) / len(tele) < 0.6  # ~ (150 - 100) / 150 of the time
    finally:
        h.close()
