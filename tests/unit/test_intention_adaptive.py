"""The adaptive method: its switching rules, the live/batch identity, and paper unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.intention.adaptive import AdaptiveFilter, AdaptiveShapeError
from services.intention.behavior_map import (
    BEHAVIORS,
    INTENTION,
    MOVE,
    OPERATE_ARM,
    STOP,
    classify,
)
from services.intention.estimator import (
    BatchEstimator,
    BatchInputs,
    EstimatorInputs,
    LiveEstimator,
)
from services.intention.params import AdaptiveParams, EstimatorParams, load_params

ARM_FORCE = (6.0, 0.0, 12.0)
MOVE_FORCE = (12.0, 0.0, 0.0)
ADAPTIVE = EstimatorParams(method="adaptive")


def live_behaviors(params: EstimatorParams, samples: list[EstimatorInputs]) -> list[str]:
    estimator = LiveEstimator(params)
    return [estimator.step(s, k * 200_000_000).behavior for k, s in enumerate(samples)]


def sample(force: tuple[float, float, float], step_mm: float) -> EstimatorInputs:
    return EstimatorInputs(force[0], force[1], force[2], step_mm)


def arm_then(burst: list[EstimatorInputs], arm_samples: int = 10) -> list[str]:
    samples = [sample(ARM_FORCE, 100.0)] * arm_samples + burst + [sample(ARM_FORCE, 100.0)] * 5
    return live_behaviors(ADAPTIVE, samples)


def test_foot_slip_with_the_arm_grip_is_held_for_burst_samples_minus_one() -> None:
    # 8 samples (1.6 s) with the arm grip held: evidence 8 * 2 < 2 * 9, so arm is kept.
    behaviors = arm_then([sample(ARM_FORCE, 450.0)] * 8)
    assert set(behaviors[1:]) == {"operate_arm"}


def test_foot_slip_longer_than_burst_samples_is_followed() -> None:
    behaviors = arm_then([sample(ARM_FORCE, 450.0)] * 9)
    assert behaviors[10 + 8] == "move"
    assert behaviors[10 + 7] == "operate_arm"


def test_a_changed_grip_is_followed_after_confirm_samples() -> None:
    # A genuine change: legs apart and the forward push instead of the arm pattern.
    behaviors = arm_then([sample(MOVE_FORCE, 450.0)] * 3)
    assert behaviors[10] == "operate_arm"
    assert behaviors[11] == "move"


def test_the_first_driving_sample_is_followed_after_confirm_samples_from_stop() -> None:
    behaviors = live_behaviors(ADAPTIVE, [sample(ARM_FORCE, 100.0)] * 3)
    assert behaviors == ["stop", "operate_arm", "operate_arm"]


def test_risk_is_not_delayed_while_holding_stop() -> None:
    near = EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((0.1, 0.3),))
    adaptive = live_behaviors(ADAPTIVE, [near])
    raw = live_behaviors(EstimatorParams(use_history=False), [near])
    assert adaptive == raw == ["avoid_during_movement"]


def test_risk_is_the_raw_risk() -> None:
    estimator = LiveEstimator(ADAPTIVE)
    for k in range(12):
        distance = 2.0 - 0.15 * k
        result = estimator.step(EstimatorInputs(12.0, 0.0, 0.0, 450.0, ((distance, 0.3),)), k)
        assert result.risk_corrected == result.risk


def test_outputs_classify_to_the_reported_behavior() -> None:
    estimator = LiveEstimator(ADAPTIVE)
    inputs = [sample(ARM_FORCE, 100.0)] * 6 + [sample(ARM_FORCE, 450.0)] * 4
    for k, s in enumerate(inputs):
        r = estimator.step(s, k)
        code = classify(r.movement_corrected, r.arm_corrected, r.risk_corrected)
        assert BEHAVIORS[code] == r.behavior


def test_a_suppressed_burst_is_reported_as_a_misoperation_episode() -> None:
    estimator = LiveEstimator(ADAPTIVE)
    inputs = [sample(ARM_FORCE, 100.0)] * 6 + [sample(ARM_FORCE, 450.0)] * 5
    inputs += [sample(ARM_FORCE, 100.0)] * 2
    episodes = [e for k, s in enumerate(inputs) if (e := estimator.step(s, k).episode)]
    # The first sample (stop held until the arm is confirmed) is one, the slip the other.
    assert [(e.raw_behavior, e.kept_behavior, e.samples) for e in episodes] == [
        ("operate_arm", "stop", 1),
        ("move", "operate_arm", 5),
    ]


def test_a_stale_sample_resets_the_adaptive_state() -> None:
    estimator = LiveEstimator(ADAPTIVE)
    for k in range(5):
        estimator.step(sample(ARM_FORCE, 100.0), k)
    estimator.step(None, 5)
    assert estimator.step(sample(ARM_FORCE, 100.0), 6).behavior == "stop"


def test_raw_class_is_the_map_without_avoidance() -> None:
    assert INTENTION == (MOVE, MOVE, OPERATE_ARM, OPERATE_ARM, STOP)
    assert INTENTION[classify(0.5, -0.5, 0.3)] == MOVE
    assert INTENTION[classify(-0.5, 0.5, 0.0)] == OPERATE_ARM
    assert INTENTION[classify(0.0, -1.0, 1.0)] == STOP  # a zero on M is stop


def test_run_rejects_mismatched_arrays() -> None:
    with pytest.raises(AdaptiveShapeError):
        AdaptiveFilter(AdaptiveParams()).run(
            np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3), np.zeros(3)
        )


def test_config_file_loads_the_paper_method_by_default() -> None:
    params = load_params("config/estimator.yaml")
    assert params.method == "paper"
    assert params.adaptive == AdaptiveParams()


finite = st.floats(-20.0, 20.0, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    split=st.integers(0, 120),
    confirm=st.integers(1, 4),
    burst=st.integers(1, 12),
    ratio=st.floats(0.05, 2.0),
)
def test_live_and_batch_are_identical_on_random_inputs(
    seed: int, split: int, confirm: int, burst: int, ratio: float
) -> None:
    rng = np.random.default_rng(seed)
    n = 120
    # Piecewise-constant regimes with noise, so that switches and bursts both occur.
    regime = np.repeat(rng.integers(0, 3, size=n // 5 + 1), 5)[:n]
    fx = np.where(regime == 0, 12.0, np.where(regime == 1, 6.0, 0.0)) + rng.normal(0, 2, n)
    fz = np.where(regime == 1, 12.0, 0.0) + rng.normal(0, 2, n)
    fy = rng.normal(0, 3, n)
    step = np.where(rng.random(n) < 0.5, 100.0, 450.0) + rng.normal(0, 20, n)
    distance = np.where(rng.random(n) < 0.3, rng.uniform(0.05, 2.0, n), math.inf)
    velocity = rng.uniform(-0.2, 0.5, n)
    adaptive = AdaptiveParams(confirm_samples=confirm, burst_samples=burst, depart_ratio=ratio)
    params = EstimatorParams(method="adaptive", adaptive=adaptive)
    batch = BatchEstimator(params)
    parts = [slice(0, split), slice(split, n)]
    results = [
        batch.run(BatchInputs(fx[s], fy[s], fz[s], step[s], distance[s], velocity[s]))
        for s in parts
    ]
    live = LiveEstimator(params)
    for k in range(n):
        d = None if math.isinf(distance[k]) else float(distance[k])
        inputs = EstimatorInputs(fx[k], fy[k], fz[k], step[k], ((d, float(velocity[k])),))
        r = live.step(inputs, k)
        part, j = (results[0], k) if k < split else (results[1], k - split)
        assert r.movement_corrected == part.movement_corrected[j]
        assert r.arm_corrected == part.arm_corrected[j]
        assert r.risk_corrected == part.risk_corrected[j]
        assert r.behavior == BEHAVIORS[part.behavior[j]]


def test_the_paper_method_is_still_equation_2() -> None:
    # Equation (2) computed independently: d' = d + G/n * (sum of the previous n raw values).
    rng = np.random.default_rng(7)
    n = 400
    inputs = BatchInputs(
        rng.normal(5, 8, n),
        rng.normal(0, 5, n),
        rng.normal(3, 8, n),
        rng.uniform(0, 500, n),
        rng.uniform(0.05, 2.0, n),
        rng.uniform(-0.2, 0.5, n),
    )
    params = EstimatorParams()
    result = BatchEstimator(params).run(inputs)
    window = params.history_length
    padded = np.concatenate((np.zeros(window), result.movement))
    past = np.array([padded[k : k + window].sum() for k in range(n)])
    expected = result.movement + params.gain_movement / window * past
    np.testing.assert_allclose(result.movement_corrected, expected, rtol=0, atol=1e-12)
    adaptive = BatchEstimator(ADAPTIVE).run(inputs)
    assert np.array_equal(adaptive.movement, result.movement)  # same raw indices
    assert not np.array_equal(adaptive.behavior, result.behavior)


# The force cues of the model: what counts as a change is a turn of (fx, |fz|) towards the
# new class's direction, not a departure from the held pattern.


def scaled(force: tuple[float, float, float], factor: float) -> tuple[float, float, float]:
    return (force[0] * factor, force[1] * factor, force[2] * factor)


def test_an_unloading_hand_during_a_foot_slip_is_not_a_change() -> None:
    # The startled hand relaxes to 30 % of the arm grip along its own direction: not a turn.
    behaviors = arm_then([sample(scaled(ARM_FORCE, 0.3), 450.0)] * 8)
    assert set(behaviors[1:]) == {"operate_arm"}


def test_a_harder_pull_along_the_arm_direction_is_not_a_change() -> None:
    behaviors = arm_then([sample(scaled(ARM_FORCE, 1.8), 450.0)] * 8)
    assert set(behaviors[1:]) == {"operate_arm"}


def test_lowering_instead_of_lifting_is_the_same_arm_direction() -> None:
    # The sign of fz (lift or lower) does not matter: |fz| is what tilts out of forward.
    lowering = (ARM_FORCE[0], 0.0, -ARM_FORCE[2])
    behaviors = arm_then([sample(lowering, 450.0)] * 8)
    assert set(behaviors[1:]) == {"operate_arm"}


def test_a_one_sample_jolt_towards_forward_does_not_confirm_a_slip() -> None:
    jolt = sample((ARM_FORCE[0] + 10.0, 0.0, ARM_FORCE[2] - 10.0), 450.0)
    behaviors = arm_then([jolt] + [sample(ARM_FORCE, 450.0)] * 7)
    assert set(behaviors[1:]) == {"operate_arm"}


def test_the_same_turn_held_two_samples_is_followed() -> None:
    turned = sample((ARM_FORCE[0] + 10.0, 0.0, ARM_FORCE[2] - 10.0), 450.0)
    behaviors = arm_then([turned] * 3)
    assert behaviors[10] == "operate_arm"
    assert behaviors[11] == "move"


def test_a_slow_turn_towards_forward_is_followed_before_the_burst_dwell() -> None:
    # The feet switch at once, the hand turns 0.5 N per sample towards the forward push: no
    # single sample turns far enough, the summed turn does, well before 9 samples.
    turning = [
        sample((ARM_FORCE[0] + 0.3 * k, 0.0, ARM_FORCE[2] - 0.4 * k), 450.0) for k in range(1, 9)
    ]
    behaviors = arm_then(turning)
    assert "move" in behaviors
    first_move = behaviors.index("move")
    assert 10 + 1 <= first_move < 10 + 8


def test_noise_estimate_follows_the_sensor_and_scales_the_threshold() -> None:
    rng = np.random.default_rng(3)
    params = AdaptiveParams(depart_ratio=0.1)  # so that the noise term sets the threshold
    quiet, noisy = AdaptiveFilter(params), AdaptiveFilter(params)
    for _ in range(200):
        quiet.step(-0.5, 0.5, -1.0, 6.0 + rng.normal(0, 0.4), 12.0 + rng.normal(0, 0.4))
        noisy.step(-0.5, 0.5, -1.0, 6.0 + rng.normal(0, 2.5), 12.0 + rng.normal(0, 2.5))
    assert 0.25 < quiet.noise_n < 0.6
    assert 1.8 < noisy.noise_n < 3.2
    # A 5 N turn towards forward is evidence with a quiet hand, within the noise of a shaky one.
    quiet_turn, quiet_limit = quiet._toward(MOVE, 10.0, 9.0)
    noisy_turn, noisy_limit = noisy._toward(MOVE, 10.0, 9.0)
    assert quiet_turn > quiet_limit
    assert noisy_turn < noisy_limit


def feet_first_session() -> list[EstimatorInputs]:
    """Arm work; the feet re-step to moving 2.4 s before the hand re-grips; moving; arm."""
    samples = [sample(ARM_FORCE, 100.0)] * 30
    samples += [sample(ARM_FORCE, 450.0)] * 12 + [sample(MOVE_FORCE, 450.0)] * 30
    return samples + [sample(ARM_FORCE, 100.0)] * 6


def test_an_operator_who_re_steps_first_gets_the_paper_decision_on_held_patterns() -> None:
    slip = [sample(ARM_FORCE, 450.0)] * 8 + [sample(ARM_FORCE, 100.0)] * 5
    tail = feet_first_session()[-6:]
    learned = live_behaviors(ADAPTIVE, feet_first_session() + slip)
    paper = live_behaviors(EstimatorParams(), feet_first_session() + slip)
    # Without that history the same slip shortly after a change to arm work is held.
    fresh = live_behaviors(ADAPTIVE, [sample(MOVE_FORCE, 450.0)] * 40 + tail + slip)
    start = len(feet_first_session())
    assert set(fresh[-len(slip) :]) == {"operate_arm"}
    assert "move" in paper[start : start + 8]  # equation (2) follows this slip
    assert learned[start : start + 8] == paper[start : start + 8]


def test_the_paper_class_is_computed_alongside_as_equation_2() -> None:
    rng = np.random.default_rng(11)
    params = EstimatorParams()
    m, a = rng.normal(0.0, 0.5, 200), rng.normal(0.0, 0.5, 200)
    f = AdaptiveFilter(AdaptiveParams(), params.gain_movement, params.gain_arm, 30)
    pm, pa = np.concatenate((np.zeros(30), m)), np.concatenate((np.zeros(30), a))
    for k in range(200):
        expected = classify(
            m[k] + 1.2 / 30 * pm[k : k + 30].sum(), a[k] + 1.5 / 30 * pa[k : k + 30].sum(), -1.0
        )
        assert f._paper(float(m[k]), float(a[k])) == expected
