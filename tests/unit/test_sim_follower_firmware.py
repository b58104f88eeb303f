"""The follower firmware logic at the byte level, and the watchdog through the simulator."""

from __future__ import annotations

import binascii

import numpy as np
import pytest

from services.gateway.protocol import (
    CommandFlags,
    Decoder,
    Fault,
    MotionFrame,
    Outrigger,
    OutriggerState,
    ReadyFrame,
    StopFrame,
    TelemetryFrame,
    cobs_encode,
    encode,
)
from services.scenario import Wall, World
from services.sim_follower.firmware import (
    NO_COMMAND_SEQ,
    RESET_CAUSES,
    STALE_SEQ_WINDOW,
    WATCHDOG_TIMEOUT_NS,
    ClockError,
    Firmware,
    FirmwareError,
)
from services.sim_follower.robot import RobotState
from services.sim_follower.simulator import SimParams, Simulator, TimeError
from services.sim_follower.world import Pose2D, RangeReading

MS = 1_000_000
T0 = 5_000 * MS
READINGS = tuple(RangeReading(p, 8190, 2, None) for p in ("front", "back", "left", "right"))


def motion(left: float = 200.0, right: float = 200.0, seq: int = 1, **kw: object) -> bytes:
    return encode(MotionFrame(left, right, 0.0, 0.0, **kw), seq)  # type: ignore[arg-type]


def frames(data: bytes) -> list[object]:
    return [d.frame for d in Decoder().feed(data)]


def test_boot_sends_ready_with_seq_zero_and_holds_motors() -> None:
    fw = Firmware()
    data = fw.boot(T0)
    assert data[:1] == b"\x00"  # a lone delimiter flushes a frame the reset cut off
    decoded = Decoder().feed(data)
    assert [(d.seq, d.frame) for d in decoded] == [(0, ReadyFrame(1))]
    c = fw.control(T0)
    assert c.hard_stop and c.watchdog_tripped and c.targets.left_mps == 0.0


def test_valid_command_sets_targets_in_metres_per_second() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(encode(MotionFrame(250.0, -100.0, 10.0, -5.0, Outrigger.DEPLOY), 9), T0 + MS)
    c = fw.control(T0 + MS)
    assert not c.hard_stop and not c.watchdog_tripped
    assert (c.targets.left_mps, c.targets.right_mps) == pytest.approx((0.25, -0.1))
    assert (c.targets.lift_mps, c.targets.arm_mps) == pytest.approx((0.01, -0.005))
    assert c.targets.outrigger == "deploy"
    assert fw.last_command_seq == 9


def test_watchdog_trips_at_250_ms_and_next_command_clears_it() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(), T0)
    assert not fw.control(T0 + WATCHDOG_TIMEOUT_NS - 1).watchdog_tripped
    c = fw.control(T0 + WATCHDOG_TIMEOUT_NS)
    assert c.watchdog_tripped and c.hard_stop and c.targets.left_mps == 0.0
    robot = RobotState(Pose2D(0, 0, 0))
    assert fw.faults(T0 + WATCHDOG_TIMEOUT_NS, robot) & Fault.WATCHDOG_TRIPPED
    fw.receive(motion(seq=2), T0 + 300 * MS)
    c = fw.control(T0 + 300 * MS)
    assert not c.watchdog_tripped and c.targets.left_mps == pytest.approx(0.2)
    assert not fw.faults(T0 + 300 * MS, robot) & Fault.WATCHDOG_TRIPPED


def test_corrupted_command_does_not_rearm_and_is_reported() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(), T0)
    bad = bytearray(motion(left=300.0, seq=2))
    bad[6] ^= 0x01
    fw.receive(bytes(bad), T0 + 200 * MS)
    c = fw.control(T0 + WATCHDOG_TIMEOUT_NS)
    assert c.watchdog_tripped
    tele = frames(fw.telemetry(T0 + WATCHDOG_TIMEOUT_NS, RobotState(Pose2D(0, 0, 0)), READINGS))
    assert isinstance(tele[0], TelemetryFrame)
    assert tele[0].faults & Fault.RX_REJECTED
    assert tele[0].faults & Fault.WATCHDOG_TRIPPED
    again = frames(fw.telemetry(T0 + 300 * MS, RobotState(Pose2D(0, 0, 0)), READINGS))
    assert isinstance(again[0], TelemetryFrame)
    assert not again[0].faults & Fault.RX_REJECTED


