"""The sim_follower service: the serial protocol over TCP (pyserial socket://) and sim/truth."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import serial
import yaml

from schemas.topics import SIM_TRUTH
from services.gateway.protocol import (
    Decoder,
    MotionFrame,
    Outrigger,
    ReadyFrame,
    StopFrame,
    TelemetryFrame,
    encode,
)
from services.sim_follower.service import NAME, SimFollowerSettings, serve
from tests.helpers import free_tcp_port, running, wait_for, write_open_world

WATCHDOG_S = 0.25
STEP_S = 0.01  # 100 Hz world step: the watchdog is checked once per step


@pytest.fixture
def open_world(tmp_path: Path) -> Path:
    return write_open_world(tmp_path)


def settings(robot_id, zenoh_settings, scenario: Path) -> SimFollowerSettings:
    return SimFollowerSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        scenario=str(scenario),
        port=free_tcp_port(),
        truth_hz=100.0,
    )


class Host:
    """The gateway's side of the link, minimal: a pyserial socket:// port and a decoder."""

    def __init__(self, port: int) -> None:
        self.port = wait_for(lambda: self._open(port), timeout_s=5.0)
        self.decoder = Decoder()
        self.frames: list[Any] = []
        self.seq = 0

    @staticmethod
    def _open(port: int) -> serial.SerialBase | None:
        try:
            return serial.serial_for_url(f"socket://127.0.0.1:{port}", timeout=0.01)
        except serial.SerialException:
            return None

    def pump(self) -> list[Any]:
        data = self.port.read(4096)
        new = [d.frame for d in self.decoder.feed(data)]
        self.frames.extend(new)
        return new

    def send(self, frame: MotionFrame | StopFrame) -> None:
        self.port.write(encode(frame, self.seq))
        self.seq = (self.seq + 1) % 65536

    def drive(self, seconds: float, mm_s: float = 200.0) -> None:
        self.drive_until(lambda: None, seconds, mm_s)

    def drive_until(self, done: Callable[[], Any], timeout_s: float, mm_s: float = 200.0) -> Any:
        """Command ``mm_s`` on both wheels every 20 ms until ``done()`` is truthy (or None)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.send(MotionFrame(mm_s, mm_s, 0.0, 0.0, Outrigger.HOLD))
            self.pump()
            if found := done():
                return found
            time.sleep(0.02)
        return None

    def close(self) -> None:
        self.port.close()


def moving(truth_inbox) -> bool:
    last = truth_inbox.latest()
    return last is not None and last.msg.left_wheel_mps > 0.15


def assert_watchdog_stop(truths: list[Any]) -> None:
    """Every truth: wheels turning only within 250 ms (+ one step) of the last command."""
    checked = 0
    for t in truths:
        age = t.last_command_age_s
        if age is None:
            continue
        if age >= WATCHDOG_S + STEP_S:
            assert t.left_wheel_mps == 0.0 and t.right_wheel_mps == 0.0, age
            assert t.watchdog_tripped
            checked += 1
    assert checked > 0


def collect(inbox, seconds: float) -> list[Any]:
    out: list[Any] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.extend(r.msg for r in inbox.poll())
        time.sleep(0.01)
    return out


def test_ready_on_connect_then_telemetry_at_30_hz(make_bus, robot_id, zenoh_settings, open_world):
    s = settings(robot_id, zenoh_settings, open_world)
    with running(serve, s, make_bus(NAME)):
        host = Host(s.port)
        wait_for(lambda: host.pump() or host.frames)
        assert host.frames[0] == ReadyFrame(1)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            host.pump()
        host.close()
    tele = [f for f in host.frames if isinstance(f, TelemetryFrame)]
    assert 25 <= len(tele) <= 35
    assert all(f.ranges_mm == (8190, 8190, 8190, 8190) for f in tele)
    assert all(f.range_status == (2, 2, 2, 2) for f in tele)


def test_wheels_stop_within_250_ms_when_commands_stop(
    make_bus, robot_id, zenoh_settings, open_world
):
    s = settings(robot_id, zenoh_settings, open_world)
    listener = make_bus("listener")
    truth = listener.subscribe(SIM_TRUTH)
    with running(serve, s, make_bus(NAME)):
        host = Host(s.port)
        host.drive(1.0)
        wait_for(lambda: moving(truth))
        after = collect(truth, 0.6)
        host.close()
    assert_watchdog_stop(after)
    assert after[-1].commands_received >= 25  # about 33 Hz from Host.drive


def test_garbage_on_the_line_stops_the_wheels(make_bus, robot_id, zenoh_settings, open_world):
    s = settings(robot_id, zenoh_settings, open_world)
    listener = make_bus("listener")
    truth = listener.subscribe(SIM_TRUTH)
    with running(serve, s, make_bus(NAME)):
        host = Host(s.port)
        host.drive(1.0)
        wait_for(lambda: moving(truth))
        end = time.monotonic() + 0.6
        after: list[Any] = []
        while time.monotonic() < end:
            host.port.write(bytes(range(1, 200)) + b"\x00\x07\x01\x01\x01\x00")
            after.extend(r.msg for r in truth.poll())
            time.sleep(0.02)
        tele = [f for f in host.frames + host.pump() if isinstance(f, TelemetryFrame)]
        host.close()
    assert_watchdog_stop(after)
    assert any(f.faults & 0x0080 for f in tele)  # RX_REJECTED reported


def test_cut_link_stops_and_reconnect_is_a_reset(make_bus, robot_id, zenoh_settings, open_world):
    s = settings(robot_id, zenoh_settings, open_world)
    listener = make_bus("listener")
    truth = listener.subscribe(SIM_TRUTH)
    with running(serve, s, make_bus(NAME)):
        host = Host(s.port)
        host.drive(1.0)
        wait_for(lambda: moving(truth))
        host.close()
        after = collect(truth, 0.6)
        assert_watchdog_stop(after)
        again = Host(s.port)
        wait_for(lambda: again.pump() or again.frames)
        assert again.frames[0] == ReadyFrame(1)
        again.drive(0.5)
        wait_for(lambda: moving(truth))
        again.send(StopFrame())
        wait_for(
            lambda: (t := truth.latest()) is not None and t.msg.left_wheel_mps == 0.0,
            timeout_s=0.2,
            period_s=0.005,
        )
        again.close()


def test_truth_reports_pose_and_obstacles(make_bus, robot_id, zenoh_settings, tmp_path):
    # The default world, its walker held back: it sets off 5 s after the simulation starts,
    # and on a busy host the first drive can come later than that.
    scenario = yaml.safe_load(Path("config/scenarios/sim_default.yaml").read_text())
    for mover in scenario["world"]["movers"]:
        mover["start_s"] = 600.0
    path = tmp_path / "default_still.yaml"
    path.write_text(yaml.safe_dump(scenario))
    s = SimFollowerSettings(
        robot_id=robot_id, zenoh=zenoh_settings, port=free_tcp_port(), scenario=str(path)
    )
    listener = make_bus("listener")
    truth = listener.subscribe(SIM_TRUTH)
    with running(serve, s, make_bus(NAME)):
        host = Host(s.port)
        # Until the pose shows the drive: a busy host may start the simulation late, and a
        # fixed drive time then reads a pose from before the wheels got going. From 0.3 m on,
        # the corridor's side wall is nearer than the end wall behind the start.
        last = host.drive_until(
            lambda: (t := truth.latest()) is not None and t.msg.x_m > 0.3 and t, timeout_s=15.0
        )
        host.close()
    assert last, "the follower did not drive 0.3 m in 15 s of commands"
    t = last.msg
    assert abs(t.y_m) < 0.01
    kinds = [o.kind for o in t.obstacles]
    assert kinds.count("wall") == 4 and kinds.count("box") == 1 and kinds.count("mover") == 1
    assert t.nearest_obstacle_m == pytest.approx(1.1, abs=0.01)  # side wall at 1.2 m
    assert t.collisions == 0 and not t.in_collision
