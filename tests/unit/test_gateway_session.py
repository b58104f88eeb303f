"""The gateway's sans-IO session: READY, forwarding, the 60 ms stale STOP, loss and back-off."""

from __future__ import annotations

from services import supervisor as sv
from services.gateway import protocol as pr
from services.gateway.session import GatewaySession
from tests.messages import header, motion_command

MS = 1_000_000
T0 = 10**12  # an arbitrary epoch, as the gateway's clock would be


def telemetry() -> pr.TelemetryFrame:
    return pr.TelemetryFrame(
        (500, 600, 700, 800),
        (0, 0, 0, 0),
        200.0,
        0.0,
        0.0,
        0.0,
        pr.OutriggerState.RETRACTED,
        pr.Fault.NONE,
        1234,
        0,
    )


def running(now: int = T0) -> GatewaySession:
    s = GatewaySession()
    s.opened(now)
    _, changed = s.receive(pr.encode(pr.ReadyFrame(), 0), now)
    assert changed and s.running and s.state == "ok"
    return s


def test_nothing_is_forwarded_before_ready() -> None:
    s = GatewaySession()
    s.opened(T0)
    assert s.state == "starting" and s.command(motion_command(header(T0)), T0) is None
    assert s.wire(pr.StopFrame(pr.StopReason.STREAM_STALE)) is None
    assert s.counters()["dropped_link_down"] == 1 and s.counters()["forwarded"] == 0


def test_a_fresh_command_is_forwarded_in_mm_per_s_and_seq_spent_once_written() -> None:
    s = running()
    frame = s.command(motion_command(header(T0), left_wheel_mps=0.2), T0)
    assert isinstance(frame, pr.MotionFrame) and frame.left_wheel_mm_s == 200.0
    first = s.wire(frame)
    assert first is not None and s.wire(frame) == first  # not written yet: same seq
    s.wrote()
    assert s.wire(frame) != first and s.counters()["forwarded"] == 1


def test_stop_after_60_ms_without_a_command_repeated_every_100_ms() -> None:
    s = running()
    s.command(motion_command(header(T0)), T0)
    assert s.stale_stop(T0 + 60 * MS) is None  # three 50 Hz periods: not yet stale
    stop = s.stale_stop(T0 + 60 * MS + 1)
    assert stop == pr.StopFrame(pr.StopReason.STREAM_STALE)
    assert s.stale_stop(T0 + 100 * MS) is None
    assert s.stale_stop(T0 + 160 * MS + 1) is not None and s.counters()["stops_sent"] == 2


def test_telemetry_published_only_while_running_and_keeps_the_link_alive() -> None:
    s = running()
    wire = pr.encode(telemetry(), 1)
    out, _ = s.receive(wire, T0 + 400 * MS)
    assert len(out) == 1 and out[0][0].uptime_ms == 1234 and len(out[0][1]) == 4
    assert s.check(T0 + 900 * MS) == (False, False)  # 500 ms since the last frame
    assert s.check(T0 + 900 * MS + 1) == (True, True)  # silent too long: lost, say so
    assert s.state == "fault" and "TELEMETRY" in s.link.reason
    assert s.check(T0 + 901 * MS) == (True, False)  # announced once
    assert s.receive(wire, T0 + 901 * MS)[0] == []


def test_a_lost_link_closes_and_reopens_after_the_back_off() -> None:
    s = running()
    s.write_failed(T0, "write failed: EPIPE")
    assert (s.state, s.counters()["write_errors"]) == ("fault", 1)
    s.closed(T0)
    assert (s.state, s.link.reason) == ("reconnecting", "write failed: EPIPE")
    assert not sv.should_open(s.link, T0 + 500 * MS - 1) and sv.should_open(s.link, T0 + 500 * MS)
    s.open_failed(T0 + 500 * MS, "open failed: gone")
    assert s.link.retry_at_ns == T0 + 1_500 * MS and s.counters()["reconnects"] == 1


def test_a_follower_on_another_protocol_is_lost() -> None:
    s = GatewaySession()
    s.opened(T0)
    _, changed = s.receive(pr.encode(pr.ReadyFrame(pr.PROTOCOL_VERSION + 1), 0), T0)
    assert changed and s.state == "fault" and "protocol" in s.link.reason
