"""The follower firmware's ELF, unmodified, on simavr (firmware/sim/lfr_simavr.c).

Built with `make firmware` and `make firmware-sim`. Every time here is SIMULATED time, from
the harness's cycle counter (16 MHz), not the wall clock: golden frames in and out
(firmware/vectors.json), READY after a reset, the watchdog from the last valid command to
the motors at rest, 1 MB of random bytes and corrupted frames, a reset mid-stream.
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from services.gateway import protocol as pr
from services.sim_follower import mechanics as mech
from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_process import Harness
from tests.firmware.simavr_helpers import FREQ, HARNESS, Pump, build_firmware, build_harness

VECTORS = json.loads((Path(__file__).resolve().parents[2] / "firmware/vectors.json").read_text())
FRAMES = {f["name"]: f for f in VECTORS["frames"]}
WATCHDOG_S = 0.25
BYTE_S = 10 / 117_647  # 8N1 at the Mega's actual 117647 bd (U2X, UBRR 16): 85 us


@pytest.fixture(scope="module")
def elf() -> Path:
    build_harness()
    return build_firmware()


@dataclass
class Mcu:
    """The firmware under simavr, with its output decoded by the real codec."""

    pump: Pump
    decoder: pr.Decoder = field(default_factory=pr.Decoder)
    frames: list[tuple[int, pr.Decoded]] = field(default_factory=list)  # (cycle, frame)
    sent: int = 0

    def once(self) -> None:
        n = len(self.pump.uart)
        self.pump.once()
        if len(self.pump.uart) > n:
            cycle = self.pump.uart_cycles[-1][0]
            for d in self.decoder.feed(bytes(self.pump.uart[n:])):
                self.frames.append((cycle, d))

    def until(self, cond, timeout_s: float = 30.0) -> None:
        import time

        end = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < end, "timed out"
            self.once()

    def send(self, data: bytes) -> None:
        self.sent += len(data)
        self.pump.h.send(link.uart(data))

    def sim_s(self) -> float:
        return self.pump.last.cycle / FREQ if self.pump.statuses else 0.0

    def settle(self, sim_s: float) -> None:
        t0 = self.sim_s()
        self.until(lambda: self.sim_s() >= t0 + sim_s)

    def drained(self) -> bool:
        """Every byte sent has entered the MCU's UART."""
        return bool(self.pump.statuses) and self.pump.last.rx_fed >= self.sent

    def telemetry(self) -> list[pr.TelemetryFrame]:
        return [d.frame for _, d in self.frames if isinstance(d.frame, pr.TelemetryFrame)]

    def ready_count(self) -> int:
        return sum(isinstance(d.frame, pr.ReadyFrame) for _, d in self.frames)


@pytest.fixture
def mcu(elf: Path) -> Iterator[Mcu]:
    h = Harness(elf, HARNESS, speed=0, report_us=1000)
    m = Mcu(Pump(h))
    h.send(link.ranges([(350, 0), (8190, 2), (1200, 0), (8190, 2)]))
    h.send(link.switches(True, False))  # outriggers retracted
    m.until(lambda: m.ready_count() >= 1)
    try:
        yield m
    finally:
        h.close()


def motion(mm_s: float, seq: int, flags: pr.CommandFlags = pr.CommandFlags.NONE) -> bytes:
    return pr.encode(pr.MotionFrame(mm_s, mm_s, 0.0, 0.0, pr.Outrigger.HOLD, flags), seq)


def wheel_mm_s(s: link.Status) -> tuple[float, float]:
    d = s.drivers
    return mech.mm_s(0, d[0].speed_steps_s), mech.mm_s(1, d[1].speed_steps_s)


def test_ready_is_the_golden_frame_and_telemetry_reencodes_byte_exact(mcu: Mcu) -> None:
    wire = bytes(mcu.pump.uart)
    ready = bytes.fromhex(FRAMES["ready_golden"]["wire"])
    assert ready in wire[: len(ready) + 1]  # READY first (an optional 0x00 before it)
    mcu.settle(0.5)
    chunks = bytes(mcu.pump.uart).split(b"\x00")
    decoded = [d for _, d in mcu.frames]
    assert mcu.decoder.rejected_total == 0
    tele = [d for d in decoded if isinstance(d.frame, pr.TelemetryFrame)]
    assert len(tele) >= 10
    for d in tele:  # what we decode, encoded again, is exactly what the firmware sent
        assert pr.encode(d.frame, d.seq)[:-1] in chunks
    seqs = [d.seq for d in decoded]
    assert seqs == list(range(len(seqs)))  # READY seq 0, then +1 per frame
    last = tele[-1].frame
    assert isinstance(last, pr.TelemetryFrame)
    assert last.ranges_mm[0] == 350 and last.range_status[0] == 0
    assert last.ranges_mm[1] >= 8190  # out of range: never a distance
    assert last.outrigger == pr.OutriggerState.RETRACTED


