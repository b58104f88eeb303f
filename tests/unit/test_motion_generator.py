"""Behaviour-by-behaviour tests of the pure motion generator."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.motion.generator import (
    EstimateView,
    ForceView,
    GeneratorState,
    MotionParams,
    MotionSetpoint,
    ObstaclesView,
    SensorObstacle,
    UnknownBehaviorError,
    ramp,
    shape_force,
    step,
    wheel_speeds,
)

P = MotionParams()
PERIOD_NS = 20_000_000  # 50 Hz
NS = 1_000_000_000


def clear(stamp_ns: int) -> ObstaclesView:
    return ObstaclesView(
        sensors=tuple(SensorObstacle(pos, None) for pos in ("front", "back", "left", "right")),
        stamp_ns=stamp_ns,
    )


def run(
    behavior: str,
    force: tuple[float, float, float],
    seconds: float,
    *,
    state: GeneratorState | None = None,
    start_ns: int = 0,
    risk: float = -1.0,
    obstacles: list[SensorObstacle] | None = None,
    params: MotionParams = P,
    outriggers_deployed: bool | None = None,
    estimate_stamp_ns: int | None = None,
) -> tuple[GeneratorState, list[MotionSetpoint]]:
    """Step at 50 Hz with fresh inputs (or a frozen estimate stamp) for ``seconds``."""
    state = state or GeneratorState()
    out: list[MotionSetpoint] = []
    for k in range(round(seconds * 50)):
        now = start_ns + k * PERIOD_NS
        est_stamp = now if estimate_stamp_ns is None else estimate_stamp_ns
        est = EstimateView(behavior, risk, est_stamp)
        f = ForceView(*force, stamp_ns=now)
        obs = clear(now) if obstacles is None else ObstaclesView(tuple(obstacles), now)
        state, sp = step(state, est, f, obs, now, params, outriggers_deployed)
        out.append(sp)
    return state, out


def test_shape_force_dead_band_gain_and_limit() -> None:
    assert shape_force(1.9, 2.0, 0.1, 1.0) == 0.0
    assert shape_force(-2.0, 2.0, 0.1, 1.0) == 0.0
    assert shape_force(5.0, 2.0, 0.1, 1.0) == pytest.approx(0.3)
    assert shape_force(-5.0, 2.0, 0.1, 1.0) == pytest.approx(-0.3)
    assert shape_force(100.0, 2.0, 0.1, 1.0) == 1.0


def test_ramp_limits_the_change_per_step() -> None:
    assert ramp(0.0, 1.0, 0.5, 0.1) == pytest.approx(0.05)
    assert ramp(0.0, 0.01, 0.5, 0.1) == pytest.approx(0.01)
    assert ramp(1.0, -1.0, 0.5, 0.1) == pytest.approx(0.95)


def test_wheel_speeds_follow_differential_drive() -> None:
    left, right = wheel_speeds(0.1, 1.0, 0.2, 1.0)
    assert left == pytest.approx(0.0)
    assert right == pytest.approx(0.2)


@given(
    v=st.floats(-2, 2, allow_nan=False),
    w=st.floats(-10, 10, allow_nan=False),
)
def test_wheel_limit_keeps_curvature(v: float, w: float) -> None:
    left, right = wheel_speeds(v, w, 0.2, 0.4)
    assert max(abs(left), abs(right)) <= 0.4 + 1e-12
    raw_left, raw_right = v - w * 0.1, v + w * 0.1
    # Same ratio of the two wheels: the cross product of the vectors vanishes.
    assert left * raw_right - right * raw_left == pytest.approx(0.0, abs=1e-9)


def test_move_forward_speed_from_fx_ramps_then_settles() -> None:
    fx = 10.0
    expected = P.forward_gain_mps_per_n * (fx - P.dead_band_n)
    _, out = run("move", (fx, 0.0, 0.0), 2.0)
    first_dt = 0.0  # first step has no dt
    assert out[0].forward_mps == first_dt
    assert out[1].forward_mps == pytest.approx(P.forward_accel_mps2 * 0.02)
    for a, b in itertools.pairwise(out):
        assert abs(b.forward_mps - a.forward_mps) <= P.forward_accel_mps2 * 0.02 + 1e-12
    assert out[-1].forward_mps == pytest.approx(expected)
    assert out[-1].left_mps == pytest.approx(expected)
    assert out[-1].right_mps == pytest.approx(expected)
    assert out[-1].arm_mps == 0.0 and out[-1].lift_mps == 0.0
    assert out[-1].outrigger == "retract"


def test_move_turn_rate_from_fy_left_is_positive() -> None:
    _, out = run("move", (0.0, 6.0, 0.0), 2.0)
    w = P.turn_gain_radps_per_n * (6.0 - P.dead_band_n)
    assert out[-1].turn_radps == pytest.approx(w)
    assert out[-1].right_mps > 0 > out[-1].left_mps
    assert out[-1].right_mps - out[-1].left_mps == pytest.approx(w * P.track_width_m)


def test_move_inside_dead_band_does_not_move() -> None:
    _, out = run("move", (1.5, -1.5, 30.0), 1.0)
    assert all(sp.left_mps == 0 and sp.right_mps == 0 for sp in out)
    assert all(sp.lift_mps == 0 for sp in out)


def test_move_respects_speed_limit() -> None:
    _, out = run("move", (500.0, 0.0, 0.0), 3.0)
    assert out[-1].forward_mps == pytest.approx(P.max_forward_mps)
    assert max(sp.forward_mps for sp in out) <= P.max_forward_mps + 1e-12


def test_move_holds_arm_and_lift_ramping_them_down() -> None:
    state, _ = run("operate_arm", (10.0, 0.0, 10.0), 3.0, outriggers_deployed=True)
    assert state.arm_mps > 0 and state.lift_mps > 0
    _, out = run(
        "move", (0.0, 0.0, 0.0), 1.0, state=state, start_ns=3 * NS, outriggers_deployed=False
    )
    for a, b in itertools.pairwise(out):
        assert abs(b.arm_mps - a.arm_mps) <= P.arm_accel_mps2 * 0.02 + 1e-12
    assert out[-1].arm_mps == 0.0 and out[-1].lift_mps == 0.0


def test_avoid_slows_with_risk() -> None:
    _, low = run("avoid_during_movement", (10.0, 0.0, 0.0), 3.0, risk=0.2)
    _, high = run("avoid_during_movement", (10.0, 0.0, 0.0), 3.0, risk=0.9)
    free = P.forward_gain_mps_per_n * 8.0
    assert low[-1].forward_mps == pytest.approx(free * 0.8)
    assert high[-1].forward_mps == pytest.approx(free * max(P.min_risk_scale, 0.1))
    assert high[-1].forward_mps < low[-1].forward_mps


def test_avoid_blocks_motion_toward_front_sensor_but_allows_backing_and_turning() -> None:
    front = [SensorObstacle("front", 0.4, 0.0)]
    _, fwd = run("avoid_during_movement", (10.0, 0.0, 0.0), 2.0, risk=0.5, obstacles=front)
    assert all(sp.forward_mps <= 0.0 for sp in fwd)
    assert fwd[-1].blocked == ("front",)
    _, back = run("avoid_during_movement", (-10.0, 6.0, 0.0), 2.0, risk=0.5, obstacles=front)
    assert back[-1].forward_mps < 0.0
    assert back[-1].turn_radps > 0.0


@pytest.mark.parametrize(
    ("position", "force", "axis", "sign"),
    [
        ("back", (-10.0, 0.0, 0.0), "forward_mps", -1),
        ("left", (0.0, 6.0, 0.0), "turn_radps", 1),
        ("right", (0.0, -6.0, 0.0), "turn_radps", -1),
    ],
)
def test_avoid_blocks_each_sensor_direction(
    position: str, force: tuple[float, float, float], axis: str, sign: int
) -> None:
    obs = [SensorObstacle(position, 0.3, 0.0)]  # type: ignore[arg-type]
    _, out = run("avoid_during_movement", force, 2.0, risk=0.5, obstacles=obs)
    assert all(getattr(sp, axis) * sign <= 0.0 for sp in out)
    opposite = (-force[0], -force[1], -force[2])
    _, away = run("avoid_during_movement", opposite, 2.0, risk=0.5, obstacles=obs)
    assert getattr(away[-1], axis) * sign < 0.0


def test_far_obstacle_does_not_block() -> None:
    obs = [SensorObstacle("front", P.risk_distance_m + 0.5, 0.0)]
    _, out = run("avoid_during_movement", (10.0, 0.0, 0.0), 2.0, risk=0.5, obstacles=obs)
    assert out[-1].forward_mps > 0.0
    assert out[-1].blocked == ()


def test_ttc_below_threshold_stops_fully_with_emergency_braking() -> None:
    state, _ = run("move", (20.0, 4.0, 0.0), 3.0)
    assert state.forward_mps > 0.2
    closing = [SensorObstacle("front", 0.5, 1.0)]  # TTC 0.5 s < 1.0 s
    _, out = run(
        "avoid_during_movement",
        (20.0, 4.0, 0.0),
        1.0,
        state=state,
        start_ns=3 * NS,
        risk=0.3,
        obstacles=closing,
    )
    assert out[0].ttc_stop and out[0].emergency
    assert out[0].min_ttc_s == pytest.approx(0.5)
    drop = state.forward_mps - out[0].forward_mps
    assert drop == pytest.approx(P.emergency_decel_mps2 * 0.02)
    assert drop > P.forward_accel_mps2 * 0.02
    assert out[-1].left_mps == 0.0 and out[-1].right_mps == 0.0


def test_ttc_stop_applies_in_move_too_and_not_when_receding() -> None:
    closing = [SensorObstacle("back", 0.3, 0.5)]
    _, out = run("move", (10.0, 0.0, 0.0), 1.0, obstacles=closing)
    assert all(sp.ttc_stop and sp.forward_mps == 0.0 for sp in out)
    receding = [SensorObstacle("back", 0.3, -0.5)]
    _, out = run("move", (10.0, 0.0, 0.0), 1.0, obstacles=receding)
    assert not out[-1].ttc_stop and out[-1].forward_mps > 0.0


def test_avoid_without_obstacle_data_holds_wheels() -> None:
    state = GeneratorState()
    for k in range(50):
        now = k * PERIOD_NS
        est = EstimateView("avoid_during_movement", 0.5, now)
        state, sp = step(state, est, ForceView(10.0, 0.0, 0.0, now), None, now, P)
        assert sp.forward_mps == 0.0


def test_operate_arm_waits_for_reported_deployment() -> None:
    state, out = run("operate_arm", (10.0, 0.0, 10.0), 1.0, outriggers_deployed=False)
    assert all(sp.outrigger == "deploy" for sp in out)
    assert all(sp.arm_mps == 0.0 for sp in out)
    assert out[-1].arm_interlocked
    assert out[-1].lift_mps > 0.0  # the lift is not interlocked
    _, out = run(
        "operate_arm", (10.0, 0.0, 10.0), 2.0, state=state, start_ns=NS, outriggers_deployed=True
    )
    assert out[-1].arm_mps == pytest.approx(P.arm_gain_mps_per_n * 8.0)
    assert not out[-1].arm_interlocked


def test_operate_arm_without_report_waits_for_travel_time() -> None:
    _, out = run("operate_arm", (10.0, 0.0, 0.0), 3.0)
    travel_steps = round(P.outrigger_travel_s * 50)
    assert all(sp.arm_mps == 0.0 for sp in out[:travel_steps])
    assert out[travel_steps + 5].arm_mps > 0.0


def test_operate_arm_keeps_wheels_still_and_maps_fz_to_lift() -> None:
    state, _ = run("move", (20.0, 0.0, 0.0), 2.0)
    _, out = run(
        "operate_arm",
        (-10.0, 4.0, -12.0),
        3.0,
        state=state,
        start_ns=2 * NS,
        outriggers_deployed=True,
    )
    for a, b in itertools.pairwise(out):
        assert abs(b.forward_mps - a.forward_mps) <= P.forward_accel_mps2 * 0.02 + 1e-12
    assert out[-1].left_mps == 0.0 and out[-1].right_mps == 0.0
    assert out[-1].arm_mps == pytest.approx(-P.arm_gain_mps_per_n * 8.0)
    assert out[-1].lift_mps == pytest.approx(-min(P.lift_gain_mps_per_n * 10.0, P.max_lift_mps))


def test_moving_after_arm_waits_for_retraction() -> None:
    state, _ = run("operate_arm", (0.0, 0.0, 0.0), 2.0)
    _, out = run("move", (10.0, 0.0, 0.0), 3.0, state=state, start_ns=2 * NS)
    assert out[0].outrigger == "retract"
    travel_steps = round(P.outrigger_travel_s * 50)
    assert all(sp.forward_mps == 0.0 for sp in out[:travel_steps])
    assert out[0].wheels_interlocked
    assert out[-1].forward_mps > 0.0


def test_avoid_during_arm_operation_allows_only_retraction() -> None:
    _, ext = run(
        "avoid_during_arm_operation", (10.0, 5.0, 10.0), 2.0, risk=0.5, outriggers_deployed=True
    )
    assert all(sp.arm_mps <= 0.0 and sp.lift_mps == 0.0 for sp in ext)
    assert all(sp.left_mps == 0.0 and sp.right_mps == 0.0 for sp in ext)
    assert ext[-1].outrigger == "deploy"
    _, ret = run(
        "avoid_during_arm_operation", (-10.0, 0.0, 0.0), 2.0, risk=0.5, outriggers_deployed=True
    )
    assert ret[-1].arm_mps < 0.0


def test_stop_zeroes_everything_braking_hard_and_holds_outriggers() -> None:
    state, _ = run("operate_arm", (10.0, 0.0, 10.0), 3.0, outriggers_deployed=True)
    _, out = run("stop", (10.0, 0.0, 10.0), 0.5, state=state, start_ns=3 * NS)
    assert out[0].arm_mps == 0.0 and out[0].lift_mps == 0.0
    assert out[0].emergency
    assert all(sp.outrigger == "deploy" for sp in out)


def test_stale_estimate_stops_everything() -> None:
    state, moving = run("move", (20.0, 0.0, 0.0), 2.0)
    assert moving[-1].forward_mps > 0.2
    frozen = 2 * NS - PERIOD_NS
    _, out = run(
        "move", (20.0, 0.0, 0.0), 1.0, state=state, start_ns=2 * NS, estimate_stamp_ns=frozen
    )
    max_age_steps = int(P.estimate_max_age_s * 50)
    assert not out[max_age_steps - 2].estimate_stale
    stale = [sp for sp in out if sp.estimate_stale]
    assert stale and all(sp.behavior == "stop" for sp in stale)
    speeds = [sp.forward_mps for sp in stale]
    assert speeds == sorted(speeds, reverse=True)
    assert speeds[-1] == 0.0
    # Emergency braking from 0.3 m/s at 2 m/s^2 takes 0.15 s, well inside a second.
    assert len([s for s in speeds if s > 0]) <= math.ceil(0.3 / P.emergency_decel_mps2 * 50)


def test_estimate_from_the_future_is_stale_within_tolerance_is_not() -> None:
    """An estimate stamped 10 s ahead would never age out: the generator treats it as stale."""
    _, ahead = run("move", (20.0, 0.0, 0.0), 0.2, estimate_stamp_ns=10 * NS)
    assert all(sp.estimate_stale and sp.forward_mps == 0.0 for sp in ahead)
    skew_ns = round(P.clock_tolerance_s * NS) - 1
    _, near = run("move", (20.0, 0.0, 0.0), 0.2, estimate_stamp_ns=skew_ns)
    assert not any(sp.estimate_stale for sp in near)


def test_no_estimate_at_all_is_stale() -> None:
    _, sp = step(GeneratorState(), None, ForceView(10, 0, 0, 0), clear(0), 0, P)
    assert sp.estimate_stale and sp.left_mps == 0.0 and sp.right_mps == 0.0


def test_stale_force_counts_as_zero() -> None:
    state = GeneratorState()
    force = ForceView(20.0, 0.0, 0.0, 0)
    for k in range(100):
        now = k * PERIOD_NS
        state, sp = step(state, EstimateView("move", -1.0, now), force, clear(now), now, P)
    assert sp.forward_mps == 0.0  # decayed back after the force went stale at 0.2 s


def test_unknown_behavior_raises() -> None:
    with pytest.raises(UnknownBehaviorError):
        step(GeneratorState(), EstimateView("dance", 0.0, 0), None, None, 0, P)


def test_deadline_follows_params() -> None:
    _, out = run("move", (0.0, 0.0, 0.0), 0.1)
    assert out[-1].deadline_ns - out[-1].stamp_ns == round(P.command_deadline_s * NS)


def test_long_gap_between_steps_does_not_jump() -> None:
    state, _ = step(
        GeneratorState(), EstimateView("move", -1, 0), ForceView(20, 0, 0, 0), clear(0), 0, P
    )
    later = 5 * NS
    _, sp = step(
        state, EstimateView("move", -1, later), ForceView(20, 0, 0, later), clear(later), later, P
    )
    assert sp.forward_mps == pytest.approx(P.forward_accel_mps2 * P.max_step_s)


@given(
    behaviors=st.lists(
        st.sampled_from(
            ["move", "avoid_during_movement", "operate_arm", "avoid_during_arm_operation", "stop"]
        ),
        min_size=1,
        max_size=60,
    ),
    fx=st.floats(-200, 200),
    fy=st.floats(-200, 200),
    fz=st.floats(-200, 200),
)
def test_limits_hold_for_any_behavior_sequence(
    behaviors: list[str], fx: float, fy: float, fz: float
) -> None:
    state = GeneratorState()
    prev = state
    for k, b in enumerate(behaviors):
        now = k * PERIOD_NS
        state, sp = step(
            state, EstimateView(b, 0.5, now), ForceView(fx, fy, fz, now), clear(now), now, P
        )
        assert abs(sp.forward_mps) <= P.max_forward_mps + 1e-12
        assert abs(sp.turn_radps) <= P.max_turn_radps + 1e-12
        assert max(abs(sp.left_mps), abs(sp.right_mps)) <= P.max_wheel_speed_mps + 1e-12
        assert abs(sp.arm_mps) <= P.max_arm_mps + 1e-12
        assert abs(sp.lift_mps) <= P.max_lift_mps + 1e-12
        dt = 0.02 if k else 0.0
        assert abs(sp.forward_mps - prev.forward_mps) <= P.emergency_decel_mps2 * dt + 1e-12
        if not sp.emergency:
            assert abs(sp.forward_mps - prev.forward_mps) <= P.forward_accel_mps2 * dt + 1e-12
            assert abs(sp.arm_mps - prev.arm_mps) <= P.arm_accel_mps2 * dt + 1e-12
        if b in ("operate_arm", "avoid_during_arm_operation"):
            assert abs(sp.forward_mps) <= abs(prev.forward_mps)
        prev = state


def test_wheels_wait_while_the_follower_still_reports_outriggers_down() -> None:
    state, _ = run("operate_arm", (0.0, 0.0, 0.0), 2.0, outriggers_deployed=True)
    _, out = run(
        "move", (10.0, 0.0, 0.0), 3.0, state=state, start_ns=2 * NS, outriggers_deployed=True
    )
    assert all(sp.forward_mps == 0.0 and sp.wheels_interlocked for sp in out[1:])
    _, out = run(
        "move", (10.0, 0.0, 0.0), 3.0, state=state, start_ns=2 * NS, outriggers_deployed=False
    )
    assert out[-1].forward_mps > 0.0


def test_keep_out_blocks_motion_toward_a_very_close_obstacle_in_move() -> None:
    close = [SensorObstacle("front", P.keep_out_m - 0.01, 0.0)]
    _, out = run("move", (20.0, 0.0, 0.0), 1.0, obstacles=close)
    assert all(sp.forward_mps == 0.0 for sp in out)
    _, back = run("move", (-20.0, 0.0, 0.0), 1.0, obstacles=close)
    assert back[-1].forward_mps < 0.0
    outside = [SensorObstacle("front", P.keep_out_m + 0.05, 0.0)]
    _, out = run("move", (20.0, 0.0, 0.0), 1.0, obstacles=outside)
    assert out[-1].forward_mps > 0.0
