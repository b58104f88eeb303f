"""The follower's serial-side firmware logic, byte level, as the Arduino Mega must behave.

Protocol: docs/protocol.md (version 1), codec ``services.gateway.protocol``. The behaviour:

* **Boot** (power-on, or a port open resetting the Mega): every motor stopped, the
  outriggers held, a lone 0x00 then READY (seq 0) sent once; last command seq 0xFFFF and
  WATCHDOG_TRIPPED until the first accepted command. The reset cause (fault bits 9-11) latches until
  CLEAR_FAULTS.
* **MOTION_COMMAND**: a valid one whose ``seq_delta(seq, last accepted)`` is in
  ``[-STALE_SEQ_WINDOW, 0]`` is a duplicate or reordered old frame: dropped and counted
  (RX_REJECTED), no re-arm, except that an EMERGENCY_STOP flag in it is still obeyed. The
  first command after boot is accepted whatever its seq. An accepted command's set-points
  become the motor targets (mm/s on the wire, m/s here) and it re-arms the watchdog; the
  EMERGENCY_STOP flag instead stops every axis (hard stop) while still re-arming the watchdog,
  because the host is alive and asking for a stop. An accepted command without the flag
  clears EMERGENCY_STOP and WATCHDOG_TRIPPED; CLEAR_FAULTS clears the latched bits.
* **STOP**: every axis stops at once and EMERGENCY_STOP is set until the next accepted
  MOTION_COMMAND. STOP does not re-arm the watchdog (docs/protocol.md §3.2). A STOP with an
  unknown reason is counted as bad_value and obeyed all the same.
* **Wrong direction**: a valid TELEMETRY or READY sent to the follower is dropped and counted
  as unknown_type (the firmware only knows host -> follower types).
* **Watchdog**: when ``now - last accepted MOTION_COMMAND >= 250 ms`` (or no command since
  boot) every motor is hard-stopped and WATCHDOG_TRIPPED is set. It is evaluated at every
  :meth:`Firmware.control` call, so the stop lands at most one control period after the
  250 ms mark (0 ms late when the control tick falls on it).
* **TELEMETRY** at a fixed rate (30 Hz default: one VL53L0X 33 ms timing budget per reading),
  scheduled on the boot clock (k * period) so that it does not drift; RX_REJECTED reports
  frames rejected since the previous TELEMETRY.

Pure: no port, no clock. Time arrives as ``now_ns``; bytes in and out are arguments and
return values. State lives in the :class:`Firmware` object and is inspectable.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    encode,
    next_seq,
    seq_delta,
)
from services.sim_follower.robot import STOPPED, ActuatorTargets, OutriggerCommand, RobotState
from services.sim_follower.world import RangeReading

WATCHDOG_TIMEOUT_NS = 250_000_000
STALE_SEQ_WINDOW = 32  # a MOTION seq_delta in [-32, 0] from the last accepted is dropped
NO_COMMAND_SEQ = 0xFFFF  # last_command_seq before the first accepted command of a boot
RESET_CAUSES = Fault.WATCHDOG_RESET | Fault.BROWN_OUT_RESET | Fault.POWER_ON_RESET
LATCHED_FAULTS = (
    Fault.WHEEL_DRIVER | Fault.LIFT_DRIVER | Fault.ARM_DRIVER | Fault.OUTRIGGER_DRIVER
) | RESET_CAUSES
DEFAULT_TELEMETRY_HZ = 30.0
_NS_PER_S = 1_000_000_000
_OUTRIGGER_COMMAND: dict[Outrigger, OutriggerCommand] = {
    Outrigger.HOLD: "hold",
    Outrigger.RETRACT: "retract",
    Outrigger.DEPLOY: "deploy",
}
_OUTRIGGER_STATE = {
    "retracted": OutriggerState.RETRACTED,
    "deployed": OutriggerState.DEPLOYED,
    "moving": OutriggerState.MOVING,
}


class FirmwareError(ValueError):
    """Base class of this module's errors."""


class ClockError(FirmwareError):
    """Time went backwards between calls."""


