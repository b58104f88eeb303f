"""Sensor faults from the simulated devices: the estimator stops and never uses stale inputs.

leader_sensor (against the simulated Leptrino over ``socket://``), vision (the real
pipeline on rendered frames from a switchable source) and intention run on loopback zenoh;
the test stands in for the gateway with a clear follower/obstacle. Faults are injected
through the simulated sensor's control channel (``drop``, ``overload``, ``sensor_error``,
``freeze``) and by the camera losing the markers or stopping altogether.

What each fault must do (docs/reliability.md):

=================  ==========================================================================
dropout            no forces: stale (``force: … s old``) within ``max_input_age_s`` + a period
over-load          ForceSample carries ``over_rated_load``; the estimator stops on it
sensor error       ``valid`` false; the estimator stops on it
frozen values      fresh stamps, identical values: *not* stale by age; the estimator goes on
                   unless a ``frozen_after_s`` limit is given (see FreezeWatch)
markers lost       StepLength ``valid`` false: stop, naming the markers
camera stops       no step lengths: stale by age
=================  ==========================================================================

Throughout, every estimate that is not stale must have been made from inputs younger than
the age limit; this is checked on every estimate the test saw.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from schemas.messages import ForceSample, IntentionEstimate, SensorStatus
from schemas.topics import ESTIMATE, FORCE, OBSTACLE
from services.intention import service as intention
from services.intention.inputs import FreezeWatch, gather
from services.intention.params import EstimatorParams
from services.leader_sensor import service as leader_sensor
from services.scenario import load_scenario
from services.sim_leptrino.sensor import SimSensor
from services.sim_leptrino.service import SimServer
from services.vision import service as vision
from services.vision.frames import FrameSource
from services.vision.sim_camera import SimCameraParams, render_frame
from tests.helpers import running, wait_for
from tests.messages import force_sample, header, obstacle_state, step_length

MAX_AGE_S = 0.3
RATE_HZ = 20.0

# Hands off while the capture zeroes, then a steady forward push with big steps: move.
SCENARIO = {
    "name": "push",
    "segments": [
        {
            "label": "rest",
            "duration_s": 0.4,
            "intention": "stop",
            "force_n": [0.0, 0.0, 0.0],
            "step_length_mm": 450.0,
        },
        {
            "label": "push",
            "duration_s": 600.0,
            "intention": "move",
            "force_n": [12.0, 0.0, 0.0],
            "step_length_mm": 450.0,
        },
    ],
}


class Camera(FrameSource):
    """A 30 fps camera whose scene the test switches: markers, no markers, or no frames."""

    mode = "markers"

    def __init__(self) -> None:
        params = SimCameraParams()
        self._frames = {
            "markers": render_frame(450.0, 0.0, params),
            "blank": np.full_like(render_frame(450.0, 0.0, params), 90),
        }
        self._next_s = time.monotonic()

    def read(self) -> np.ndarray | None:
        self._next_s += 1 / 30
        time.sleep(max(0.0, self._next_s - time.monotonic()))
        return None if Camera.mode == "off" else self._frames[Camera.mode]

    def close(self) -> None:
        pass


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[SimServer]:
    path = tmp_path / "push.yaml"
    path.write_text(yaml.safe_dump(SCENARIO))
    server = SimServer(SimSensor(load_scenario(path)))
    stop = threading.Event()
    thread = threading.Thread(target=server.serve, args=(stop,), daemon=True)
    thread.start()
    yield server
    stop.set()
    thread.join(5)


class Leader:
    """The three services running, and everything the test heard."""

    def __init__(
        self, make_bus: Callable[[str], Any], robot_id: str, zenoh: Any, sim: SimServer
    ) -> None:
        watcher = make_bus("watcher")
        self.estimates = watcher.subscribe(ESTIMATE, capacity=100_000)
        self.forces = watcher.subscribe(FORCE, capacity=100_000)
        self.seen: list[IntentionEstimate] = []
        self.force_seen: list[ForceSample] = []
        self.obstacle = make_bus("gateway").publisher(OBSTACLE)
        self.settings = (
            leader_sensor.LeaderSensorSettings(
                robot_id=robot_id,
                zenoh=zenoh,
                port=sim.url,
                backoff_initial_s=0.05,
                backoff_max_s=0.2,
            ),
            vision.VisionSettings(
                robot_id=robot_id, zenoh=zenoh, source="0", lost_after_reads=1000
            ),
            intention.IntentionSettings(
                robot_id=robot_id,
                zenoh=zenoh,
                rate_hz=RATE_HZ,
                max_input_age_s=MAX_AGE_S,
                estimator=EstimatorParams(use_history=False),
            ),
        )
        self.buses = (make_bus("leader_sensor"), make_bus("vision"), make_bus("intention"))

    def pump(self) -> list[IntentionEstimate]:
        self.obstacle.put(obstacle_state(self.obstacle.header()))  # nothing in range
        self.seen += [r.msg for r in self.estimates.poll()]
        self.force_seen += [r.msg for r in self.forces.poll()]
        return self.seen

    def wait(
        self, pred: Callable[[IntentionEstimate], bool], timeout_s: float = 5.0
    ) -> IntentionEstimate:
        start = len(self.seen)

        def found() -> IntentionEstimate | None:
            return next((e for e in self.pump()[start:] if pred(e)), None)

        hit: IntentionEstimate = wait_for(found, timeout_s)
        return hit

    def hold(self, seconds: float) -> list[IntentionEstimate]:
        start, end = len(self.seen), time.monotonic() + seconds
        while time.monotonic() < end:
            self.pump()
            time.sleep(0.02)
        return self.seen[start:]


def moving(e: IntentionEstimate) -> bool:
    return e.behavior == "move" and not e.stale


def stale_because(text: str) -> Callable[[IntentionEstimate], bool]:
    return lambda e: e.stale and e.behavior == "stop" and text in e.stale_reason


def assert_never_from_stale_inputs(seen: list[IntentionEstimate]) -> None:
    fresh = [e for e in seen if not e.stale]
    assert fresh, "no estimate was made at all"
    for e in fresh:
        assert e.force_stamp_ns is not None and e.step_length_stamp_ns is not None
        for stamp in (e.force_stamp_ns, e.step_length_stamp_ns, e.obstacle_stamp_ns):
            assert stamp is not None and abs(e.header.stamp_ns - stamp) <= MAX_AGE_S * 1e9
    assert all(e.behavior == "stop" and e.movement is None for e in seen if e.stale)


@pytest.fixture
def leader(make_bus, robot_id, zenoh_settings, sim, monkeypatch) -> Iterator[Leader]:
    Camera.mode = "markers"
    monkeypatch.setattr(vision, "open_source", lambda spec, params: Camera())
    rig = Leader(make_bus, robot_id, zenoh_settings, sim)
    serves = (leader_sensor.serve, vision.serve, intention.serve)
    with (
        running(serves[0], rig.settings[0], rig.buses[0]),
        running(serves[1], rig.settings[1], rig.buses[1]),
        running(serves[2], rig.settings[2], rig.buses[2]),
    ):
        rig.wait(moving, timeout_s=10)
        yield rig
    assert_never_from_stale_inputs(rig.seen)


def test_force_dropout_goes_stale_within_the_age_limit(leader: Leader, sim: SimServer) -> None:
    sim.control("drop 720")  # 0.6 s of frames never sent
    t0 = time.monotonic()
    leader.wait(stale_because("force: "), timeout_s=3)
    # The last force was at most one frame before t0; stale is due MAX_AGE_S later, seen at
    # the next estimate tick, plus delivery.
    assert time.monotonic() - t0 < MAX_AGE_S + 2 / RATE_HZ + 0.15
    leader.wait(moving, timeout_s=5)  # frames come back (after a reconnect if it stalled)


def test_over_load_stops_and_the_sample_says_why(leader: Leader, sim: SimServer) -> None:
    sim.control("overload on")
    leader.wait(stale_because("beyond the sensor's rating"))
    assert any(f.status.over_rated_load and f.valid for f in leader.force_seen)
    sim.control("overload off")
    leader.wait(moving)


def test_sensor_error_stops(leader: Leader, sim: SimServer) -> None:
    sim.control("sensor_error on")
    leader.wait(stale_because("sensor reports an error"))
    assert any(f.status.sensor_error and not f.valid for f in leader.force_seen[-50:])
    sim.control("sensor_error off")
    leader.wait(moving)


def test_frozen_values_are_fresh_by_age_so_the_estimate_goes_on(
    leader: Leader, sim: SimServer
) -> None:
    """The documented limitation: without a frozen_after_s limit a freeze is not a stop."""
    sim.control("freeze on")
    during = leader.hold(1.0)
    sim.control("freeze off")
    assert during and all(moving(e) for e in during)
    values = {(f.fx_n, f.fy_n, f.fz_n) for f in leader.force_seen[-500:]}
    assert len(values) == 1  # the sensor did repeat itself (the noise-free sim repeats anyway)


def test_markers_lost_stops_naming_the_markers(leader: Leader) -> None:
    Camera.mode = "blank"
    hit = leader.wait(stale_because("0 of 2 markers"))
    assert hit.movement is None and hit.risk is None
    Camera.mode = "markers"
    leader.wait(moving)


def test_camera_stopping_goes_stale_by_age(leader: Leader) -> None:
    Camera.mode = "off"
    leader.wait(stale_because("step_length: "), timeout_s=3)
    Camera.mode = "markers"
    leader.wait(moving)


# --------------------------------------------------------------------------- pure helpers


def test_freeze_watch_measures_identical_runs_and_gather_stops_past_the_limit() -> None:
    watch = FreezeWatch()
    for k in range(5):  # 0.4 s of the same values at 10 Hz
        latest = force_sample(header(k * 100_000_000), fx_n=12.0)
        watch = watch.update(latest)
    assert watch.unchanged_s(latest) == pytest.approx(0.4)
    moved = force_sample(header(500_000_000), fx_n=12.05)
    assert watch.update(moved).unchanged_s(moved) == 0.0
    step = step_length(header(400_000_000))
    obstacle = obstacle_state(header(400_000_000), sensors=())
    now = 400_000_000
    kept = gather(latest, step, obstacle, now, 0.5, unchanged_s=0.4, frozen_after_s=None)
    stopped = gather(latest, step, obstacle, now, 0.5, unchanged_s=0.4, frozen_after_s=0.3)
    assert kept.inputs is not None and stopped.inputs is None
    assert "frozen" in stopped.stale_reason


def test_gather_stops_on_over_load_and_on_future_stamps() -> None:
    now = 10_000_000_000
    over_load = SensorStatus(over_rated_load=True)
    step = step_length(header(now))
    obstacle = obstacle_state(header(now), sensors=())
    assert gather(force_sample(header(now), fx_n=12.0), step, obstacle, now, 0.5).inputs is not None
    over = gather(force_sample(header(now), fx_n=12.0, status=over_load), step, obstacle, now, 0.5)
    assert over.inputs is None and "rating" in over.stale_reason
    ahead = gather(force_sample(header(now + 2_000_000_000), fx_n=12.0), step, obstacle, now, 0.5)
    assert ahead.inputs is None and "future" in ahead.stale_reason
    slightly = gather(force_sample(header(now + 40_000_000), fx_n=12.0), step, obstacle, now, 0.5)
    assert slightly.inputs is not None  # clock offsets within the 50 ms tolerance pass
    beyond = gather(force_sample(header(now + 100_000_000), fx_n=12.0), step, obstacle, now, 0.5)
    assert beyond.inputs is None and "future" in beyond.stale_reason
    wider = gather(
        force_sample(header(now + 100_000_000), fx_n=12.0),
        step,
        obstacle,
        now,
        0.5,
        clock_tolerance_s=0.2,
    )
    assert wider.inputs is not None
