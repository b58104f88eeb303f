"""motion -> gateway -> sim_follower on loopback: the follower stops on every upstream failure.

Each test drives the simulated follower through the real services (the motion generator at
50 Hz, the gateway over pyserial ``socket://``, the simulator's firmware watchdog), then
takes one link away and checks sim/truth: once the last valid command is 250 ms old (plus
one 10 ms world step) the wheels are at zero. Services are stopped through their stop event,
which is what SIGTERM does; SIGKILL of containers is the compose tests' job.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

import pytest

from schemas.messages import Behavior
from schemas.topics import ESTIMATE, FORCE, SIM_TRUTH
from services.gateway.service import GatewaySettings
from services.gateway.service import serve as gateway_serve
from services.motion.service import MotionSettings
from services.motion.service import serve as motion_serve
from services.sim_follower.service import SimFollowerSettings
from services.sim_follower.service import serve as sim_serve
from tests.helpers import free_tcp_port, running, wait_for, write_open_world
from tests.messages import force_sample, intention_estimate

WATCHDOG_S = 0.25
STEP_S = 0.01


@pytest.fixture
def open_world(tmp_path: Path) -> Path:
    return write_open_world(tmp_path)


class Operator:
    def __init__(self, bus) -> None:
        self.est, self.force = bus.publisher(ESTIMATE), bus.publisher(FORCE)

    def send(self, behavior: str = "move", fx: float = 20.0) -> None:
        b = Behavior(behavior)
        self.est.put(
            intention_estimate(
                self.est.header(), risk=-0.5, risk_corrected=-0.5, behavior=b, raw_behavior=b
            )
        )
        self.force.put(force_sample(self.force.header(), fx_n=fx))


def collect(inbox, seconds: float, op: Operator | None = None) -> list[Any]:
    out: list[Any] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if op is not None:
            op.send()
        out.extend(r.msg for r in inbox.poll())
        time.sleep(0.02)
    return out


def assert_stopped_after_watchdog(truths: list[Any]) -> None:
    late = [
        t
        for t in truths
        if t.last_command_age_s is not None and t.last_command_age_s >= WATCHDOG_S + STEP_S
    ]
    assert late, "the command stream never went quiet"
    for t in late:
        assert t.left_wheel_mps == 0.0 and t.right_wheel_mps == 0.0, t.last_command_age_s


@contextlib.contextmanager
def chain(make_bus, robot_id, zenoh_settings, scenario: Path):
    port = free_tcp_port()
    sim_s = SimFollowerSettings(
        robot_id=robot_id, zenoh=zenoh_settings, port=port, scenario=str(scenario), truth_hz=100.0
    )
    gw_s = GatewaySettings(
        robot_id=robot_id, zenoh=zenoh_settings, port_url=f"socket://127.0.0.1:{port}"
    )
    mo_s = MotionSettings(robot_id=robot_id, zenoh=zenoh_settings)
    stack = contextlib.ExitStack()
    with stack:
        stops = {
            "sim": stack.enter_context(running(sim_serve, sim_s, make_bus("sim_follower"))),
            "gateway": stack.enter_context(running(gateway_serve, gw_s, make_bus("gateway"))),
            "motion": stack.enter_context(running(motion_serve, mo_s, make_bus("motion"))),
        }
        yield stops


def drive_until_moving(op: Operator, truth) -> None:
    def moving() -> bool:
        op.send()
        last = truth.latest()
        return last is not None and last.msg.left_wheel_mps > 0.25

    wait_for(moving, timeout_s=15.0, period_s=0.05)


def test_follower_moves_as_the_estimate_says(make_bus, robot_id, zenoh_settings, open_world):
    truth = make_bus("listener").subscribe(SIM_TRUTH)
    op = Operator(make_bus("operator"))
    with chain(make_bus, robot_id, zenoh_settings, open_world):
        drive_until_moving(op, truth)
        during = collect(truth, 1.0, op)
    speeds = sorted(t.left_wheel_mps for t in during)
    # 0.02 m/s/N * (20 - 2) N = 0.36 m/s, clipped to max_forward_mps 0.3 m/s. A scheduling
    # hiccup of > 0.1 s on a loaded machine makes the gateway send STOP, hence the median.
    assert speeds[-1] <= 0.3 + 1e-6
    assert speeds[len(speeds) // 2] == pytest.approx(0.3, abs=0.01)
    assert all(t.right_wheel_mps == pytest.approx(t.left_wheel_mps) for t in during)
    assert during[-1].x_m > during[0].x_m + 0.15
    assert abs(during[-1].y_m) < 0.01


def test_stale_estimates_stop_the_wheels(make_bus, robot_id, zenoh_settings, open_world):
    truth = make_bus("listener").subscribe(SIM_TRUTH)
    op = Operator(make_bus("operator"))
    with chain(make_bus, robot_id, zenoh_settings, open_world):
        drive_until_moving(op, truth)
        last_estimate_s = time.monotonic()
        wait_for(
            lambda: (t := truth.latest()) is not None and t.msg.left_wheel_mps == 0.0,
            timeout_s=2.0,
            period_s=0.005,
        )
        stopped_after_s = time.monotonic() - last_estimate_s
        still = collect(truth, 0.3)
    # estimate_max_age_s 0.5 s, then the emergency flag hard-stops the follower.
    assert 0.4 <= stopped_after_s <= 0.5 + WATCHDOG_S
    assert all(t.left_wheel_mps == 0.0 for t in still)
    assert not still[-1].watchdog_tripped  # stopped by commands, the stream stays alive


@pytest.mark.parametrize("victim", ["motion", "gateway"])
def test_killing_a_service_stops_the_wheels(make_bus, robot_id, zenoh_settings, open_world, victim):
    truth = make_bus("listener").subscribe(SIM_TRUTH)
    op = Operator(make_bus("operator"))
    with chain(make_bus, robot_id, zenoh_settings, open_world) as stops:
        drive_until_moving(op, truth)
        stops[victim].set()
        after = collect(truth, 0.8, op)
    assert_stopped_after_watchdog(after)
    assert after[-1].left_wheel_mps == 0.0