@dataclass(frozen=True, slots=True)
class Control:
    """What the firmware tells the motor drivers for the next step."""

    targets: ActuatorTargets
    hard_stop: bool
    watchdog_tripped: bool
    emergency_stop: bool


class Firmware:
    """The follower's command handling, watchdog and telemetry schedule."""

    def __init__(
        self, telemetry_hz: float = DEFAULT_TELEMETRY_HZ, check_period_ns: int = 0
    ) -> None:
        if telemetry_hz <= 0:
            raise FirmwareError(f"telemetry_hz={telemetry_hz!r} must be positive")
        if not 0 <= check_period_ns < WATCHDOG_TIMEOUT_NS:
            raise FirmwareError(f"check_period_ns={check_period_ns!r} out of range")
        self.telemetry_hz = telemetry_hz
        # The watchdog is checked once per control period, so it trips at the last check
        # before the 250 ms mark rather than the first one after it: the motors are never
        # driven on a command older than 250 ms.
        self.check_period_ns = check_period_ns
        self.boot_ns = 0
        self.commands_received = 0  # valid MOTION_COMMANDs over every boot (for ground truth)
        self._reset(0)

    def _reset(self, now_ns: int, reset_cause: Fault = Fault.NONE) -> None:
        if reset_cause & ~RESET_CAUSES:
            raise FirmwareError(f"reset_cause={reset_cause!r} is not a reset-cause bit")
        self.boot_ns = now_ns
        self.decoder = Decoder(obey_bad_stop=True)
        self.targets: ActuatorTargets = STOPPED
        self.last_command_ns: int | None = None
        self.last_command_seq = NO_COMMAND_SEQ
        self.latched = Fault(reset_cause)
        self.stale_dropped = 0  # MOTION_COMMANDs dropped by the ordering rule
        self.wrong_direction = 0  # valid follower -> host frames sent to us (unknown_type)
        self.emergency_stop = False
        self.stop_frames = 0
        self.commands_this_boot = 0
        self.tx_seq = 0
        self.telemetry_sent = 0
        self._rejected_reported = 0
        self._last_now_ns = now_ns

    def boot(self, now_ns: int, reset_cause: Fault = Fault.NONE) -> bytes:
        """Reset everything (a Mega reset) and return the READY frame to send.

        ``reset_cause``: bits 9-11 of the fault word (none: an external reset, what a port
        open does to a Mega).
        """
        self._reset(now_ns, reset_cause)
        # a lone delimiter first: it ends whatever frame the reset cut off at the host
        return b"\x00" + self._send(ReadyFrame())

    def _send(self, frame: ReadyFrame | TelemetryFrame) -> bytes:
        data = encode(frame, self.tx_seq)
        self.tx_seq = next_seq(self.tx_seq)
        return data

    def _clock(self, now_ns: int) -> None:
        if now_ns < self._last_now_ns:
            raise ClockError(f"now_ns {now_ns} before {self._last_now_ns}")
        self._last_now_ns = now_ns

    def receive(self, data: bytes, now_ns: int) -> None:
        """Consume bytes from the host that arrived by ``now_ns``."""
        self._clock(now_ns)
        for decoded in self.decoder.feed(data):
            frame = decoded.frame
            if isinstance(frame, MotionFrame):
                self._on_motion(frame, decoded.seq, now_ns)
            elif isinstance(frame, StopFrame):
                self._stop()
            else:  # TELEMETRY or READY: valid, wrong direction; counted as unknown_type
                self.wrong_direction += 1

    @property
    def rejected_total(self) -> int:
        """Frames rejected by the receiver, the ordering rule or the direction check."""
        return self.decoder.rejected_total + self.stale_dropped + self.wrong_direction

    def _is_stale(self, seq: int) -> bool:
        if self.commands_this_boot == 0:
            return False  # the first command after boot is accepted whatever its seq
        return -STALE_SEQ_WINDOW <= seq_delta(seq, self.last_command_seq) <= 0

    def _on_motion(self, frame: MotionFrame, seq: int, now_ns: int) -> None:
        if self._is_stale(seq):
            self.stale_dropped += 1
            if frame.flags & CommandFlags.EMERGENCY_STOP:
                self._stop()  # a stop is obeyed even from an old frame
            return
        self.commands_this_boot += 1
        if frame.flags & CommandFlags.CLEAR_FAULTS:
            self.latched = Fault.NONE
        self.last_command_ns = now_ns
        self.last_command_seq = seq
        self.commands_received += 1
        if frame.flags & CommandFlags.EMERGENCY_STOP:
            self._stop()
            return
        self.emergency_stop = False
        self.targets = ActuatorTargets(
            left_mps=frame.left_wheel_mm_s / 1000.0,
            right_mps=frame.right_wheel_mm_s / 1000.0,
            lift_mps=frame.lift_mm_s / 1000.0,
            arm_mps=frame.arm_mm_s / 1000.0,
            outrigger=_OUTRIGGER_COMMAND[frame.outrigger],
        )

    def _stop(self) -> None:
        self.emergency_stop = True
        self.stop_frames += 1
        self.targets = STOPPED

    def watchdog_tripped(self, now_ns: int) -> bool:
        """No valid MOTION_COMMAND for 250 ms by the next check (or none since boot)."""
        last = self.last_command_ns
        return last is None or now_ns + self.check_period_ns - last >= WATCHDOG_TIMEOUT_NS

    def control(self, now_ns: int) -> Control:
        """Motor targets for the step starting at ``now_ns``, after the watchdog check."""
        self._clock(now_ns)
        tripped = self.watchdog_tripped(now_ns)
        if tripped:
            self.targets = STOPPED
        stop = tripped or self.emergency_stop
        return Control(STOPPED if stop else self.targets, stop, tripped, self.emergency_stop)

    def telemetry_due(self, now_ns: int) -> bool:
        """Whether the next scheduled TELEMETRY is due at ``now_ns``."""
        due_ns = self.boot_ns + round(self.telemetry_sent * _NS_PER_S / self.telemetry_hz)
        return now_ns >= due_ns

    def faults(self, now_ns: int, robot: RobotState) -> Fault:
        """The fault bits as of ``now_ns``."""
        bits = self.latched
        if self.watchdog_tripped(now_ns):
            bits |= Fault.WATCHDOG_TRIPPED
        if self.emergency_stop:
            bits |= Fault.EMERGENCY_STOP
        if self.rejected_total > self._rejected_reported:
            bits |= Fault.RX_REJECTED
        if robot.at_limit:
            bits |= Fault.LIMIT_REACHED
        return bits

    def telemetry(
        self, now_ns: int, robot: RobotState, readings: tuple[RangeReading, ...]
    ) -> bytes:
        """Encode one TELEMETRY frame for the state at ``now_ns`` and advance the schedule.

        ``readings`` must be in the protocol's SENSOR_POSITIONS order.
        """
        self._clock(now_ns)
        if len(readings) != 4:
            raise FirmwareError(f"need four range readings, got {len(readings)}")
        frame = TelemetryFrame(
            ranges_mm=(
                readings[0].range_mm,
                readings[1].range_mm,
                readings[2].range_mm,
                readings[3].range_mm,
            ),
            range_status=(
                readings[0].status,
                readings[1].status,
                readings[2].status,
                readings[3].status,
            ),
            left_wheel_mm_s=robot.left_mps * 1000.0,
            right_wheel_mm_s=robot.right_mps * 1000.0,
            lift_position_mm=robot.lift_m * 1000.0,
            arm_position_mm=robot.arm_m * 1000.0,
            outrigger=_OUTRIGGER_STATE[robot.outrigger],
            faults=self.faults(now_ns, robot),
            uptime_ms=((now_ns - self.boot_ns) // 1_000_000) & 0xFFFF_FFFF,
            last_command_seq=self.last_command_seq,
        )
        self._rejected_reported = self.rejected_total
        # Next slot strictly after now: a late caller skips missed slots instead of bursting.
        elapsed_ns = now_ns - self.boot_ns
        self.telemetry_sent = max(
            self.telemetry_sent + 1, int(elapsed_ns * self.telemetry_hz // _NS_PER_S) + 1
        )
        return self._send(frame)
