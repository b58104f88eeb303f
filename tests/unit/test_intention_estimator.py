"""Estimator: equation (2), the behavior map, stale handling, episodes, scalar == batch."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from services.intention.behavior_map import BEHAVIORS, classify
from services.intention.estimator import (
    BatchEstimator,
    BatchInputs,
    EpisodeTracker,
    EstimatorInputs,
    LiveEstimator,
)
from services.intention.history import History, HistoryLengthError
from services.intention.kind import MANY, ONE
from services.intention.params import EstimatorParams

ARM_WORK = EstimatorInputs(0.0, 0.0, 12.0, 100.0, ((None, 0.0),))  # M = -1, A = 1, R = -1
MOVING = EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((None, 0.0),))  # M = 1, A = -1, R = -1


@pytest.mark.parametrize(
    ("m", "a", "r", "expected"),
    [
        (0.5, -0.5, -0.1, "move"),
        (0.5, -0.5, 0.0, "avoid_during_movement"),
        (-0.5, 0.5, -0.1, "operate_arm"),
        (-0.5, 0.5, 0.3, "avoid_during_arm_operation"),
        (0.5, 0.5, -1.0, "stop"),
        (-0.5, -0.5, -1.0, "stop"),
        (0.0, -0.5, -1.0, "stop"),  # a zero on M is stop
        (-0.5, 0.0, -1.0, "stop"),  # a zero on A is stop
    ],
)
def test_behavior_map_table2(m: float, a: float, r: float, expected: str) -> None:
    assert BEHAVIORS[classify(m, a, r)] == expected
    codes = classify(np.array([m, m]), np.array([a, a]), np.array([r, r]))
    assert codes.dtype == np.uint8
    assert BEHAVIORS[int(codes[0])] == expected


def test_equation2_starts_from_zeros_and_averages_previous_n() -> None:
    h = History(length=3, gain=1.5, kind=ONE)
    assert h.correct(1.0) == 1.0  # past values count as 0
    assert h.correct(0.0) == pytest.approx(0.5)  # 0 + 1.5/3 * (1)
    assert h.correct(0.0) == pytest.approx(0.5)  # window 0, 1, 0
    assert h.correct(-1.0) == pytest.approx(-1.0 + 0.5)  # window 1, 0, 0
    assert h.correct(0.0) == pytest.approx(0.5 * -1.0)  # window 0, 0, -1: the 1 dropped out
    h.reset()
    assert h.correct(0.25) == 0.25


def test_history_chunks_match_single_samples() -> None:
    values = np.random.default_rng(0).uniform(-1, 1, 200)
    scalar = History(30, 1.2, ONE)
    expected = [scalar.correct(float(v)) for v in values]
    batch = History(30, 1.2, MANY)
    got = np.concatenate(
        [batch.correct(values[a:b]) for a, b in ((0, 7), (7, 7), (7, 150), (150, 200))]
    )
    assert got.tolist() == expected
    assert batch.window().tolist() == scalar.window().tolist()


def test_history_length_must_be_positive() -> None:
    with pytest.raises(HistoryLengthError):
        History(0, 1.0, ONE)


def test_history_keeps_arm_operation_through_a_short_slip() -> None:
    est = LiveEstimator(EstimatorParams())
    for k in range(30):
        assert est.step(ARM_WORK, k).behavior == "operate_arm"
    slip = EstimatorInputs(6.0, 0.0, 12.0, 450.0, ((None, 0.0),))
    results = [est.step(slip, 30 + k) for k in range(5)]
    assert all(r.raw_behavior == "move" for r in results)
    assert all(r.behavior == "operate_arm" for r in results)
    closed = est.step(ARM_WORK, 35).episode
    assert closed is not None
    assert (closed.start_ns, closed.end_ns, closed.samples) == (30, 35, 5)
    assert (closed.raw_behavior, closed.kept_behavior) == ("move", "operate_arm")


def test_no_history_means_corrected_equals_raw() -> None:
    est = LiveEstimator(EstimatorParams(use_history=False))
    for k in range(40):
        r = est.step(MOVING if k % 7 else ARM_WORK, k)
        assert (r.movement_corrected, r.arm_corrected, r.risk_corrected) == (
            r.movement,
            r.arm,
            r.risk,
        )
        assert r.behavior == r.raw_behavior


def test_stale_inputs_stop_and_restart_history() -> None:
    est = LiveEstimator(EstimatorParams())
    for k in range(30):
        est.step(MOVING, k)
    stale = est.step(None, 30)
    assert stale.stale and stale.behavior == "stop" and stale.raw_behavior == "stop"
    assert math.isnan(stale.movement)
    after = est.step(ARM_WORK, 31)  # history restarted from zeros: no memory of moving
    assert after.movement_corrected == after.movement
    assert after.behavior == "operate_arm"
    nan_input = EstimatorInputs(math.nan, 0.0, 0.0, 100.0, ())
    assert est.step(nan_input, 32).stale


def test_risk_is_the_most_dangerous_sensor() -> None:
    est = LiveEstimator(EstimatorParams(use_history=False))
    far = est.step(EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((None, 0.0), (2.0, 0.0))), 0)
    near = est.step(EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((None, 0.0), (0.05, 0.0))), 1)
    assert far.risk == -1.0
    assert near.risk == 0.5
    assert near.behavior == "avoid_during_movement"


def test_conservative_risk_never_below_raw() -> None:
    rng = np.random.default_rng(5)
    est = LiveEstimator(EstimatorParams(risk_history="conservative"))
    for k in range(300):
        d = None if k % 11 == 0 else float(rng.uniform(0, 1.5))
        r = est.step(EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((d, float(rng.uniform(0, 0.5))),)), k)
        assert r.risk_corrected >= r.risk


def random_batch(rng: np.random.Generator, count: int, sensors: int) -> BatchInputs:
    shape = (count,) if sensors == 1 else (count, sensors)
    distance = rng.uniform(-0.1, 1.6, shape)
    distance[rng.random(shape) < 0.1] = np.inf
    force = rng.normal(0.0, 9.0, (3, count))
    force[:, rng.random(count) < 0.2] = 0.0  # exact ZO peaks give exact zeros on the map
    return BatchInputs(
        fx_n=force[0],
        fy_n=force[1],
        fz_n=force[2],
        step_length_mm=rng.choice([0.0, 100.0, 150.0, 250.0, 350.0, 500.0], count)
        + rng.normal(0, 30, count) * (rng.random(count) < 0.5),
        distance_m=distance,
        velocity_mps=rng.uniform(-0.2, 0.6, shape),
    )


def scalar_inputs(batch: BatchInputs, k: int) -> EstimatorInputs:
    d = np.atleast_1d(batch.distance_m[k])
    v = np.atleast_1d(batch.velocity_mps[k])
    obstacles = tuple(
        (None if math.isinf(x) else float(x), float(y)) for x, y in zip(d, v, strict=True)
    )
    return EstimatorInputs(
        float(batch.fx_n[k]),
        float(batch.fy_n[k]),
        float(batch.fz_n[k]),
        float(batch.step_length_mm[k]),
        obstacles,
    )


def slice_batch(b: BatchInputs, a: int, z: int) -> BatchInputs:
    return BatchInputs(
        b.fx_n[a:z],
        b.fy_n[a:z],
        b.fz_n[a:z],
        b.step_length_mm[a:z],
        b.distance_m[a:z],
        b.velocity_mps[a:z],
    )


@pytest.mark.parametrize(
    ("params", "sensors"),
    [
        (EstimatorParams(), 1),
        (EstimatorParams(risk_history="conservative"), 1),
        (EstimatorParams(use_history=False), 1),
        (EstimatorParams(history_length=5, gain_movement=2.0, gain_arm=0.7, gain_risk=1.3), 3),
        (EstimatorParams(risk_history="conservative", history_length=1), 2),
    ],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_batch_path_is_bit_identical_to_live_path(
    params: EstimatorParams, sensors: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    batch = random_batch(rng, 400, sensors)
    live = LiveEstimator(params)
    expected = [live.step(scalar_inputs(batch, k), k) for k in range(400)]
    engine = BatchEstimator(params)
    cuts = [0, 1, 37, 37, 250, 400]
    parts = [engine.run(slice_batch(batch, a, z)) for a, z in itertools.pairwise(cuts)]
    for field in (
        "movement",
        "arm",
        "risk",
        "movement_corrected",
        "arm_corrected",
        "risk_corrected",
    ):
        got = np.concatenate([getattr(p, field) for p in parts]).tolist()
        assert got == [getattr(e, field) for e in expected], field
    behaviors = [BEHAVIORS[c] for p in parts for c in p.behavior.tolist()]
    raw = [BEHAVIORS[c] for p in parts for c in p.raw_behavior.tolist()]
    assert behaviors == [e.behavior for e in expected]
    assert raw == [e.raw_behavior for e in expected]


def test_batch_episodes_match_live_episodes() -> None:
    rng = np.random.default_rng(9)
    batch = random_batch(rng, 300, 1)
    live = LiveEstimator(EstimatorParams())
    live_eps = [e for k in range(300) if (e := live.step(scalar_inputs(batch, k), k * 10).episode)]
    result = BatchEstimator(EstimatorParams()).run(batch)
    tracker = EpisodeTracker()
    stamps = np.arange(300, dtype=np.int64) * 10
    batch_eps = tracker.update_batch(stamps[:120], result.raw_behavior[:120], result.behavior[:120])
    batch_eps += tracker.update_batch(
        stamps[120:], result.raw_behavior[120:], result.behavior[120:]
    )
    assert live_eps, "random inputs with history should disagree somewhere"
    assert batch_eps == live_eps