def test_golden_motion_and_stop_frames_drive_the_l6470s(mcu: Mcu) -> None:
    golden = FRAMES["motion_golden"]
    f = golden["fields"]
    frame = pr.MotionFrame(
        f["left_wheel_mm_s"],
        f["right_wheel_mm_s"],
        f["lift_mm_s"],
        f["arm_mm_s"],
        pr.Outrigger(f["outrigger"]),
    )
    # The golden frame last, after 0.35 s of the same command (the wheels ramp at their ACC;
    # a repeated seq would be a duplicate, so the earlier ones count up to it).
    for seq in range(golden["seq"] - 160, golden["seq"]):
        mcu.send(pr.encode(frame, seq))
    mcu.send(bytes.fromhex(golden["wire"]))
    mcu.until(lambda: mcu.drained())
    mcu.settle(0.01)
    s = mcu.pump.last
    left, right = wheel_mm_s(s)
    assert left == pytest.approx(250.0, abs=0.5) and right == pytest.approx(-250.0, abs=0.5)
    assert mech.mm_s(2, s.drivers[2].speed_steps_s) == pytest.approx(10.5, abs=0.05)
    assert mech.mm_s(4, s.drivers[4].speed_steps_s) > 0  # deploying
    mcu.settle(0.05)
    assert mcu.telemetry()[-1].last_command_seq == golden["seq"]
    mcu.send(bytes.fromhex(FRAMES["stop_golden"]["wire"]))
    mcu.until(lambda: mcu.drained())
    mcu.settle(0.3)
    assert wheel_mm_s(mcu.pump.last) == (0.0, 0.0)
    assert mcu.telemetry()[-1].faults & pr.Fault.EMERGENCY_STOP


def test_rejected_vectors_never_move_the_motors(mcu: Mcu) -> None:
    mcu.send(motion(0.0, 100))
    mcu.settle(0.1)
    before = mcu.telemetry()[-1].last_command_seq
    assert before == 100
    rejected = [r for r in VECTORS["rejected"] if r["follower_reason"] is not None]
    assert rejected
    seen = len(mcu.telemetry())
    for r in rejected:
        mcu.send(bytes.fromhex(r["wire"]))
    mcu.until(lambda: mcu.drained())
    mcu.settle(0.1)
    tele = mcu.telemetry()
    assert tele[-1].last_command_seq == before
    # RX_REJECTED is in the TELEMETRY after a rejection; how many frames the feed spans
    # depends on how fast the host feeds an unpaced MCU, so look at all of them.
    assert any(t.faults & pr.Fault.RX_REJECTED for t in tele[seen:])
    assert not tele[-1].faults & pr.Fault.RX_REJECTED  # cleared once reported
    for stream in VECTORS["streams"]:
        expected = [FRAMES[n] for n in stream["follower"]["frames"] if n in FRAMES]
        motions = [f for f in expected if f["kind"] == "motion"]
        mcu.send(b"\x00" + bytes.fromhex(stream["wire"]))
        mcu.until(lambda: mcu.drained())
        mcu.settle(0.06)
        if motions:
            assert mcu.telemetry()[-1].last_command_seq == motions[-1]["seq"], stream["name"]


@dataclass(frozen=True)
class WatchdogRun:
    stop_s: float  # last command -> the wheels start to slow (the stop is commanded)
    rest_s: float  # last command -> both wheels at rest
    top_mm_s: float


def watchdog_run(mcu: Mcu, mm_s: float = 250.0) -> WatchdogRun:
    # 200 commands back to back (2.1 ms apart on the wire): the wheels reach mm_s.
    for seq in range(200):
        mcu.send(motion(mm_s, seq))
    mcu.until(lambda: mcu.drained())
    mcu.settle(0.7)
    sts = mcu.pump.statuses
    # The harness feeds one byte per XON (the RX FIFO empty), so the last byte is complete
    # one byte time after it entered the UART: the last command's arrival, to 100 us.
    fed = next(s for s in sts if s.rx_fed >= mcu.sent)
    t_cmd = fed.last_feed_cycle / FREQ + BYTE_S
    after = [s for s in sts if s.cycle / FREQ > t_cmd]
    top = max(wheel_mm_s(s)[0] for s in sts)
    slowing = next(s for s in after if wheel_mm_s(s)[0] < top - 1.0)
    rest = next(s for s in after if wheel_mm_s(s) == (0.0, 0.0))
    run = WatchdogRun(slowing.cycle / FREQ - t_cmd, rest.cycle / FREQ - t_cmd, top)
    print(
        f"\nwatchdog (simulated time, from {top:.0f} mm/s): last command -> stop commanded "
        f"{run.stop_s * 1000:.1f} ms, -> wheels at rest {run.rest_s * 1000:.1f} ms "
        "(1 ms reports: the figures overstate by up to 1 ms)"
    )
    assert mcu.telemetry()[-1].faults & pr.Fault.WATCHDOG_TRIPPED
    return run


