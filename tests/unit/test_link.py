"""Gateway forwarding and link supervision state machines, time injected."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services import supervisor as sv
from services.gateway import link as lk
from services.gateway.protocol import PROTOCOL_VERSION

P = lk.LinkParams()
MS = 1_000_000


def test_forward_within_deadline_drop_after() -> None:
    fw = lk.Forwarder()
    fw, ok = lk.on_command(fw, stamp_ns=0, deadline_ns=100 * MS, now_ns=100 * MS, params=P)
    assert ok and fw.forwarded == 1
    fw, ok = lk.on_command(fw, stamp_ns=1, deadline_ns=100 * MS, now_ns=100 * MS + 1, params=P)
    assert not ok and fw.dropped_late == 1 and fw.forwarded == 1


def test_fresh_gateway_drops_a_stale_command_with_a_future_deadline() -> None:
    """Nothing forwarded yet, stamp 1 s old, deadline an hour away: not forwarded."""
    now = 10**12
    fw, ok = lk.on_command(lk.Forwarder(), now - 1_000 * MS, now + 3600 * 10**9, now, P)
    assert not ok and fw.dropped_stale == 1 and fw.forwarded == 0
    fw, ok = lk.on_command(fw, now - 250 * MS, now + 100 * MS, now, P)  # exactly at the bound
    assert ok


def test_future_stamp_is_dropped_and_never_locks_fresh_commands_out() -> None:
    now = 10**12
    fw, ok = lk.on_command(lk.Forwarder(), now + 10_000 * MS, now + 10_100 * MS, now, P)
    assert not ok and fw.dropped_future == 1
    # Fresh commands right after it are forwarded: the future stamp left no trace.
    for i in range(1, 6):
        t = now + i * 20 * MS
        fw, ok = lk.on_command(fw, t, t + 100 * MS, t, P)
        assert ok
    assert fw.forwarded == 5 and fw.dropped_reordered == 0


def test_stamp_within_the_tolerance_ahead_keeps_order_from_now() -> None:
    """A command stamped 40 ms ahead (a clock 40 ms fast) is forwarded; the next one, made
    10 ms later on the gateway's clock but by a correct clock, is forwarded too."""
    now = 10**12
    fw, ok = lk.on_command(lk.Forwarder(), now + 40 * MS, now + 140 * MS, now, P)
    assert ok
    fw, ok = lk.on_command(fw, now + 10 * MS, now + 110 * MS, now + 12 * MS, P)
    assert ok and fw.forwarded == 2
    # An older one than the last forwarded is still out of order.
    fw, ok = lk.on_command(fw, now + 5 * MS, now + 110 * MS, now + 13 * MS, P)
    assert not ok and fw.dropped_reordered == 1


@settings(deadline=None)
@given(
    skew_ms=st.integers(-400, 400),
    latency_ms=st.integers(0, 30),
)
def test_skewed_clock_either_passes_or_stops_never_half_way(skew_ms: int, latency_ms: int) -> None:
    """A producer whose clock is off by ``skew`` sends a 50 Hz stream: within the tolerance
    and the age bound every command is forwarded; beyond them none is (the robot stops)."""
    fw, forwarded = lk.Forwarder(), 0
    t0 = 10**12
    for i in range(50):
        made = t0 + i * 20 * MS
        stamp, now = made + skew_ms * MS, made + latency_ms * MS
        fw, ok = lk.on_command(fw, stamp, stamp + 100 * MS, now, P)
        forwarded += ok
    age_ms = latency_ms - skew_ms  # what the gateway sees
    if -P.clock_tolerance_s * 1e3 <= age_ms <= min(P.command_max_age_s * 1e3, 100):
        assert forwarded == 50
    elif age_ms > P.command_max_age_s * 1e3 or age_ms < -P.clock_tolerance_s * 1e3:
        assert forwarded == 0


def test_params_reject_a_negative_tolerance() -> None:
    with pytest.raises(lk.ParamsError):
        lk.LinkParams(clock_tolerance_s=-0.01)


def test_reordered_command_dropped() -> None:
    fw = lk.Forwarder()
    fw, _ = lk.on_command(fw, stamp_ns=20 * MS, deadline_ns=200 * MS, now_ns=30 * MS, params=P)
    fw, ok = lk.on_command(fw, stamp_ns=10 * MS, deadline_ns=200 * MS, now_ns=31 * MS, params=P)
    assert not ok and fw.dropped_reordered == 1


