"""The live intention service on loopback zenoh: estimates, staleness, bad input."""

from __future__ import annotations

import time
from typing import Any

import pytest

from schemas.messages import ForceSample, ObstacleReading, ObstacleState, StepLength
from schemas.topics import ESTIMATE, FORCE, MISOPERATION, OBSTACLE, STEP_LENGTH
from services.common.bus import Bus
from services.intention.params import EstimatorParams
from services.intention.service import IntentionSettings, serve
from tests.helpers import running, wait_for


class Operator:
    """Publishes the three inputs the estimator needs, as the leader and gateway would."""

    def __init__(self, bus: Bus) -> None:
        self.force, self.step, self.obstacle = (
            bus.publisher(t) for t in (FORCE, STEP_LENGTH, OBSTACLE)
        )

    def send(
        self, fx: float, fz: float, step_mm: float | None, distance_m: float | None = None
    ) -> None:
        self.force.put(
            ForceSample(
                header=self.force.header(),
                fx_n=fx,
                fy_n=0.0,
                fz_n=fz,
                mx_nm=0.0,
                my_nm=0.0,
                mz_nm=0.0,
                valid=True,
            )
        )
        self.step.put(
            StepLength(
                header=self.step.header(),
                step_length_mm=step_mm,
                markers_found=2 if step_mm is not None else 1,
                valid=step_mm is not None,
            )
        )
        reading = ObstacleReading(
            position="front", distance_m=distance_m, approach_velocity_mps=0.0
        )
        self.obstacle.put(ObstacleState(header=self.obstacle.header(), sensors=(reading,)))


def _settings(robot_id, zenoh_settings, **kw) -> IntentionSettings:
    return IntentionSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        rate_hz=50.0,
        max_input_age_s=0.3,
        estimator=EstimatorParams(**kw),
    )


def _drain_until(inbox, predicate, timeout_s=5.0):
    seen: list[Any] = []
    wait_for(
        lambda: seen.extend(r.msg for r in inbox.poll()) or any(map(predicate, seen)), timeout_s
    )
    return seen


def test_estimates_follow_inputs_and_stale_inputs_stop(make_bus, robot_id, zenoh_settings):
    watcher, operator_bus = make_bus("watcher"), make_bus("operator")
    estimates = watcher.subscribe(ESTIMATE)
    op = Operator(operator_bus)
    settings = _settings(robot_id, zenoh_settings, use_history=False)
    with running(serve, settings, make_bus("intention")):
        # Nothing yet: stale stops, naming the missing input.
        first = _drain_until(estimates, lambda m: m.stale)
        assert all(m.behavior == "stop" for m in first if m.stale)
        assert any("none received" in m.stale_reason for m in first)
        # Big steps and a forward push: move.
        seen = _drain_until(estimates, lambda m: op.send(8.0, 0.0, 450.0) or m.behavior == "move")
        moving = [m for m in seen if m.behavior == "move"][-1]
        assert moving.movement > 0 and moving.arm < 0 and not moving.stale
        assert moving.oldest_input_age_s is not None and moving.oldest_input_age_s < 0.3
        # Small steps and a push on the grip: operate arm.
        _drain_until(estimates, lambda m: op.send(8.0, 8.0, 80.0) or m.behavior == "operate_arm")
        # Markers lost: invalid step length, so stop, flagged stale.
        lost = _drain_until(
            estimates,
            lambda m: op.send(8.0, 8.0, None) or (m.stale and "markers" in m.stale_reason),
        )
        assert lost[-1].behavior == "stop" and lost[-1].movement is None
        # Inputs stop arriving: stale within the age limit.
        _drain_until(estimates, lambda m: m.stale and "old" in m.stale_reason, timeout_s=3.0)


def test_history_holds_behavior_through_a_slip_and_reports_the_episode(
    make_bus, robot_id, zenoh_settings
):
    watcher, operator_bus = make_bus("watcher"), make_bus("operator")
    estimates, episodes = watcher.subscribe(ESTIMATE), watcher.subscribe(MISOPERATION)
    op = Operator(operator_bus)
    settings = _settings(robot_id, zenoh_settings, history_length=10)
    with running(serve, settings, make_bus("intention")):
        seen = _drain_until(
            estimates, lambda m: op.send(8.0, 8.0, 80.0) or m.behavior == "operate_arm"
        )
        end = time.monotonic() + 0.6  # fill the 10-sample window (0.2 s at 50 Hz) with arm work
        while time.monotonic() < end:
            op.send(8.0, 8.0, 80.0)
            time.sleep(0.01)
        estimates.poll()
        slip = _drain_until(
            estimates, lambda m: op.send(8.0, 0.0, 450.0) or m.raw_behavior == "move"
        )
        assert slip[-1].behavior != "move", "a short slip must not make the robot move"
        _drain_until(
            estimates, lambda m: op.send(8.0, 8.0, 80.0) or m.raw_behavior == "operate_arm"
        )
        found = _drain_until(episodes, lambda m: m.raw_behavior == "move")
        assert found[-1].kept_behavior == "operate_arm" and found[-1].duration_s > 0
        del seen


@pytest.mark.parametrize("topic", [FORCE, STEP_LENGTH, OBSTACLE], ids=lambda t: t.suffix)
def test_malformed_inputs_are_counted_and_dropped(make_bus, robot_id, zenoh_settings, topic):
    watcher, operator_bus = make_bus("watcher"), make_bus("operator")
    estimates = watcher.subscribe(ESTIMATE)
    op = Operator(operator_bus)
    service_bus = make_bus("intention")
    settings = _settings(robot_id, zenoh_settings, use_history=False)
    with running(serve, settings, service_bus):
        _drain_until(estimates, lambda m: op.send(8.0, 0.0, 450.0) or m.behavior == "move")
        key = topic.key(robot_id)
        for payload in (b"{", b'{"header":1}', b"null", b"\x00\xff", b'{"fx_n":"NaN"}'):
            operator_bus.put_raw(key, payload, "application/json")
        wait_for(lambda: service_bus.counters()["invalid"] >= 5)
        _drain_until(estimates, lambda m: op.send(8.0, 0.0, 450.0) or m.behavior == "move")


def test_a_frozen_force_sensor_stops_when_the_detector_is_on(make_bus, robot_id, zenoh_settings):
    watcher, operator_bus = make_bus("watcher"), make_bus("operator")
    estimates = watcher.subscribe(ESTIMATE)
    op = Operator(operator_bus)
    settings = _settings(robot_id, zenoh_settings, use_history=False).model_copy(
        update={"frozen_force_after_s": 0.3}
    )
    with running(serve, settings, make_bus("intention")):
        # Fresh stamps, bit-identical values: a sensor stuck on its last reading.
        seen = _drain_until(
            estimates, lambda m: op.send(8.0, 0.0, 450.0) or "frozen" in m.stale_reason
        )
        assert any(m.behavior == "move" for m in seen), "it moved before the values froze"
        assert seen[-1].behavior == "stop"
        # Values that change again are live again.
        live = iter(range(1, 10_000))
        _drain_until(
            estimates,
            lambda m: op.send(8.0 + next(live) * 1e-3, 0.0, 450.0) or m.behavior == "move",
        )
