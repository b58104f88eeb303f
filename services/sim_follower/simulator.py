"""The whole simulated follower: firmware + body + world, advanced on a caller's clock.

Each :meth:`Simulator.advance` call at ``now_ns`` does, in order:

1. integrate the body over [previous call, now] with the previous control (targets fixed
   during the step, as a motor driver holds its last set-point);
2. hand the bytes received in that interval to the firmware (they count as arrived at now);
3. run the firmware's watchdog and take its new control; a hard stop zeroes every speed
   at ``now`` (so a watchdog trip at the 250 ms mark shows zero wheel speed at that instant);
4. check contacts (new ones are counted as collisions);
5. send TELEMETRY when due, with freshly cast sensor readings.

:meth:`Simulator.connect` is a Mega reset (what opening its port does): firmware state
cleared and READY returned; the robot stays where it is, motors stopped.

World time is ``(now - start) mod period`` when a period is given (a looping scenario): the
movers then repeat, and at each period boundary the robot is put back at the scenario's
start pose with its contacts cleared, so a looping session replays the same situation.

Pure: no sockets, no clock; randomness from the caller's numpy Generator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from services.scenario import World
from services.sim_follower.firmware import DEFAULT_TELEMETRY_HZ, Control, Firmware
from services.sim_follower.robot import STOPPED, RobotParams, RobotState, step_robot
from services.sim_follower.world import (
    Pose2D,
    RangeReading,
    SensorParams,
    contacts,
    discs_at,
    new_collisions,
    read_sensors,
    static_segments,
)

_NS_PER_S = 1_000_000_000


class SimulatorError(ValueError):
    """Base class of this module's errors."""


class TimeError(SimulatorError):
    """``advance`` called with a time before the previous one."""


class SimParams(BaseModel):
    """The simulated follower's configuration (the core part of the service settings)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    robot: RobotParams = Field(default_factory=RobotParams, description="Body and actuators")
    sensors: SensorParams = Field(default_factory=SensorParams, description="VL53L0X model")
    telemetry_hz: float = Field(
        default=DEFAULT_TELEMETRY_HZ, gt=0, le=200, description="TELEMETRY rate [Hz]"
    )
    control_period_s: float = Field(
        default=0.0, ge=0, lt=0.25, description="Firmware watchdog check period [s] (0: exact)"
    )


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth at one instant, for sim/truth."""

    stamp_ns: int
    world_t_s: float
    period_index: int
    robot: RobotState
    readings: tuple[RangeReading, ...]
    contacts: frozenset[str]
    collision_count: int
    watchdog_tripped: bool
    emergency_stop: bool
    movers: tuple[tuple[float, float], ...]


def _start_pose(world: World) -> Pose2D:
    s = world.robot_start
    return Pose2D(s.x_m, s.y_m, s.heading_rad)


class Simulator:
    """Firmware, body and world of the simulated follower."""

    def __init__(
        self,
        world: World,
        params: SimParams,
        rng: np.random.Generator,
        start_ns: int,
        period_s: float | None = None,
    ) -> None:
        if period_s is not None and period_s <= 0:
            raise SimulatorError(f"period_s={period_s!r} must be positive")
        self.world = world
        self.params = params
        self.rng = rng
        self.start_ns = start_ns
        self.period_ns = None if period_s is None else round(period_s * _NS_PER_S)
        self.segments = static_segments(world)
        self.firmware = Firmware(params.telemetry_hz, round(params.control_period_s * _NS_PER_S))
        self.firmware.boot(start_ns)  # powered on at the start; nobody listens to this READY
        self.robot = RobotState(_start_pose(world))
        self.contacts: frozenset[str] = frozenset()
        self.collision_count = 0
        self.readings: tuple[RangeReading, ...] = ()
        self.last_ns = start_ns
        self.period_index = 0
        self._control = Control(STOPPED, True, True, False)

    def connect(self, now_ns: int) -> bytes:
        """A port open resets the Mega: firmware cleared, motors stopped, READY returned."""
        self._catch_up(now_ns)
        self.robot = step_robot(self.robot, STOPPED, 0.0, self.params.robot, hard_stop=True)
        self._control = Control(STOPPED, True, True, False)
        return self.firmware.boot(now_ns)

    def world_time_s(self, now_ns: int) -> tuple[float, int]:
        """World time [s] and the period index at ``now_ns``."""
        since = now_ns - self.start_ns
        if self.period_ns is None:
            return since / _NS_PER_S, 0
        return (since % self.period_ns) / _NS_PER_S, since // self.period_ns

    def _catch_up(self, now_ns: int) -> None:
        if now_ns < self.last_ns:
            raise TimeError(f"now_ns {now_ns} before {self.last_ns}")
        dt_s = (now_ns - self.last_ns) / _NS_PER_S
        c = self._control
        self.robot = step_robot(self.robot, c.targets, dt_s, self.params.robot, False)
        self.last_ns = now_ns
        _, index = self.world_time_s(now_ns)
        if index != self.period_index:
            self.period_index = index
            self.robot = replace(self.robot, pose=_start_pose(self.world))
            self.contacts = frozenset()

    def advance(self, rx: bytes, now_ns: int) -> bytes:
        """Step to ``now_ns`` with the bytes received since the last call; bytes to send."""
        self._catch_up(now_ns)
        self.firmware.receive(rx, now_ns)
        self._control = self.firmware.control(now_ns)
        if self._control.hard_stop:
            self.robot = step_robot(self.robot, STOPPED, 0.0, self.params.robot, True)
        t_s, _ = self.world_time_s(now_ns)
        current = contacts(
            self.world, self.segments, self.robot.pose, self.params.robot.footprint, t_s
        )
        self.collision_count += new_collisions(self.contacts, current)
        self.contacts = current
        if not self.firmware.telemetry_due(now_ns):
            return b""
        self.readings = self._read(t_s)
        return self.firmware.telemetry(now_ns, self.robot, self.readings)

    def _read(self, t_s: float) -> tuple[RangeReading, ...]:
        return read_sensors(
            self.robot.pose,
            self.segments,
            discs_at(self.world, t_s),
            self.params.robot.footprint,
            self.params.sensors,
            self.rng,
        )

    def truth(self, now_ns: int) -> Truth:
        """Ground truth as of the last :meth:`advance` (stamped ``now_ns``)."""
        t_s, index = self.world_time_s(self.last_ns)
        return Truth(
            stamp_ns=now_ns,
            world_t_s=t_s,
            period_index=index,
            robot=self.robot,
            readings=self.readings,
            contacts=self.contacts,
            collision_count=self.collision_count,
            watchdog_tripped=self._control.watchdog_tripped,
            emergency_stop=self._control.emergency_stop,
            movers=tuple((d.x_m, d.y_m) for d in discs_at(self.world, t_s)),
        )
