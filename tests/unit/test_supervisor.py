"""The shared device-link supervisor: back-off delays, cap, reset on success, phases."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services import supervisor as sv

MS = 1_000_000
B = sv.Backoff(initial_s=0.5, max_s=8.0)


def test_delays_double_from_initial_to_the_cap() -> None:
    assert [B.delay_s(n) for n in range(1, 8)] == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0]
    assert B.delay_s(10**6) == 8.0  # no overflow however long the device stays away


@given(st.integers(min_value=1, max_value=10_000))
def test_delay_is_never_above_the_cap_nor_below_initial(failures: int) -> None:
    assert 0.5 <= B.delay_s(failures) <= 8.0


def test_non_positive_limits_rejected() -> None:
    with pytest.raises(sv.BackoffError):
        sv.Backoff(0.0, 1.0)
    with pytest.raises(ValueError):
        sv.Backoff(0.5, -1.0)


def test_failed_opens_back_off_and_running_resets() -> None:
    link, now, delays = sv.Link(), 0, []
    assert sv.should_open(link, 0)
    for _ in range(5):
        link = sv.on_open_failed(link, now, B, "no such port")
        delays.append((link.retry_at_ns - now) / 1e9)
        assert not sv.should_open(link, link.retry_at_ns - 1)
        assert sv.retry_in_s(link, now) == delays[-1]
        now = link.retry_at_ns
        assert sv.should_open(link, now) and sv.retry_in_s(link, now) == 0.0
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0]
    assert link.phase is sv.Phase.RECONNECTING and link.reason == "no such port"
    link = sv.on_running(sv.on_opened(link, now), now)
    assert link.failures == 0 and link.reason == "" and sv.DEVICE_STATE[link.phase] == "ok"
    link = sv.on_closed(sv.on_lost(link, now, "EIO"), now, B)
    assert link.retry_at_ns - now == 500 * MS  # the back-off started over
    assert link.reconnects == 1 and link.reason == "EIO"


def test_a_link_that_never_runs_keeps_backing_off() -> None:
    link = sv.Link()
    for _ in range(3):
        link = sv.on_closed(sv.on_lost(sv.on_opened(link, 0), 0, "no handshake"), 0, B)
    assert link.failures == 3 and link.retry_at_ns == 2_000 * MS and link.reconnects == 3


def test_loss_counts_once_and_close_may_say_why_anew() -> None:
    link = sv.on_running(sv.on_opened(sv.Link(), 0), 0)
    lost = sv.on_lost(link, 1, "a")
    assert lost.phase is sv.Phase.LOST and sv.DEVICE_STATE[lost.phase] == "fault"
    assert sv.on_lost(lost, 2, "b") == lost  # the same fault seen twice is one loss
    closed = sv.on_closed(lost, 3, B, reason="camera lost")
    assert closed.reason == "camera lost" and sv.on_lost(closed, 4, "c") == closed


def test_signs_of_life_refresh_the_silence_timer() -> None:
    link = sv.on_opened(sv.Link(), 10)
    assert link.phase is sv.Phase.STARTING and link.last_rx_ns == 10
    assert sv.on_rx(link, 25).last_rx_ns == 25
    assert sv.retry_in_s(link, 0) == 0.0  # not reconnecting: nothing to wait for
