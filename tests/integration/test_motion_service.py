"""The motion service over real zenoh on loopback."""

from __future__ import annotations

import time
from typing import Any

from schemas.messages import Behavior
from schemas.topics import ESTIMATE, FORCE, MOTION_COMMAND, OBSTACLE
from services.common.clock import now_ns
from services.motion.service import NAME, MotionSettings, serve
from tests.helpers import running, wait_for
from tests.messages import force_sample, intention_estimate, obstacle_reading, obstacle_state


class Operator:
    """Publishes estimate, force and obstacles like the upstream services would."""

    def __init__(self, bus) -> None:
        self.est, self.force, self.obs = (
            bus.publisher(ESTIMATE),
            bus.publisher(FORCE),
            bus.publisher(OBSTACLE),
        )
        self.bus = bus

    def send(
        self,
        behavior: str = "move",
        fx: float = 20.0,
        front_m: float | None = None,
        front_v: float = 0.0,
    ) -> None:
        b = Behavior(behavior)
        self.est.put(
            intention_estimate(
                self.est.header(), risk=-0.5, risk_corrected=-0.5, behavior=b, raw_behavior=b
            )
        )
        self.force.put(force_sample(self.force.header(), fx_n=fx))
        front = obstacle_reading("front", front_m, approach_velocity_mps=front_v)
        sensors = (front, *(obstacle_reading(p) for p in ("back", "left", "right")))
        self.obs.put(obstacle_state(self.obs.header(), sensors=sensors))


def settings(robot_id, zenoh_settings) -> MotionSettings:
    return MotionSettings(robot_id=robot_id, zenoh=zenoh_settings)


def test_move_drives_at_fixed_rate_with_deadlines(make_bus, robot_id, zenoh_settings):
    listener = make_bus("listener")
    commands = listener.subscribe(MOTION_COMMAND)
    op = Operator(make_bus("operator"))
    with running(serve, settings(robot_id, zenoh_settings), make_bus(NAME)):
        got: list[Any] = []

        def moving():
            op.send("move", 20.0)
            got.extend(commands.poll())
            return got and got[-1].msg.left_wheel_mps > 0.25

        wait_for(moving, timeout_s=10.0, period_s=0.05)
        got.clear()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            op.send("move", 20.0)
            time.sleep(0.05)
            got.extend(commands.poll())
    msgs = [r.msg for r in got]
    assert 40 <= len(msgs) <= 60  # 50 Hz for one second
    assert all(m.behavior == "move" and m.outrigger == "retract" for m in msgs)
    assert all(m.deadline_ns - m.header.stamp_ns == 100_000_000 for m in msgs)
    assert msgs[-1].left_wheel_mps == msgs[-1].right_wheel_mps
    seqs = [m.header.seq for m in msgs]
    assert seqs == sorted(seqs)


def test_stale_estimate_gives_zero_commands_with_emergency_flag(make_bus, robot_id, zenoh_settings):
    listener = make_bus("listener")
    commands = listener.subscribe(MOTION_COMMAND)
    op = Operator(make_bus("operator"))
    with running(serve, settings(robot_id, zenoh_settings), make_bus(NAME)):

        def moving():
            op.send("move", 20.0)
            return any(r.msg.left_wheel_mps > 0.25 for r in commands.poll())

        wait_for(moving, timeout_s=10.0, period_s=0.05)
        last_estimate_ns = now_ns()
        got: list[Any] = []

        def stopped_and_flagged():
            got.extend(commands.poll())
            return got and got[-1].msg.left_wheel_mps == 0.0 and got[-1].msg.emergency_stop

        wait_for(stopped_and_flagged, timeout_s=3.0)
    first_flag = next(r.msg for r in got if r.msg.emergency_stop)
    age_s = (first_flag.header.stamp_ns - last_estimate_ns) / 1e9
    # Flagged once the estimate is older than the 0.5 s limit, and not long after.
    assert 0.45 <= age_s <= 0.8
    assert first_flag.behavior == "stop"


def test_ttc_stop_from_obstacle_state(make_bus, robot_id, zenoh_settings):
    listener = make_bus("listener")
    commands = listener.subscribe(MOTION_COMMAND)
    op = Operator(make_bus("operator"))
    with running(serve, settings(robot_id, zenoh_settings), make_bus(NAME)):

        def moving():
            op.send("move", 20.0)
            return any(r.msg.left_wheel_mps > 0.25 for r in commands.poll())

        wait_for(moving, timeout_s=10.0, period_s=0.05)

        def stopped():
            op.send("avoid_during_movement", 20.0, front_m=0.5, front_v=1.0)
            got = commands.poll()
            return got and got[-1].msg.left_wheel_mps == 0.0 and got[-1].msg.emergency_stop

        wait_for(stopped, timeout_s=3.0, period_s=0.02)


def test_malformed_inputs_are_counted_and_dropped(make_bus, robot_id, zenoh_settings):
    listener = make_bus("listener")
    commands = listener.subscribe(MOTION_COMMAND)
    op = Operator(make_bus("operator"))
    service_bus = make_bus(NAME)
    with running(serve, settings(robot_id, zenoh_settings), service_bus):

        def moving():
            op.send("move", 20.0)
            return any(r.msg.left_wheel_mps > 0.25 for r in commands.poll())

        wait_for(moving, timeout_s=10.0, period_s=0.05)
        for suffix in ("intention/estimate", "leader/force", "follower/obstacle", "follower/state"):
            op.bus.put_raw(f"lfr/{robot_id}/{suffix}", b'{"header": 1}', "application/json")
            op.bus.put_raw(f"lfr/{robot_id}/{suffix}", b"\xff\x00", "application/json")

        def counted_and_still_moving():
            op.send("move", 20.0)
            got = commands.poll()
            return (
                service_bus.counters()["invalid"] == 8 and got and got[-1].msg.left_wheel_mps > 0.25
            )

        wait_for(counted_and_still_moving, timeout_s=5.0, period_s=0.05)
