"""The follower's body and world driven by the real firmware's motor drivers (simavr).

With ``firmware: simavr`` the firmware is the ELF running in the harness, and what moves the
robot is what its five L6470s do: each harness status report gives every driver's signed
full-step rate at a cycle count. :class:`SimavrBody` turns those rates into axis speeds with
the firmware's own constants (services/sim_follower/mechanics.py), integrates them over the
simulated time between reports (wheels: the exact differential-drive arc; lift, arm and
outriggers: positions stopped by their travel ends, as a leadscrew on its end stop), and
gives back what the board's sensors see: four ToF ranges from the world's ray casts and the
outrigger end switches.

:class:`LinkMonitor` watches the bytes both ways with the protocol codec, for ground truth:
the valid MOTION_COMMANDs the host sent (and when), and the firmware's last TELEMETRY faults.

Pure: time arrives as arguments (cycle counts and ``now_ns``), randomness from the caller.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from services.gateway.protocol import Decoder, Fault, MotionFrame, TelemetryFrame
from services.scenario import World
from services.sim_follower import mechanics as mech
from services.sim_follower import simavr_link as link
from services.sim_follower.robot import RobotState, integrate_pose
from services.sim_follower.simulator import SimParams, Truth
from services.sim_follower.world import (
    Pose2D,
    RangeReading,
    contacts,
    discs_at,
    new_collisions,
    read_sensors,
    static_segments,
)

_NS_PER_S = 1_000_000_000


@dataclass(frozen=True, slots=True)
class AxisSpeeds:
    """Axis speeds [m/s] from the drivers' step rates (protocol sign conventions)."""

    left_mps: float
    right_mps: float
    lift_mps: float
    arm_mps: float
    outrigger_mps: float


def axis_speeds(status: link.Status) -> AxisSpeeds:
    d = status.drivers
    return AxisSpeeds(*(mech.mm_s(i, d[i].speed_steps_s) / 1000.0 for i in range(link.N_DRIVERS)))


def _travel(
    position_m: float, speed_mps: float, travel_m: float, dt_s: float
) -> tuple[float, bool]:
    """Position after dt on a screw with hard ends, and whether it is pushing on one."""
    new = position_m + speed_mps * dt_s
    if new <= 0.0:
        return 0.0, speed_mps < 0.0
    if new >= travel_m:
        return travel_m, speed_mps > 0.0
    return new, False


class SimavrBody:
    """Robot, world and sensors stepped on the simulated MCU's clock."""

    def __init__(
        self,
        world: World,
        params: SimParams,
        rng: np.random.Generator,
        start_ns: int,
        period_s: float | None = None,
    ) -> None:
        self.world = world
        self.params = params
        self.rng = rng
        self.start_ns = start_ns
        self.period_ns = None if period_s is None else round(period_s * _NS_PER_S)
        self.segments = static_segments(world)
        s = world.robot_start
        self.robot = RobotState(Pose2D(s.x_m, s.y_m, s.heading_rad))
        self.outrigger_m = 0.0  # starts retracted: on the retracted switch
        self.contacts: frozenset[str] = frozenset()
        self.collision_count = 0
        self.readings: tuple[RangeReading, ...] = ()
        self.last_cycle: int | None = None
        self.frequency_hz = 16_000_000
        self.period_index = 0
        self.speeds = AxisSpeeds(0.0, 0.0, 0.0, 0.0, 0.0)

    def world_time_s(self, now_ns: int) -> tuple[float, int]:
        since = now_ns - self.start_ns
        if self.period_ns is None:
            return since / _NS_PER_S, 0
        return (since % self.period_ns) / _NS_PER_S, since // self.period_ns

    def on_status(self, status: link.Status, now_ns: int) -> None:
        """Integrate the body to the status report's cycle at the previous report's speeds
        (the harness reports every few ms: a rate held over one report interval)."""
        if self.last_cycle is not None and status.cycle > self.last_cycle:
            dt = (status.cycle - self.last_cycle) / self.frequency_hz
            self._integrate(dt)
        self.last_cycle = status.cycle
        self.speeds = axis_speeds(status)
        r = self.robot
        self.robot = replace(
            r,
            left_mps=self.speeds.left_mps,
            right_mps=self.speeds.right_mps,
            lift_mps=self.speeds.lift_mps,
            arm_mps=self.speeds.arm_mps,
        )
        self._check_world(now_ns)

    def _integrate(self, dt: float) -> None:
        r, p, v = self.robot, self.params.robot, self.speeds
        pose = integrate_pose(r.pose, v.left_mps, v.right_mps, p.track_m, dt)
        lift, lift_lim = _travel(r.lift_m, v.lift_mps, p.lift_travel_m, dt)
        arm, arm_lim = _travel(r.arm_m, v.arm_mps, p.arm_travel_m, dt)
        stroke_m = mech.OUTRIGGER_STROKE_MM / 1000.0
        self.outrigger_m, _ = _travel(self.outrigger_m, v.outrigger_mps, stroke_m, dt)
        fraction = self.outrigger_m / stroke_m
        self.robot = replace(
            r,
            pose=pose,
            lift_m=lift,
            arm_m=arm,
            outrigger_fraction=fraction,
            outrigger_target=1.0
            if v.outrigger_mps > 0
            else 0.0
            if v.outrigger_mps < 0
            else fraction,
            at_limit=lift_lim or arm_lim,
        )

    def _check_world(self, now_ns: int) -> None:
        t_s, index = self.world_time_s(now_ns)
        if index != self.period_index:  # a looping scenario starts over at its start pose
            self.period_index = index
            s = self.world.robot_start
            self.robot = replace(self.robot, pose=Pose2D(s.x_m, s.y_m, s.heading_rad))
            self.contacts = frozenset()
        fp = self.params.robot.footprint
        current = contacts(self.world, self.segments, self.robot.pose, fp, t_s)
        self.collision_count += new_collisions(self.contacts, current)
        self.contacts = current

    def switches(self) -> tuple[bool, bool]:
        """(retracted closed, deployed closed): each switch closes at its end of the stroke."""
        stroke_m = mech.OUTRIGGER_STROKE_MM / 1000.0
        return self.outrigger_m <= 0.0, self.outrigger_m >= stroke_m

    def sense(self, now_ns: int) -> bytes:
        """Cast the four ToF sensors and return the harness record that sets them."""
        t_s, _ = self.world_time_s(now_ns)
        self.readings = read_sensors(
            self.robot.pose,
            self.segments,
            discs_at(self.world, t_s),
            self.params.robot.footprint,
            self.params.sensors,
            self.rng,
        )
        return link.ranges([(r.range_mm, r.status) for r in self.readings])

    def truth(self, now_ns: int, monitor: LinkMonitor) -> Truth:
        t_s, index = self.world_time_s(now_ns)
        return Truth(
            stamp_ns=now_ns,
            world_t_s=t_s,
            period_index=index,
            robot=self.robot,
            readings=self.readings,
            contacts=self.contacts,
            collision_count=self.collision_count,
            watchdog_tripped=bool(monitor.faults & Fault.WATCHDOG_TRIPPED),
            emergency_stop=bool(monitor.faults & Fault.EMERGENCY_STOP),
            movers=tuple((d.x_m, d.y_m) for d in discs_at(self.world, t_s)),
        )


