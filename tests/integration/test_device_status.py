"""The kit's DeviceStatus publisher on a loopback bus: change-only, periodic, cut to the schema."""

from __future__ import annotations

from collections.abc import Callable

from schemas.messages import DeviceStatus
from schemas.topics import FOLLOWER_LINK
from services.common.bus import Bus
from services.common.device_status import DETAIL_MAX, DEVICE_MAX, StatusPublisher
from tests.helpers import wait_for


def test_statuses_change_repeat_and_fit_the_schema(make_bus: Callable[[str], Bus]) -> None:
    listener = make_bus("listener").subscribe(FOLLOWER_LINK)
    status = StatusPublisher(make_bus("gateway"), FOLLOWER_LINK, "socket://" + "h" * 300, 1.0)
    seen: list[DeviceStatus] = []
    start_seq = -1

    def started() -> bool:  # the first puts may go out before the route is up
        nonlocal start_seq
        start_seq = status.put("starting", now=1_000).header.seq
        seen.extend(r.msg for r in listener.poll())
        return bool(seen)

    assert status.due(0)
    wait_for(started, timeout_s=10.0, period_s=0.05)
    assert status.change("starting", "", now=2_000) is False  # nothing new: nothing sent
    assert status.change("fault", "x" * 2000, {"reconnects": 1}, now=3_000) is True
    assert not status.due(3_000 + 999_999_999) and status.due(1_000_003_000)
    status.repeat({"reconnects": 2}, now=1_000_003_000)

    def after_start() -> list[DeviceStatus]:
        seen.extend(r.msg for r in listener.poll())
        later = [m for m in seen if m.header.seq > start_seq]
        return later if len(later) >= 2 else []

    fault, again = wait_for(after_start)
    assert (fault.state, again.state) == ("fault", "fault")
    assert (fault.header.seq, again.header.seq) == (start_seq + 1, start_seq + 2)
    assert len(fault.device) == DEVICE_MAX and len(fault.detail) == DETAIL_MAX
    assert again.detail == fault.detail and again.counters == {"reconnects": 2}