def test_stop_when_stale_and_repeated() -> None:
    p = lk.LinkParams(stale_after_s=0.1)
    fw = lk.Forwarder()
    fw, _ = lk.on_command(fw, 0, 10**12, now_ns=0, params=p)
    fw, stop = lk.on_tick(fw, 100 * MS, p)
    assert not stop  # exactly at the limit: not yet stale
    fw, stop = lk.on_tick(fw, 100 * MS + 1, p)
    assert stop and fw.stops_sent == 1
    fw, stop = lk.on_tick(fw, 150 * MS, p)
    assert not stop
    fw, stop = lk.on_tick(fw, 200 * MS + 1, p)
    assert stop and fw.stops_sent == 2
    fw, _ = lk.on_command(fw, 210 * MS, 10**12, now_ns=210 * MS, params=p)  # stream resumes
    fw, stop = lk.on_tick(fw, 250 * MS, p)
    assert not stop and fw.last_stop_ns is None


def test_stop_before_any_command() -> None:
    _, stop = lk.on_tick(lk.Forwarder(), 0, P)
    assert stop


@settings(deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["cmd", "late", "tick"]), st.integers(0, 50 * MS)), max_size=60
    )
)
def test_never_more_than_stale_limit_without_command_or_stop(
    events: list[tuple[str, int]],
) -> None:
    """Ticking at >= 1 kHz, the gap between the last forwarded command or STOP and now never
    exceeds stale_after + stop_repeat (+ one tick)."""
    fw, now = lk.Forwarder(), 0
    last_out = 0
    for kind, dt in events:
        for _ in range(dt // MS):
            now += MS
            fw, stop = lk.on_tick(fw, now, P)
            if stop:
                last_out = now
            assert now - last_out <= (P.stale_after_s + P.stop_repeat_s) * 1e9 + MS
        if kind == "cmd":
            fw, ok = lk.on_command(fw, now, now + 50 * MS, now, params=P)
            assert ok
            last_out = now
        elif kind == "late":
            fw, ok = lk.on_command(fw, now, now - 1, now, params=P)
            assert not ok


def test_next_tick_ns_points_at_the_stop_time() -> None:
    fw, _ = lk.on_command(lk.Forwarder(), 0, 10**12, now_ns=0, params=P)
    due = lk.next_tick_ns(fw, 10 * MS, P)
    assert not lk.on_tick(fw, due - 1, P)[1]
    fw, stop = lk.on_tick(fw, due, P)
    assert stop
    due2 = lk.next_tick_ns(fw, due, P)
    assert due2 == due + 100 * MS
    assert lk.on_tick(fw, due2, P)[1]


def test_link_happy_path() -> None:
    link = sv.Link()
    assert sv.should_open(link, 0)
    link = sv.on_opened(link, 0)
    assert link.phase is sv.Phase.STARTING and not sv.should_open(link, 0)
    link = lk.on_ready(link, 1_200 * MS, PROTOCOL_VERSION)
    assert link.phase is sv.Phase.RUNNING and link.failures == 0
    link = sv.on_rx(link, 1_600 * MS)
    assert lk.on_check(link, 2_100 * MS, P).phase is sv.Phase.RUNNING
    assert lk.on_check(link, 2_100 * MS + 1, P).phase is sv.Phase.LOST


def test_ready_timeout_and_version_mismatch_lose_the_link() -> None:
    link = sv.on_opened(sv.Link(), 0)
    assert lk.on_check(link, 3_000 * MS, P).phase is sv.Phase.STARTING
    lost = lk.on_check(link, 3_000 * MS + 1, P)
    assert lost.phase is sv.Phase.LOST and "READY" in lost.reason
    bad = lk.on_ready(link, 10, PROTOCOL_VERSION + 1)
    assert bad.phase is sv.Phase.LOST and "protocol" in bad.reason


def test_exponential_backoff_capped_and_reset_by_ready() -> None:
    link, now, delays = sv.Link(), 0, []
    for _ in range(7):
        link = sv.on_open_failed(link, now, P.backoff, "no such port")
        delays.append((link.retry_at_ns - now) / 1e9)
        assert not sv.should_open(link, link.retry_at_ns - 1)
        now = link.retry_at_ns
        assert sv.should_open(link, now)
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0]
    link = lk.on_ready(sv.on_opened(link, now), now, PROTOCOL_VERSION)
    link = sv.on_closed(sv.on_lost(link, now, "EIO"), now, P.backoff)
    assert link.phase is sv.Phase.RECONNECTING and link.retry_at_ns - now == 500 * MS
    assert link.reconnects == 1


def test_io_error_only_counts_once() -> None:
    link = lk.on_ready(sv.on_opened(sv.Link(), 0), 0, PROTOCOL_VERSION)
    link = sv.on_lost(link, 1, "a")
    assert sv.on_lost(link, 2, "b") == link


def test_bad_params_rejected() -> None:
    with pytest.raises(lk.ParamsError):
        lk.LinkParams(stale_after_s=0)
    with pytest.raises(lk.ParamsError):
        lk.LinkParams(backoff_initial_s=2, backoff_max_s=1)
