"""Gateway over real zenoh (loopback peers) against a fake follower TCP server (socket://)."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import TypeVar

import pytest

from schemas.messages import DeviceStatus, MotionCommand, ObstacleState, RangeReadings
from schemas.topics import FOLLOWER_LINK, FOLLOWER_STATE, MOTION_COMMAND, OBSTACLE, RANGES
from services.common.bus import Bus
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.gateway import protocol as pr
from services.gateway.service import NAME, GatewaySettings, serve
from tests.helpers import running, wait_for
from tests.messages import motion_command

_F = TypeVar("_F", bound=pr.Frame)


class FakeFollower:
    """A TCP server speaking our protocol: READY on connect, TELEMETRY at 50 Hz."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.received: list[tuple[float, pr.Frame]] = []
        self.ranges = (500, 8190, 1200, 300)
        self.status = (0, 0, 0, 2)
        self.connections = 0
        self._conn: socket.socket | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def frames(self, kind: type[_F]) -> list[_F]:
        return [f for _, f in list(self.received) if isinstance(f, kind)]

    def drop(self) -> None:
        if self._conn is not None:
            self._conn.close()

    def close(self) -> None:
        self._stop.set()
        self.drop()
        self.server.close()
        self._thread.join(2)

    def _run(self) -> None:
        self.server.settimeout(0.05)
        while not self._stop.is_set():
            try:
                conn, _ = self.server.accept()
            except (TimeoutError, OSError):
                continue
            self.connections += 1
            self._conn = conn
            # the gateway closing or the test dropping the link ends this connection
            with contextlib.suppress(OSError):
                self._serve(conn)
            conn.close()

    def _serve(self, conn: socket.socket) -> None:
        conn.settimeout(0.02)
        dec, seq, uptime = pr.Decoder(), 0, 0
        # READY after a short boot, as a Mega's: pyserial's socket:// open flushes its input,
        # so a READY sent at the accept can be discarded, costing the 3 s READY timeout.
        time.sleep(0.05)
        conn.sendall(b"\x00" + pr.encode(pr.ReadyFrame(), seq))
        while not self._stop.is_set():
            try:
                data = conn.recv(4096)
                if not data:
                    return
                for d in dec.feed(data):
                    self.received.append((time.monotonic(), d.frame))
            except TimeoutError:
                pass
            uptime += 20
            seq = pr.next_seq(seq)
            t = pr.TelemetryFrame(
                self.ranges,
                self.status,
                100.0,
                -100.0,
                50.0,
                2.0,
                pr.OutriggerState.DEPLOYED,
                pr.Fault.WATCHDOG_TRIPPED,
                uptime,
                0,
            )
            conn.sendall(pr.encode(t, seq))


@pytest.fixture
def follower() -> Iterator[FakeFollower]:
    f = FakeFollower()
    yield f
    f.close()


def settings_for(robot_id: str, zenoh: ZenohSettings, port: int) -> GatewaySettings:
    return GatewaySettings(
        robot_id=robot_id,
        zenoh=zenoh,
        port_url=f"socket://127.0.0.1:{port}",
        link={"backoff_initial_s": 0.1, "backoff_max_s": 0.4},
    )


def command(pub, deadline_in_s: float = 0.1, left: float = 0.25) -> MotionCommand:
    """The command whose wheel, lift and outrigger values the forwarding test asserts."""
    return motion_command(
        pub.header(),
        left_wheel_mps=left,
        right_wheel_mps=-0.25,
        lift_mps=0.01,
        outrigger="deploy",
        deadline_in_ns=int(deadline_in_s * 1e9),
    )


def last_status(inbox) -> DeviceStatus | None:
    r = inbox.latest()
    return r.msg if r else None


def test_forwards_commands_and_publishes_telemetry(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
    follower: FakeFollower,
) -> None:
    probe = make_bus("probe")
    ranges, obstacle = probe.subscribe(RANGES), probe.subscribe(OBSTACLE)
    state, status = probe.subscribe(FOLLOWER_STATE), probe.subscribe(FOLLOWER_LINK)
    motion = make_bus("motion")
    pub = motion.publisher(MOTION_COMMAND)
    cfg = settings_for(robot_id, zenoh_settings, follower.port)
    with running(serve, cfg, make_bus(NAME)):
        wait_for(lambda: (s := last_status(status)) is not None and s.state == "ok")
        for _ in range(10):
            pub.put(command(pub))
            time.sleep(0.02)
        wait_for(lambda: len(follower.frames(pr.MotionFrame)) >= 5)
        f = follower.frames(pr.MotionFrame)[-1]
        assert isinstance(f, pr.MotionFrame)
        assert (f.left_wheel_mm_s, f.right_wheel_mm_s) == (250.0, -250.0)
        assert f.lift_mm_s == pytest.approx(10.0) and f.outrigger is pr.Outrigger.DEPLOY
        r: RangeReadings = wait_for(lambda: ranges.latest()).msg
        assert [x.distance_m for x in r.sensors] == [0.5, None, 1.2, None]
        o: ObstacleState = wait_for(lambda: obstacle.latest()).msg
        assert [x.distance_m for x in o.sensors] == [0.5, None, 1.2, None]
        s = wait_for(lambda: state.latest()).msg
        assert s.watchdog_tripped and s.faults == ("WATCHDOG_TRIPPED",)
        assert s.left_wheel_mps == pytest.approx(0.1) and s.outriggers_deployed
        # the stream ends: STOP follows within the stale limit (+ poll and transport slack)
        n_stop = len(follower.frames(pr.StopFrame))
        t_last = time.monotonic()
        stop_at = wait_for(
            lambda: next(
                (
                    t
                    for t, fr in list(follower.received)
                    if isinstance(fr, pr.StopFrame) and t > t_last
                ),
                None,
            )
        )
        assert stop_at - t_last < 0.25
        assert len(follower.frames(pr.StopFrame)) > n_stop


