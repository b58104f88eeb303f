"""Obstacle filter: validity rules, slope sign and accuracy, resets, wrap-around."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.gateway import obstacle as ob

P = ob.ObstacleParams()
OK = (0, 0, 0, 0)


def run(
    ranges: list[tuple[int, int, int, int]],
    period_ms: int = 20,
    start_ms: int = 0,
    statuses: tuple[int, int, int, int] = OK,
):
    tracker = ob.ObstacleTracker()
    out: tuple[ob.SensorEstimate, ...] = ()
    for i, r in enumerate(ranges):
        uptime = (start_ms + i * period_ms) % ob.UPTIME_MODULUS_MS
        tracker, out = ob.update(tracker, r, statuses, uptime, P)
    return tracker, out


def test_positions_are_named_in_protocol_order() -> None:
    _, out = run([(500, 600, 700, 800)])
    assert [e.position for e in out] == ["front", "back", "left", "right"]
    assert [e.distance_m for e in out] == [0.5, 0.6, 0.7, 0.8]


def test_first_sample_has_zero_velocity() -> None:
    _, out = run([(500, 500, 500, 500)])
    assert all(e.approach_velocity_mps == 0.0 for e in out)


@pytest.mark.parametrize(
    ("range_mm", "status"), [(8190, 0), (8191, 0), (65535, 0), (300, 2), (3, 4), (300, 255)]
)
def test_out_of_range_or_bad_status_is_no_obstacle(range_mm: int, status: int) -> None:
    tracker = ob.ObstacleTracker()
    tracker, _ = ob.update(tracker, (1000,) * 4, OK, 0, P)
    tracker, out = ob.update(tracker, (range_mm, 1000, 1000, 1000), (status, 0, 0, 0), 20, P)
    assert out[0].distance_m is None
    assert out[0].approach_velocity_mps == 0.0
    assert tracker.history[0] == ()
    assert out[1].distance_m == 1.0


def test_closing_is_positive_and_receding_negative() -> None:
    # front closes at 0.5 m/s, back recedes at 0.3 m/s, 50 Hz telemetry
    frames = [(1000 - 10 * i, 500 + 6 * i, 800, 800) for i in range(20)]
    _, out = run(frames)
    assert out[0].approach_velocity_mps == pytest.approx(0.5, abs=1e-9)
    assert out[1].approach_velocity_mps == pytest.approx(-0.3, abs=1e-9)
    assert out[2].approach_velocity_mps == pytest.approx(0.0, abs=1e-12)


def rms(xs: list[float]) -> float:
    return float((sum(x * x for x in xs) / len(xs)) ** 0.5)


def test_noise_is_reduced_relative_to_two_point_derivative() -> None:
    rng = random.Random(7)
    sigma_mm = 40.0
    true_v = 0.4
    errors_ls, errors_raw = [], []
    tracker = ob.ObstacleTracker()
    prev = None
    for i in range(400):
        t_ms = i * 33
        d_mm = int(1500 - true_v * t_ms + rng.gauss(0, sigma_mm))
        tracker, out = ob.update(tracker, (d_mm, 8190, 8190, 8190), OK, t_ms, P)
        if i > 20:
            errors_ls.append(out[0].approach_velocity_mps - true_v)
            errors_raw.append(-(d_mm - prev) / 33.0 - true_v)  # type: ignore[operator]
        prev = d_mm
    assert rms(errors_ls) < rms(errors_raw) / 4


def test_out_of_range_resets_so_new_target_has_no_inherited_slope() -> None:
    tracker = ob.ObstacleTracker()
    for i in range(10):
        tracker, _ = ob.update(tracker, (1500 - 20 * i, 0, 0, 0), OK, i * 20, P)
    tracker, out = ob.update(tracker, (8190, 0, 0, 0), OK, 200, P)
    assert out[0].distance_m is None
    tracker, out = ob.update(tracker, (400, 0, 0, 0), OK, 220, P)
    assert out[0].distance_m == 0.4
    assert out[0].approach_velocity_mps == 0.0


def test_window_forgets_old_samples() -> None:
    # stationary for 1 s, then closing at 1 m/s: after one window only the new motion counts
    frames = [(1000, 0, 0, 0)] * 50 + [(1000 - 20 * i, 0, 0, 0) for i in range(1, 16)]
    _, out = run(frames)
    assert out[0].approach_velocity_mps == pytest.approx(1.0, abs=1e-9)


def test_gap_or_reboot_restarts_history() -> None:
    tracker = ob.ObstacleTracker()
    tracker, _ = ob.update(tracker, (1000, 0, 0, 0), OK, 1000, P)
    tracker, out = ob.update(tracker, (900, 0, 0, 0), OK, 1020, P)
    assert out[0].approach_velocity_mps == pytest.approx(5.0)
    tracker, out = ob.update(tracker, (800, 0, 0, 0), OK, 2000, P)  # 0.98 s gap
    assert out[0].approach_velocity_mps == 0.0
    tracker, out = ob.update(tracker, (700, 0, 0, 0), OK, 5, P)  # uptime went back: reboot
    assert out[0].approach_velocity_mps == 0.0
    assert out[0].distance_m == 0.7


def test_uptime_wrap_is_continuous() -> None:
    frames = [(1000 - 10 * i, 0, 0, 0) for i in range(10)]
    _, out = run(frames, start_ms=ob.UPTIME_MODULUS_MS - 100)
    assert out[0].approach_velocity_mps == pytest.approx(0.5, abs=1e-9)


def test_repeated_instant_replaces_sample() -> None:
    tracker = ob.ObstacleTracker()
    tracker, _ = ob.update(tracker, (1000, 0, 0, 0), OK, 0, P)
    tracker, _ = ob.update(tracker, (990, 0, 0, 0), OK, 20, P)
    tracker, out = ob.update(tracker, (980, 0, 0, 0), OK, 20, P)
    assert len(tracker.history[0]) == 2
    assert out[0].approach_velocity_mps == pytest.approx(1.0)


def test_wrong_shape_raises() -> None:
    with pytest.raises(ob.ReadingShapeError):
        ob.update(ob.ObstacleTracker(), (1, 2, 3), (0, 0, 0), 0, P)


@settings(deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 65535), st.integers(0, 255)), min_size=1, max_size=60),
    st.integers(1, 200),
)
def test_never_a_distance_for_invalid_and_history_bounded(
    readings: list[tuple[int, int]], period_ms: int
) -> None:
    tracker = ob.ObstacleTracker()
    for i, (r, s) in enumerate(readings):
        tracker, out = ob.update(tracker, (r, r, r, r), (s, s, s, s), i * period_ms, P)
        for e in out:
            assert (e.distance_m is None) == (not ob.is_valid_range(r, s))
            assert e.distance_m is None or e.distance_m < 8.19
        assert all(len(h) <= P.max_samples for h in tracker.history)


def test_no_velocity_until_the_window_holds_min_samples() -> None:
    params = ob.ObstacleParams(window_s=1.0, min_samples=4)
    tracker = ob.ObstacleTracker()
    velocities = []
    for i, mm in enumerate((1000, 990, 980, 970, 960)):  # closing at 0.5 m/s (20 ms apart)
        tracker, out = ob.update(tracker, (mm, mm, mm, mm), OK, i * 20, params)
        velocities.append(out[0].approach_velocity_mps)
    assert velocities[:3] == [0.0, 0.0, 0.0]
    assert velocities[3] == pytest.approx(0.5) and velocities[4] == pytest.approx(0.5)