def test_watchdog_stops_the_motors_within_250_ms_of_the_last_command(mcu: Mcu) -> None:
    run = watchdog_run(mcu)
    assert run.top_mm_s == pytest.approx(250.0, abs=0.5)  # it did drive
    assert run.rest_s <= WATCHDOG_S
    assert run.stop_s >= WATCHDOG_S - 0.02  # it is the watchdog, not an early stop


def _corrupt(frame: bytes, rng: random.Random) -> bytes:
    """One bit flipped inside the frame, never creating or removing a delimiter."""
    body = bytearray(frame[:-1])
    while True:
        i = rng.randrange(len(body))
        flipped = body[i] ^ (1 << rng.randrange(8))
        if flipped != 0:
            body[i] = flipped
            return bytes(body) + b"\x00"


def test_one_megabyte_of_noise_and_corrupt_frames(mcu: Mcu) -> None:
    rng = random.Random(1234)
    total, rounds = 0, list[int]()
    valid_seqs: set[int] = set()
    boots = mcu.pump.last.boots
    seq = 1
    while total < 1_000_000:
        garbage = rng.randbytes(rng.randrange(600, 2400))
        bad_seq = 0xC000 + len(rounds) % 0x3000  # a range valid frames never use
        bad = _corrupt(motion(777.0, bad_seq), rng)
        a, b = motion(100.0, seq), motion(100.0, seq + 1)
        valid_seqs |= {seq, seq + 1}
        rounds.append(seq + 1)
        seq += 2
        chunk = garbage + bad + a + b
        total += len(chunk)
        mcu.send(chunk)
        while mcu.pump.statuses and mcu.sent - mcu.pump.last.rx_fed > 16_000:
            mcu.once()  # keep the harness's queue short
    mcu.until(lambda: mcu.drained(), timeout_s=300)
    mcu.settle(0.1)
    observed = {t.last_command_seq for t in mcu.telemetry()}
    assert observed - valid_seqs <= {0xFFFF}  # 0xFFFF: before the first accepted command
    assert not any(s >= 0xC000 for s in observed - {0xFFFF})  # no corrupt frame accepted
    top = max(max(abs(v) for v in wheel_mm_s(s)) for s in mcu.pump.statuses)
    assert top <= 100.0 + 0.5  # the corrupt frames' 777 mm/s never reached a motor
    assert mcu.pump.last.boots == boots and mcu.ready_count() == 1  # no reset
    missed = [s for s in rounds if s not in observed]
    # B follows A straight after a corrupt frame: the receiver is back within one frame.
    print(
        f"\nfuzz: {total} bytes in {len(rounds)} rounds, {mcu.pump.last.cycle / FREQ:.1f} s "
        f"simulated; resync misses {len(missed)}; host-side decoder rejects "
        f"{mcu.decoder.rejected_total}"
    )
    assert not missed
    assert mcu.decoder.rejected_total == 0  # the firmware's own output stayed clean


def test_reset_mid_stream_boots_with_ready_and_takes_commands_again(mcu: Mcu) -> None:
    for seq in range(50):
        mcu.send(motion(200.0, seq))
    mcu.until(lambda: mcu.pump.last.rx_fed >= mcu.sent - 500)
    boots = mcu.pump.last.boots
    mcu.pump.h.send(link.reset())
    mcu.sent = 0  # the harness drops what was queued for the old session
    mcu.until(lambda: mcu.ready_count() >= 2)
    ready_at = next(c for c, d in reversed(mcu.frames) if isinstance(d.frame, pr.ReadyFrame))
    after = [d for c, d in mcu.frames if c >= ready_at]
    assert after[0].seq == 0  # a fresh boot counts from 0
    assert mcu.pump.last.boots == boots + 1
    mcu.pump.h.send(link.uart(b"\x00"))  # a host flushes line noise after READY
    for seq in range(1000, 1100):
        mcu.send(motion(150.0, seq))
    mcu.settle(0.25)
    assert mcu.telemetry()[-1].last_command_seq >= 1000
    assert wheel_mm_s(mcu.pump.last)[0] > 100.0