def test_stop_frame_stops_at_once_without_rearming() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(), T0)
    fw.receive(encode(StopFrame(), 2), T0 + 10 * MS)
    c = fw.control(T0 + 10 * MS)
    assert c.hard_stop and c.emergency_stop and not c.watchdog_tripped
    assert fw.last_command_ns == T0  # STOP did not re-arm
    fw.receive(motion(seq=3), T0 + 20 * MS)
    c = fw.control(T0 + 20 * MS)
    assert not c.emergency_stop and c.targets.left_mps > 0


def test_emergency_flag_stops_but_keeps_watchdog_armed() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(flags=CommandFlags.EMERGENCY_STOP), T0)
    c = fw.control(T0 + 100 * MS)
    assert c.hard_stop and c.emergency_stop and not c.watchdog_tripped


def test_telemetry_at_30_hz_without_drift_or_bursts() -> None:
    fw = Firmware(30.0)
    fw.boot(T0)
    robot = RobotState(Pose2D(0, 0, 0), left_mps=0.1, lift_m=0.12, arm_m=0.0035)
    sent: list[int] = []
    for k in range(1000):  # 10 s at 100 Hz
        now = T0 + k * 10 * MS
        if fw.telemetry_due(now):
            fw.telemetry(now, robot, READINGS)
            sent.append(now)
    assert len(sent) == 300
    gaps = np.diff(sent) / MS
    assert gaps.min() >= 30 and gaps.max() <= 40
    # A pause of a second gives one frame, not thirty.
    late = T0 + 11_000 * MS
    assert fw.telemetry_due(late)
    fw.telemetry(late, robot, READINGS)
    assert not fw.telemetry_due(late + 20 * MS)


def test_telemetry_fields() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=77), T0)
    robot = RobotState(
        Pose2D(0, 0, 0),
        left_mps=0.1,
        right_mps=-0.05,
        lift_m=0.12,
        arm_m=0.0035,
        outrigger_fraction=1.0,
    )
    readings = (RangeReading("front", 350, 0, 0.35), *READINGS[1:])
    (tele,) = frames(fw.telemetry(T0 + 123 * MS, robot, readings))
    assert isinstance(tele, TelemetryFrame)
    assert tele.ranges_mm == (350, 8190, 8190, 8190)
    assert tele.range_status == (0, 2, 2, 2)
    assert tele.left_wheel_mm_s == pytest.approx(100.0)
    assert tele.right_wheel_mm_s == pytest.approx(-50.0)
    assert tele.lift_position_mm == pytest.approx(120.0)
    assert tele.outrigger == OutriggerState.DEPLOYED
    assert tele.uptime_ms == 123 and tele.last_command_seq == 77
    assert tele.faults == Fault.NONE


def test_time_must_not_go_backwards() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.control(T0 + 10 * MS)
    with pytest.raises(ClockError):
        fw.control(T0)


# --- through the whole simulator -----------------------------------------------------


def sim(world: World | None = None) -> Simulator:
    return Simulator(world or World(), SimParams(), np.random.default_rng(0), start_ns=T0)


def test_wheels_stop_within_250_ms_of_the_last_valid_command() -> None:
    s = sim()
    s.connect(T0)
    step_ns = 10 * MS
    last_cmd = None
    for k in range(1, 101):  # 1 s of commands at 50 Hz (every other 100 Hz step)
        now = T0 + k * step_ns
        rx = motion(300.0, 300.0, seq=k) if k % 2 == 0 else b""
        if rx:
            last_cmd = now
        s.advance(rx, now)
    assert last_cmd is not None
    assert s.robot.left_mps == pytest.approx(0.3)
    for k in range(101, 200):
        now = T0 + k * step_ns
        s.advance(b"", now)
        if now - last_cmd >= WATCHDOG_TIMEOUT_NS:
            assert s.robot.left_mps == 0.0 and s.robot.right_mps == 0.0
            assert s.truth(now).watchdog_tripped
        else:
            assert s.robot.left_mps > 0.0


