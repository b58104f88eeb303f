"""motion: the motion generator at a fixed rate (services/motion/generator.py).

Subscribes: intention/estimate (IntentionEstimate), leader/force (ForceSample),
            follower/obstacle (ObstacleState), follower/state (FollowerState: outriggers).
Publishes:  motion/command (MotionCommand) every 1/``rate_hz`` s (50 Hz default), each with
            ``deadline_ns = stamp + params.command_deadline_s``. It keeps publishing when its
            inputs stop: a stale or missing estimate gives all-zero commands, so the gateway
            and the follower see a live stream that says "stand still".
Config:     config/motion.yaml (``rate_hz``, ``follower_state_max_age_s``, ``input_poll_s``,
            ``params``: MotionParams). Between ticks it decodes arriving inputs.

``emergency_stop`` is set on the command when the generator stopped for a stale estimate or
a time-to-collision below the threshold; a plain ``stop`` behavior brakes on the
generator's emergency ramp without asking the firmware for a hard stop.
"""

from __future__ import annotations

import logging
import threading
import time

from pydantic import Field

from schemas.messages import (
    Behavior,
    FollowerState,
    ForceSample,
    IntentionEstimate,
    MotionCommand,
    ObstacleState,
)
from schemas.topics import ESTIMATE, FOLLOWER_STATE, FORCE, MOTION_COMMAND, OBSTACLE
from services.common.bus import Bus, Inbox, Publisher, sleep_decoding
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.motion import generator as gen

NAME = "motion"
SUBSCRIBES = (ESTIMATE, FORCE, OBSTACLE, FOLLOWER_STATE)
PUBLISHES = (MOTION_COMMAND,)

log = logging.getLogger("lfr.motion")


class MotionSettings(ServiceSettings):
    rate_hz: float = Field(default=50.0, gt=0, le=1000, description="Command rate [Hz]")
    follower_state_max_age_s: float = Field(
        default=0.5, gt=0, description="Older follower/state is not trusted for outriggers [s]"
    )
    input_poll_s: float = Field(default=0.005, gt=0, le=0.1, description="Input decode period [s]")
    params: gen.MotionParams = Field(
        default_factory=gen.MotionParams, description="Motion generator parameters"
    )


def estimate_view(msg: IntentionEstimate) -> gen.EstimateView:
    """The generator's view of an estimate; the corrected risk when there is one."""
    risk = msg.risk_corrected if msg.risk_corrected is not None else msg.risk
    behavior = Behavior.STOP if msg.stale else msg.behavior
    return gen.EstimateView(behavior, 0.0 if risk is None else risk, msg.header.stamp_ns)


def force_view(msg: ForceSample) -> gen.ForceView | None:
    """A valid force sample as the generator sees it; an invalid one is no force."""
    if not msg.valid:
        return None
    return gen.ForceView(msg.fx_n, msg.fy_n, msg.fz_n, msg.header.stamp_ns)


def obstacles_view(msg: ObstacleState) -> gen.ObstaclesView:
    sensors = tuple(
        gen.SensorObstacle(s.position, s.distance_m, s.approach_velocity_mps) for s in msg.sensors
    )
    return gen.ObstaclesView(sensors, msg.header.stamp_ns)


def outriggers_report(msg: FollowerState | None, now: int, max_age_s: float) -> bool | None:
    """The follower's outrigger report when fresh enough to trust, else None."""
    if msg is None or now - msg.header.stamp_ns > max_age_s * 1e9:
        return None
    return msg.outriggers_deployed


def to_command(
    sp: gen.MotionSetpoint, pub: Publisher[MotionCommand], estimate_seq: int | None
) -> MotionCommand:
    return MotionCommand(
        header=pub.header(stamp_ns=sp.stamp_ns),
        left_wheel_mps=sp.left_mps,
        right_wheel_mps=sp.right_mps,
        lift_mps=sp.lift_mps,
        arm_mps=sp.arm_mps,
        outrigger=sp.outrigger,
        behavior=sp.behavior,
        deadline_ns=sp.deadline_ns,
        estimate_seq=estimate_seq,
        emergency_stop=sp.emergency_stop,
    )


class _Inputs:
    """Latest-value slots over the four inboxes."""

    def __init__(self, bus: Bus) -> None:
        self.estimates: Inbox[IntentionEstimate] = bus.subscribe(ESTIMATE, capacity=16)
        self.forces: Inbox[ForceSample] = bus.subscribe(FORCE, capacity=64)
        self.obstacles: Inbox[ObstacleState] = bus.subscribe(OBSTACLE, capacity=16)
        self.states: Inbox[FollowerState] = bus.subscribe(FOLLOWER_STATE, capacity=16)
        self.inboxes = (self.estimates, self.forces, self.obstacles, self.states)

    def step(
        self, state: gen.GeneratorState, now: int, settings: MotionSettings
    ) -> tuple[gen.GeneratorState, gen.MotionSetpoint, int | None]:
        est, force = self.estimates.latest(), self.forces.latest()
        obs, follower = self.obstacles.latest(), self.states.latest()
        state, sp = gen.step(
            state,
            None if est is None else estimate_view(est.msg),
            None if force is None else force_view(force.msg),
            None if obs is None else obstacles_view(obs.msg),
            now,
            settings.params,
            outriggers_report(
                None if follower is None else follower.msg, now, settings.follower_state_max_age_s
            ),
        )
        return state, sp, None if est is None else est.msg.header.seq


def serve(settings: MotionSettings, bus: Bus, stop: threading.Event) -> None:
    inputs = _Inputs(bus)
    out = bus.publisher(MOTION_COMMAND)  # QoS from the topic registry
    period_s = 1.0 / settings.rate_hz
    state = gen.GeneratorState()
    next_s = time.monotonic()
    while not stop.is_set():
        state, sp, est_seq = inputs.step(state, now_ns(), settings)
        out.put(to_command(sp, out, est_seq))
        # Fixed-rate schedule on the monotonic clock; after a stall, skip missed ticks.
        next_s = max(next_s + period_s, time.monotonic())
        sleep_decoding(inputs.inboxes, stop, next_s, settings.input_poll_s)


main = main_for(NAME, MotionSettings, serve)

if __name__ == "__main__":
    main()