class LinkMonitor:
    """What crossed the serial link, decoded with the protocol codec (ground truth only)."""

    def __init__(self) -> None:
        self.host = Decoder()
        self.mcu = Decoder()
        self.commands_received = 0
        self.last_command_ns: int | None = None
        self.faults = Fault.WATCHDOG_TRIPPED  # nothing heard yet: the motors are not driven
        self.telemetry = 0
        # The MCU's cycle count when the last valid command entered its UART: the first
        # report whose consumed-byte count covers the command's last byte (the bytes then
        # still wait in the 64-byte FIFO, so ages can only overstate).
        self.last_command_cycle: int | None = None
        self._sent = 0  # host bytes handed to the harness
        self._pending: deque[int] = deque(maxlen=64)  # stream offsets ending a valid command

    def reset(self) -> None:
        """A new connection: partial frames on either side belong to the old one."""
        self.host = Decoder()
        self.mcu = Decoder()

    def from_host(self, data: bytes, now_ns: int) -> None:
        start = 0
        while start < len(data):  # frame by frame, to know where each one ends
            end = data.find(b"\x00", start)
            end = len(data) if end < 0 else end + 1
            for d in self.host.feed(data[start:end]):
                if isinstance(d.frame, MotionFrame):
                    self.commands_received += 1
                    self.last_command_ns = now_ns
                    self._pending.append(self._sent + end)
            start = end
        self._sent += len(data)

    def backlog(self, status: link.Status | None) -> int:
        """Host bytes handed to the harness that the MCU's UART has not taken yet."""
        consumed = 0 if status is None else status.rx_fed + status.rx_dropped
        return max(0, self._sent - consumed)

    def on_status(self, status: link.Status) -> None:
        consumed = status.rx_fed + status.rx_dropped
        while self._pending and self._pending[0] <= consumed:
            self._pending.popleft()
            self.last_command_cycle = status.cycle

    def command_age_s(self, cycle: int | None, frequency_hz: int) -> float | None:
        """Age of the last valid command on the simulated MCU's clock."""
        if self.last_command_cycle is None or cycle is None:
            return None
        return max(0, cycle - self.last_command_cycle) / frequency_hz

    def from_mcu(self, data: bytes) -> None:
        for d in self.mcu.feed(data):
            if isinstance(d.frame, TelemetryFrame):
                self.faults = d.frame.faults
                self.telemetry += 1