def test_garbage_on_the_line_does_not_keep_the_robot_moving() -> None:
    s = sim()
    s.connect(T0)
    s.advance(motion(seq=1), T0 + 10 * MS)
    rng = np.random.default_rng(3)
    for k in range(2, 60):
        now = T0 + k * 10 * MS
        s.advance(rng.integers(0, 256, 40, dtype=np.uint8).tobytes(), now)
        if now - (T0 + 10 * MS) >= WATCHDOG_TIMEOUT_NS:
            assert s.robot.left_mps == 0.0


def test_connect_is_a_reset_with_ready_and_motors_stopped() -> None:
    s = sim()
    s.connect(T0)
    for k in range(1, 30):
        s.advance(motion(seq=k), T0 + k * 10 * MS)
    assert s.robot.left_mps > 0
    ready = frames(s.connect(T0 + 300 * MS))
    assert ready == [ReadyFrame(1)]
    assert s.robot.left_mps == 0.0
    assert s.truth(T0 + 300 * MS).watchdog_tripped


def test_driving_into_a_wall_counts_one_collision_and_sensors_see_it() -> None:
    s = sim(World(walls=(Wall(x0_m=0.6, y0_m=-1, x1_m=0.6, y1_m=1),)))
    s.connect(T0)
    dec = Decoder()
    fronts: list[int] = []
    for k in range(1, 300):  # 3 s at 0.2 m/s: far enough to reach the wall
        for d in dec.feed(s.advance(motion(seq=k), T0 + k * 10 * MS)):
            if isinstance(d.frame, TelemetryFrame):
                fronts.append(d.frame.ranges_mm[0])
    truth = s.truth(T0 + 3000 * MS)
    assert truth.collision_count == 1
    assert "wall:0" in truth.contacts
    assert fronts[0] == pytest.approx(475, rel=0.2)  # 0.6 - 0.125 m at the start
    assert min(fronts) < 60


def test_looping_world_puts_the_robot_back() -> None:
    s = Simulator(World(), SimParams(), np.random.default_rng(0), start_ns=T0, period_s=1.0)
    s.connect(T0)
    for k in range(1, 100):
        s.advance(motion(seq=k), T0 + k * 10 * MS)
    assert s.robot.pose.x_m > 0.1
    s.advance(motion(seq=100), T0 + 1000 * MS)
    assert s.robot.pose.x_m == 0.0 and s.truth(T0 + 1000 * MS).period_index == 1


def test_simulator_rejects_time_going_backwards() -> None:
    s = sim()
    s.advance(b"", T0 + 10 * MS)
    with pytest.raises(TimeError):
        s.advance(b"", T0)


# --- settled protocol points (docs/protocol.md §5) --------------------------------------

ROBOT = RobotState(Pose2D(0, 0, 0))


def _telemetry(fw: Firmware, now_ns: int) -> TelemetryFrame:
    (tele,) = frames(fw.telemetry(now_ns, ROBOT, READINGS))
    assert isinstance(tele, TelemetryFrame)
    return tele


def test_before_any_command_last_seq_is_ffff_and_watchdog_tripped() -> None:
    fw = Firmware()
    fw.boot(T0)
    tele = _telemetry(fw, T0)
    assert tele.last_command_seq == NO_COMMAND_SEQ == 0xFFFF
    assert tele.faults & Fault.WATCHDOG_TRIPPED


def test_first_command_after_boot_is_accepted_whatever_its_seq() -> None:
    for seq in (0, 0xFFFF, 0x8000):
        fw = Firmware()
        fw.boot(T0)
        fw.receive(motion(seq=seq), T0)
        assert fw.last_command_seq == seq and not fw.control(T0).watchdog_tripped


