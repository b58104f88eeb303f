"""Closed loop without a bus: scenario inputs -> motion generator -> protocol bytes ->
simulated firmware and world -> telemetry bytes -> obstacle filter -> generator.

The estimator is left out: the behavior is the scenario segment's intention (what a perfect
estimator would say), or a caller's rule. Everything else is the production core code, in
simulated time at 100 Hz with the generator at 50 Hz.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from services.gateway import obstacle as ob
from services.gateway.protocol import (
    CommandFlags,
    Decoder,
    MotionFrame,
    Outrigger,
    TelemetryFrame,
    encode,
)
from services.motion import generator as gen
from services.scenario import Box, Scenario, Segment, World, inputs_at, load_scenario
from services.sim_follower.simulator import SimParams, Simulator, Truth

MS = 1_000_000
OUTRIGGER = {"retract": Outrigger.RETRACT, "deploy": Outrigger.DEPLOY}


@dataclass
class Trace:
    truths: list[Truth] = field(default_factory=list)
    setpoints: list[gen.MotionSetpoint] = field(default_factory=list)


def run_session(
    scenario: Scenario,
    seconds: float,
    behavior_of: Callable[[str, gen.ObstaclesView | None], str] | None = None,
) -> Trace:
    world = scenario.world or World()
    sim = Simulator(
        world,
        SimParams(),
        np.random.default_rng(1),
        start_ns=0,
        period_s=scenario.duration_s if scenario.loop else None,
    )
    params = gen.MotionParams()
    decoder, tracker, state = Decoder(), ob.ObstacleTracker(), gen.GeneratorState()
    obstacles: gen.ObstaclesView | None = None
    deployed: bool | None = None
    sim.connect(0)
    trace, rx, seq = Trace(), b"", 0
    for k in range(1, round(seconds * 100)):
        now = k * 10 * MS
        for d in decoder.feed(sim.advance(rx, now)):
            if isinstance(d.frame, TelemetryFrame):
                t = d.frame
                tracker, est = ob.update(
                    tracker, t.ranges_mm, t.range_status, t.uptime_ms, ob.ObstacleParams()
                )
                obstacles = gen.ObstaclesView(
                    tuple(
                        gen.SensorObstacle(e.position, e.distance_m, e.approach_velocity_mps)  # type: ignore[arg-type]
                        for e in est
                    ),
                    now,
                )
                deployed = t.outrigger == 2
        rx = b""
        trace.truths.append(sim.truth(now))
        if k % 2:
            continue
        inputs = inputs_at(scenario, now / 1e9)
        behavior = (
            inputs.intention if behavior_of is None else behavior_of(inputs.intention, obstacles)
        )
        fx, fy, fz = inputs.force_n
        state, sp = gen.step(
            state,
            gen.EstimateView(behavior, 0.5, now),
            gen.ForceView(fx, fy, fz, now),
            obstacles,
            now,
            params,
            deployed,
        )
        trace.setpoints.append(sp)
        flags = CommandFlags.EMERGENCY_STOP if sp.estimate_stale or sp.ttc_stop else 0
        rx = encode(
            MotionFrame(
                sp.left_mps * 1000,
                sp.right_mps * 1000,
                sp.lift_mps * 1000,
                sp.arm_mps * 1000,
                OUTRIGGER[sp.outrigger],
                CommandFlags(flags),
            ),
            seq,
        )
        seq = (seq + 1) % 65536
    return trace


def at(trace: Trace, t_s: float) -> Truth:
    return trace.truths[round(t_s * 100) - 1]


@functools.cache
def default_session() -> Trace:
    """One run of the default session, a little past its first loop (shared by two tests)."""
    return run_session(load_scenario("config/scenarios/sim_default.yaml"), 25.5)


def test_default_session_moves_turns_and_operates_the_arm_without_collisions() -> None:
    trace = default_session()
    assert at(trace, 3.0).robot.pose.x_m == pytest.approx(0.0, abs=1e-9)  # standing
    end_move = at(trace, 11.0).robot
    assert end_move.pose.x_m > 1.2 and abs(end_move.pose.y_m) < 0.01
    end_turn = at(trace, 14.0).robot
    assert end_turn.pose.heading_rad > 1.0  # turned left
    arm = at(trace, 22.0).robot
    assert arm.outrigger == "deployed"
    assert arm.arm_m > 0.03 and arm.lift_m > 0.1
    assert arm.left_mps == 0.0 and arm.right_mps == 0.0
    assert at(trace, 24.9).collision_count == 0
    # The walking person came into the front sensor's cone during the move.
    seen = [
        t
        for t in trace.truths
        if 7.0 <= t.world_t_s <= 9.0 and t.readings and t.readings[0].true_distance_m is not None
    ]
    assert seen


def test_session_loops_back_to_the_start() -> None:
    trace = default_session()
    assert trace.truths[-1].period_index == 1
    assert trace.truths[-1].robot.pose.x_m == pytest.approx(0.0, abs=1e-3)


def head_on(box_x_m: float) -> Scenario:
    return Scenario(
        name="head_on",
        segments=(
            Segment(
                label="move",
                duration_s=20.0,
                intention="move",
                force_n=(20.0, 0.0, 0.0),
                step_length_mm=450.0,
            ),
        ),
        world=World(boxes=(Box(x_m=box_x_m, y_m=0.0, width_m=0.2, depth_m=1.0),)),
    )


def test_ttc_stop_halts_a_head_on_approach_and_keep_out_holds() -> None:
    trace = run_session(head_on(2.5), 12.0)

    def gap_m(t: Truth) -> float:
        return 2.4 - (t.robot.pose.x_m + 0.125)

    # Noisy readings at the 2 m range edge can give short TTC stops far out (the slope of
    # two samples); the stop that matters is the one on the final approach.
    near = next(
        i
        for i, sp in enumerate(trace.setpoints)
        if sp.ttc_stop and gap_m(trace.truths[2 * i + 1]) < 1.0
    )
    truth = trace.truths[2 * near + 2]  # the command reaches the firmware one tick later
    assert truth.robot.left_mps == 0.0  # hard stop via the EMERGENCY_STOP flag
    assert 0.1 < gap_m(truth) < 0.6
    final = trace.truths[-1]
    assert final.collision_count == 0
    assert gap_m(final) > gen.MotionParams().keep_out_m - 0.03  # sensor noise margin
    assert final.robot.left_mps == pytest.approx(0.0, abs=1e-9)


def test_avoid_behavior_keeps_the_follower_off_the_box() -> None:
    def estimator(intention: str, obstacles: gen.ObstaclesView | None) -> str:
        near = obstacles is not None and any(
            s.distance_m is not None and s.distance_m < 1.0 for s in obstacles.sensors
        )
        return "avoid_during_movement" if near else intention

    trace = run_session(head_on(2.5), 11.0, estimator)
    final = trace.truths[-1]
    assert final.collision_count == 0
    gap_m = 2.4 - (final.robot.pose.x_m + 0.125)
    assert 0.2 < gap_m < 0.7  # held near the 0.6 m blocking distance
    assert final.robot.left_mps == pytest.approx(0.0, abs=1e-9)
