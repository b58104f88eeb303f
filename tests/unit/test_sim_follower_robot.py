"""Kinematics and actuator limits of the simulated follower's body."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.sim_follower.robot import (
    ActuatorTargets,
    RobotParams,
    RobotState,
    StepError,
    integrate_pose,
    step_robot,
)
from services.sim_follower.world import Pose2D

P = RobotParams()
ORIGIN = Pose2D(0.0, 0.0, 0.0)


def drive(
    targets: ActuatorTargets, seconds: float, state: RobotState | None = None, dt_s: float = 0.01
) -> RobotState:
    state = state or RobotState(ORIGIN)
    for _ in range(round(seconds / dt_s)):
        state = step_robot(state, targets, dt_s, P)
    return state


def test_straight_line_distance_after_ramp() -> None:
    s = drive(ActuatorTargets(0.2, 0.2), 2.0)
    # 0.2 s ramp at 1 m/s^2 covers 0.02 m; then 1.8 s at 0.2 m/s.
    assert s.pose.x_m == pytest.approx(0.02 + 0.36, abs=2e-3)
    assert s.pose.y_m == pytest.approx(0.0)
    assert s.left_mps == pytest.approx(0.2)


def test_wheel_acceleration_is_limited() -> None:
    s = step_robot(RobotState(ORIGIN), ActuatorTargets(0.5, -0.5), 0.1, P)
    assert s.left_mps == pytest.approx(P.wheel_accel_mps2 * 0.1)
    assert s.right_mps == pytest.approx(-P.wheel_accel_mps2 * 0.1)


def test_wheel_speed_is_clipped() -> None:
    s = drive(ActuatorTargets(5.0, 5.0), 1.0)
    assert s.left_mps == pytest.approx(P.max_wheel_mps)


def test_spin_in_place_turns_by_w_t() -> None:
    s = drive(ActuatorTargets(-0.1, 0.1), 2.0)
    # Rate 0.2 / 0.2 = 1 rad/s after a 0.1 s ramp (which adds 0.05 rad less).
    assert s.pose.heading_rad == pytest.approx(2.0 - 0.05, abs=0.01)
    assert math.hypot(s.pose.x_m, s.pose.y_m) == pytest.approx(0.0, abs=1e-9)


@given(
    left=st.floats(-0.5, 0.5),
    right=st.floats(-0.5, 0.5),
    dt=st.floats(0.001, 0.5),
)
def test_exact_arc_matches_many_small_steps(left: float, right: float, dt: float) -> None:
    one = integrate_pose(ORIGIN, left, right, 0.2, dt)
    many = ORIGIN
    for _ in range(200):
        many = integrate_pose(many, left, right, 0.2, dt / 200)
    assert one.x_m == pytest.approx(many.x_m, abs=1e-9)
    assert one.y_m == pytest.approx(many.y_m, abs=1e-9)
    assert math.remainder(one.heading_rad - many.heading_rad, math.tau) == pytest.approx(
        0.0, abs=1e-9
    )


def test_quarter_circle_about_the_left_wheel() -> None:
    # Left wheel still, right at 0.2 m/s: the centre circles the left wheel at radius 0.1 m.
    quarter_s = (math.pi / 2) / (0.2 / 0.2)
    pose = integrate_pose(ORIGIN, 0.0, 0.2, 0.2, quarter_s)
    assert (pose.x_m, pose.y_m) == pytest.approx((0.1, 0.1))
    assert pose.heading_rad == pytest.approx(math.pi / 2)


def test_lift_and_arm_stop_at_their_travel_limits() -> None:
    s = drive(ActuatorTargets(lift_mps=1.0, arm_mps=1.0), 10.0)
    assert s.lift_m == pytest.approx(P.lift_travel_m)
    assert s.arm_m == pytest.approx(P.arm_travel_m)
    assert s.at_limit and s.lift_mps == 0.0 and s.arm_mps == 0.0
    s = drive(ActuatorTargets(lift_mps=-0.01, arm_mps=-0.01), 1.0, s)
    assert s.lift_m == pytest.approx(P.lift_travel_m - 0.01)
    assert not s.at_limit
    s = drive(ActuatorTargets(lift_mps=-1.0, arm_mps=-1.0), 10.0, s)
    assert s.lift_m == 0.0 and s.arm_m == 0.0 and s.at_limit


def test_lift_speed_is_clipped() -> None:
    s = drive(ActuatorTargets(lift_mps=1.0), 1.0)
    assert s.lift_m == pytest.approx(P.max_lift_mps * 1.0)


def test_outriggers_take_their_travel_time_and_hold() -> None:
    s = drive(ActuatorTargets(outrigger="deploy"), P.outrigger_travel_s / 2)
    assert s.outrigger == "moving"
    s = drive(ActuatorTargets(outrigger="hold"), P.outrigger_travel_s, s)
    assert s.outrigger == "deployed"
    s = drive(ActuatorTargets(outrigger="retract"), P.outrigger_travel_s * 0.99, s)
    assert s.outrigger == "moving"
    s = drive(ActuatorTargets(outrigger="hold"), 0.05, s)
    assert s.outrigger == "retracted"


def test_hard_stop_zeroes_at_once_and_freezes_outriggers() -> None:
    s = drive(ActuatorTargets(0.3, 0.3, 0.02, 0.02, "deploy"), 0.5)
    assert s.outrigger == "moving" and s.left_mps > 0.29
    stopped = step_robot(s, ActuatorTargets(0.3, 0.3, 0.02, 0.02), 0.0, P, hard_stop=True)
    assert (stopped.left_mps, stopped.right_mps, stopped.lift_mps, stopped.arm_mps) == (
        0.0,
        0.0,
        0.0,
        0.0,
    )
    assert stopped.pose == s.pose
    later = drive(ActuatorTargets(), 2.0, stopped)
    assert later.outrigger_fraction == pytest.approx(s.outrigger_fraction)


def test_negative_dt_is_rejected() -> None:
    with pytest.raises(StepError):
        step_robot(RobotState(ORIGIN), ActuatorTargets(), -0.01, P)