def test_duplicate_and_reordered_commands_are_dropped_and_counted() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(left=100.0, seq=100), T0)
    fw.receive(motion(left=300.0, seq=100), T0 + 100 * MS)  # duplicate
    fw.receive(motion(left=300.0, seq=100 - STALE_SEQ_WINDOW), T0 + 110 * MS)  # old
    assert fw.stale_dropped == 2 and fw.last_command_seq == 100
    assert fw.control(T0 + 120 * MS).targets.left_mps == pytest.approx(0.1)
    assert fw.control(T0 + WATCHDOG_TIMEOUT_NS).watchdog_tripped  # drops did not re-arm
    assert _telemetry(fw, T0 + WATCHDOG_TIMEOUT_NS).faults & Fault.RX_REJECTED


@pytest.mark.parametrize("seq", [101, 100 - STALE_SEQ_WINDOW - 1, 0, 40_000])
def test_anything_outside_the_window_is_accepted(seq: int) -> None:
    """A restarted host (seq 0 again) or a large jump never locks the follower out."""
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=100), T0)
    fw.receive(motion(left=300.0, seq=seq), T0 + 10 * MS)
    assert fw.stale_dropped == 0 and fw.last_command_seq == seq
    assert fw.control(T0 + 10 * MS).targets.left_mps == pytest.approx(0.3)


def test_window_works_across_the_seq_wrap() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=3), T0)
    fw.receive(motion(seq=0xFFFE), T0 + MS)  # 5 behind across the wrap
    assert fw.stale_dropped == 1 and fw.last_command_seq == 3


def test_stale_frame_with_emergency_flag_still_stops() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=10), T0)
    fw.receive(motion(seq=9, flags=CommandFlags.EMERGENCY_STOP), T0 + MS)
    c = fw.control(T0 + MS)
    assert c.emergency_stop and c.hard_stop and fw.stale_dropped == 1
    assert fw.last_command_ns == T0


def test_stop_with_unknown_reason_stops_and_is_counted() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=1), T0)
    data = bytes([2, 5, 0, 9])  # STOP seq 5 reason 9
    body = data + binascii.crc_hqx(data, 0xFFFF).to_bytes(2, "little")
    fw.receive(cobs_encode(body) + b"\x00", T0 + MS)
    c = fw.control(T0 + MS)
    assert c.emergency_stop and c.hard_stop and fw.stop_frames == 1
    assert _telemetry(fw, T0 + MS).faults & Fault.RX_REJECTED


def test_wrong_direction_frames_are_counted_as_rejected_and_do_not_rearm() -> None:
    fw = Firmware()
    fw.boot(T0)
    fw.receive(motion(seq=1), T0)
    fw.receive(encode(ReadyFrame(), 0), T0 + 200 * MS)
    assert fw.wrong_direction == 1
    assert fw.control(T0 + WATCHDOG_TIMEOUT_NS).watchdog_tripped
    assert _telemetry(fw, T0 + WATCHDOG_TIMEOUT_NS).faults & Fault.RX_REJECTED


def test_reset_cause_latches_until_clear_faults() -> None:
    fw = Firmware()
    fw.boot(T0, reset_cause=Fault.WATCHDOG_RESET)
    assert _telemetry(fw, T0).faults & Fault.WATCHDOG_RESET
    fw.receive(motion(seq=1), T0 + MS)
    assert _telemetry(fw, T0 + 40 * MS).faults & Fault.WATCHDOG_RESET
    fw.receive(motion(seq=2, flags=CommandFlags.CLEAR_FAULTS), T0 + 50 * MS)
    assert not _telemetry(fw, T0 + 80 * MS).faults & Fault.WATCHDOG_RESET
    fw.boot(T0 + 100 * MS)  # an external reset (port open) reports no cause bit
    assert not _telemetry(fw, T0 + 100 * MS).faults & RESET_CAUSES
    with pytest.raises(FirmwareError):
        fw.boot(T0, reset_cause=Fault.WHEEL_DRIVER)