def test_late_commands_are_dropped(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
    follower: FakeFollower,
) -> None:
    status = make_bus("probe").subscribe(FOLLOWER_LINK)
    motion = make_bus("motion")
    pub = motion.publisher(MOTION_COMMAND)
    with running(serve, settings_for(robot_id, zenoh_settings, follower.port), make_bus(NAME)):
        wait_for(lambda: (s := last_status(status)) is not None and s.state == "ok")
        for _ in range(5):
            pub.put(command(pub, deadline_in_s=-0.01))
        time.sleep(1.2)  # one status period
        assert follower.frames(pr.MotionFrame) == []
        assert wait_for(lambda: (m := last_status(status)) and m.counters.get("dropped_late") == 5)


def test_lost_link_reports_fault_and_reconnects(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
    follower: FakeFollower,
) -> None:
    status = make_bus("probe").subscribe(FOLLOWER_LINK)
    seen: list[str] = []

    def states() -> list[str]:
        seen.extend(r.msg.state for r in status.poll())
        return seen

    with running(serve, settings_for(robot_id, zenoh_settings, follower.port), make_bus(NAME)):
        wait_for(lambda: "ok" in states())
        seen.clear()
        follower.drop()
        wait_for(lambda: "fault" in states() and states()[-1] == "ok")
        assert follower.connections >= 2
        assert "reconnecting" in seen


def test_no_port_reports_reconnecting_with_backoff(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
) -> None:
    status = make_bus("probe").subscribe(FOLLOWER_LINK)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound but not listening: connection refused
        with running(serve, settings_for(robot_id, zenoh_settings, port), make_bus(NAME)):
            msg = wait_for(lambda: last_status(status))
            assert msg.state == "reconnecting" and "open failed" in msg.detail


def test_commands_without_a_running_link_are_not_counted_as_forwarded(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
) -> None:
    status = make_bus("probe").subscribe(FOLLOWER_LINK)
    pub = make_bus("motion").publisher(MOTION_COMMAND)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # refused: the link never runs
        with running(serve, settings_for(robot_id, zenoh_settings, port), make_bus(NAME)):
            wait_for(lambda: last_status(status))
            for _ in range(5):
                pub.put(command(pub, deadline_in_s=1.0))
                time.sleep(0.02)
            msg = wait_for(
                lambda: (
                    (m := last_status(status)) and m.counters.get("dropped_link_down", 0) >= 5 and m
                )
            )
            assert msg.counters["forwarded"] == 0


def test_malformed_commands_counted_and_dropped(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
    follower: FakeFollower,
) -> None:
    status = make_bus("probe").subscribe(FOLLOWER_LINK)
    motion = make_bus("motion")
    pub = motion.publisher(MOTION_COMMAND)
    gw_bus = make_bus(NAME)
    with running(serve, settings_for(robot_id, zenoh_settings, follower.port), gw_bus):
        wait_for(lambda: (s := last_status(status)) is not None and s.state == "ok")
        motion.put_raw(pub.key, b"garbage", "application/json")
        motion.put_raw(pub.key, b'{"left_wheel_mps": 9}', "application/json")
        pub.put(command(pub))
        wait_for(lambda: follower.frames(pr.MotionFrame))
        wait_for(lambda: gw_bus.counters()["invalid"] == 2)


def test_fresh_gateway_forwards_no_stale_or_future_command_and_is_not_locked_out(
    make_bus: Callable[[str], Bus],
    robot_id: str,
    zenoh_settings: ZenohSettings,
    follower: FakeFollower,
) -> None:
    """Stamped 1 s ago with a deadline an hour away, or 10 s ahead: none reaches the
    follower; fresh commands right after the future one do (no lock-out)."""
    probe = make_bus("probe")
    status = probe.subscribe(FOLLOWER_LINK)
    motion = make_bus("motion")
    pub = motion.publisher(MOTION_COMMAND)
    cfg = settings_for(robot_id, zenoh_settings, follower.port)
    hour_ns = 3600 * 10**9
    with running(serve, cfg, make_bus(NAME)):
        wait_for(lambda: (s := last_status(status)) is not None and s.state == "ok")
        for _ in range(10):
            now = now_ns()
            stale, future = pub.header(now - 10**9), pub.header(now + 10 * 10**9)
            pub.put(motion_command(stale, left_wheel_mps=0.1, deadline_in_ns=hour_ns))
            pub.put(motion_command(future, left_wheel_mps=0.2, deadline_in_ns=hour_ns))
            time.sleep(0.01)
        for _ in range(10):
            pub.put(command(pub, left=0.3))
            time.sleep(0.02)
        wait_for(lambda: len(follower.frames(pr.MotionFrame)) >= 10)
        time.sleep(0.2)
        speeds = {f.left_wheel_mm_s for f in follower.frames(pr.MotionFrame)}
        assert speeds == {300.0}, speeds
        wait_for(
            lambda: (
                (s := last_status(status)) is not None
                and s.counters.get("dropped_stale") == 10
                and s.counters.get("dropped_future") == 10
            ),
            timeout_s=3.0,
        )
