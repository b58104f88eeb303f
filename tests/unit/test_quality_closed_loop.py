"""Campaign sessions through the simulated follower (services/quality/closed_loop.py).

Hand-built sessions (no noise, short) so each test can say exactly what must happen; one
campaign session checks the loop is deterministic and its figures are consistent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchInputs
from services.intention.params import EstimatorParams
from services.motion.generator import MotionParams
from services.quality import cli
from services.quality.campaign import Burst, Change, ObstacleKind, ObstacleRun, Session
from services.quality.closed_loop import (
    ClosedLoopConfig,
    LoopConfigError,
    ObstacleOutcome,
    Trace,
    arc_pose,
    run_session,
    score_session_sim,
)
from services.quality.report import method_params
from services.sim_follower.world import Pose2D

PERIOD_S = 0.2
BASE = EstimatorParams()
# The generator's guards off as well as avoid: nothing but the estimator between the
# operator's push and the box (a 1 µs TTC never fires; no keep-out distance).
UNGUARDED = ClosedLoopConfig(avoid=False, motion=MotionParams(keep_out_m=0.0, ttc_stop_s=1e-6))


def samples(seconds: float) -> int:
    return round(seconds / PERIOD_S)


def arm_work_with_slip(slip_s: float) -> Session:
    """2 s standing, then arm work (fx = fz = 8 N, legs together) with a foot slip at 9 s."""
    n, start = samples(16.0), samples(2.0)
    first = samples(9.0)
    last = first + samples(slip_s)
    working = np.arange(n) >= start
    fx = np.where(working, 8.0, 0.0)
    step = np.full(n, 90.0)
    step[first:last] = 430.0  # the feet slide apart: the step length says "move"
    intention = np.where(working, OPERATE_ARM, STOP).astype(np.uint8)
    inputs = BatchInputs(fx, np.zeros(n), fx.copy(), step, np.full(n, np.inf), np.zeros(n))
    burst = Burst(first, last, "foot_slip", OPERATE_ARM, (first - start) * PERIOD_S)
    return Session(1, PERIOD_S, inputs, intention, (burst,), (Change(start, n, MOVE, STOP),), ())


def drive_at(kind: ObstacleKind, distance_m: float, speed_mps: float, fy_n: float) -> Session:
    """1 s standing, then moving (fx 14 N, legs apart) with an obstacle from 3 s on."""
    n, start, seen = samples(20.0), samples(1.0), samples(3.0)
    moving = np.arange(n) >= start
    distance = np.full(n, np.inf)
    distance[seen:] = distance_m
    velocity = np.zeros(n)
    velocity[seen:] = speed_mps
    inputs = BatchInputs(
        np.where(moving, 14.0, 0.0),
        np.where(moving, fy_n, 0.0),
        np.zeros(n),
        np.where(moving, 430.0, 90.0),
        distance,
        velocity,
    )
    intention = np.where(moving, MOVE, STOP).astype(np.uint8)
    run = ObstacleRun(seen, n, kind)
    return Session(2, PERIOD_S, inputs, intention, (), (Change(start, n, MOVE, STOP),), (run,))


def run(session: Session, method: str, config: ClosedLoopConfig | None = None) -> Trace:
    return run_session(session, method_params(method, BASE), config or ClosedLoopConfig())


def obstacle(session: Session, method: str, config: ClosedLoopConfig) -> ObstacleOutcome:
    return score_session_sim(session, run(session, method, config), config).obstacles[0]


def test_a_short_foot_slip_raises_the_outriggers_only_without_history() -> None:
    session = arm_work_with_slip(1.0)
    effects = {}
    for method in ("no_history", "paper", "adaptive"):
        trace = run(session, method)
        effects[method] = score_session_sim(session, trace, ClosedLoopConfig()).bursts[0]
        # The wheels wait 1.5 s for the outriggers: a 1 s slip never turns them.
        assert np.all(trace.left_mps == 0.0) and np.all(trace.right_mps == 0.0)
    assert effects["no_history"].outriggers and effects["no_history"].reached
    assert not effects["paper"].reached
    assert not effects["adaptive"].reached


def test_a_long_foot_slip_turns_the_wheels_without_history_not_with_adaptive() -> None:
    session = arm_work_with_slip(1.6)
    slip = slice(samples(9.0) * 10, samples(11.6) * 10)  # world steps at 50 Hz
    loose = run(session, "no_history")
    kept = run(session, "adaptive")
    assert np.abs(loose.left_mps[slip]).max() > 0.0
    travel_m = float(np.abs(loose.left_mps).sum()) * loose.step_s
    assert travel_m > 0.001
    assert score_session_sim(session, loose, ClosedLoopConfig()).bursts[0].started_axes
    assert np.all(kept.left_mps == 0.0)
    assert not score_session_sim(session, kept, ClosedLoopConfig()).bursts[0].reached


def test_driving_into_a_box_collides_only_with_avoid_and_the_guards_disabled() -> None:
    session = drive_at("fixed", 1.5, 0.0, 0.0)
    guarded = obstacle(session, "no_history", ClosedLoopConfig())
    no_avoid = obstacle(session, "no_history", ClosedLoopConfig(avoid=False))
    bare = obstacle(session, "no_history", UNGUARDED)
    assert guarded.collisions == 0 and guarded.min_clearance_m is not None
    assert no_avoid.collisions == 0 and no_avoid.min_clearance_m is not None
    # Avoid stops the follower further out than the generator's keep-out alone.
    assert guarded.min_clearance_m > no_avoid.min_clearance_m > 0.10
    assert bare.collisions >= 1 and bare.min_clearance_m == 0.0
    assert not bare.near_miss
    assert not bare.off_axis  # head on: the front sensor read the face until the contact


def test_the_person_stops_short_and_only_the_unguarded_follower_reaches_it() -> None:
    session = drive_at("moving", 2.0, 0.5, 0.0)
    guarded = obstacle(session, "adaptive", ClosedLoopConfig())
    bare = obstacle(session, "adaptive", UNGUARDED)
    assert guarded.collisions == 0
    assert guarded.min_clearance_m is not None and guarded.min_clearance_m > 0.10
    assert bare.collisions >= 1


def test_near_miss_is_close_without_contact() -> None:
    assert ObstacleOutcome("fixed", 0, 0.05, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 1, 0.0, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 0, 0.12, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 0, None, 0.10).near_miss


def test_the_box_is_placed_on_the_arc_the_follower_drives() -> None:
    start = Pose2D(0.0, 0.0, 0.0)
    quarter = arc_pose(start, 1.0, math.pi / 2)  # radius 1 m, a quarter turn to the left
    assert (quarter.x_m, quarter.y_m, quarter.heading_rad) == pytest.approx(
        (1.0, 1.0, math.pi / 2)
    )
    assert arc_pose(start, 0.0, 2.0).x_m == pytest.approx(2.0)
    # A left-turning push: the box sits off the straight line, and the follower meets it.
    session = drive_at("fixed", 1.5, 0.0, 4.0)
    trace = run(session, "no_history", UNGUARDED)
    assert trace.y_m.max() > 0.3  # it turned left
    assert score_session_sim(session, trace, UNGUARDED).obstacles[0].collisions >= 1


def test_a_front_blocked_follower_still_turning_sweeps_its_corner_into_the_box() -> None:
    # Measured behavior of the generator, not a wish: a front block leaves turning allowed,
    # so with a box off the centre line the front corner meets it while the front sensor
    # (front middle) still reads more than the clearance plus 0.10 m.
    session = drive_at("fixed", 1.5, 0.0, 4.0)
    hit = obstacle(session, "no_history", ClosedLoopConfig())
    assert hit.collisions >= 1 and hit.off_axis
    assert hit.sensed_m is not None and hit.sensed_m > 0.10


def test_a_world_rate_that_does_not_divide_the_sample_period_is_refused() -> None:
    with pytest.raises(LoopConfigError):
        run(arm_work_with_slip(0.2), "paper", ClosedLoopConfig(world_hz=33.0))


def test_the_loop_is_deterministic() -> None:
    session = drive_at("moving", 2.0, 0.5, 2.5)
    first, again = run(session, "paper"), run(session, "paper")
    assert first.behavior == again.behavior
    assert np.array_equal(first.x_m, again.x_m) and np.array_equal(first.y_m, again.y_m)
    assert np.array_equal(first.clearance_m, again.clearance_m, equal_nan=True)


def test_campaign_sim_adds_the_table_and_leaves_the_default_output_alone(
    capsys: pytest.CaptureFixture[str],
) -> None:
    base = ["campaign", "--seeds", "1003", "--methods", "paper"]
    assert cli.main(base) == 0
    plain = capsys.readouterr().out
    assert "near misses" not in plain
    assert cli.main([*base, "--sim"]) == 0
    with_sim = capsys.readouterr().out
    assert with_sim.startswith(plain)
    table = with_sim[len(plain) :].splitlines()
    assert "near misses" in table[0]
    assert [row.split("|")[1].strip() for row in table[2:]] == ["no_history", "paper"]
