"""One DeviceStatus publisher for every device driver (follower link, force sensor, camera).

It remembers the last state and detail, so a driver can republish them every period or only
on a change, and cuts ``device`` and ``detail`` to the lengths the schema allows: those are
read from :class:`~schemas.messages.DeviceStatus`'s own fields, so the wire contract stays
their one home (a longer port URL or error text must never make the message invalid).
"""

from __future__ import annotations

from collections.abc import Mapping

from schemas.messages import DeviceState, DeviceStatus
from schemas.topics import Topic
from services.common.bus import Bus, Publisher
from services.common.clock import now_ns


def max_length(field: str) -> int:
    """The ``max_length`` the schema gives a DeviceStatus string field."""
    for constraint in DeviceStatus.model_fields[field].metadata:
        limit = getattr(constraint, "max_length", None)  # pydantic's annotated_types.MaxLen
        if isinstance(limit, int):
            return limit
    raise KeyError(f"DeviceStatus.{field} has no max_length")


DEVICE_MAX = max_length("device")
DETAIL_MAX = max_length("detail")


class StatusPublisher:
    """Publishes one device's DeviceStatus; ``state``/``detail`` are what was last put."""

    def __init__(self, bus: Bus, topic: Topic[DeviceStatus], device: str, period_s: float) -> None:
        self.pub: Publisher[DeviceStatus] = bus.publisher(topic)
        self.device = device[:DEVICE_MAX]
        self.period_ns = round(period_s * 1e9)
        self.state: DeviceState = "starting"
        self.detail = ""
        self.last_ns: int | None = None  # when the last status went out

    def put(
        self,
        state: DeviceState,
        detail: str = "",
        counters: Mapping[str, int] | None = None,
        now: int | None = None,
    ) -> DeviceStatus:
        """Publish ``state`` with ``detail`` and the counters, now."""
        stamp = now_ns() if now is None else now
        self.state, self.detail, self.last_ns = state, detail, stamp
        msg = DeviceStatus(
            header=self.pub.header(stamp),
            device=self.device,
            state=state,
            detail=detail[:DETAIL_MAX],
            counters=dict(counters or {}),
        )
        self.pub.put(msg)
        return msg

    def change(
        self,
        state: DeviceState,
        detail: str = "",
        counters: Mapping[str, int] | None = None,
        now: int | None = None,
    ) -> bool:
        """Publish only if ``state`` or ``detail`` differs from the last put; True if it did."""
        if self.last_ns is not None and (state, detail) == (self.state, self.detail):
            return False
        self.put(state, detail, counters, now)
        return True

    def due(self, now: int) -> bool:
        """True when a period has passed since the last status (or none went out yet)."""
        return self.last_ns is None or now - self.last_ns >= self.period_ns

    def repeat(self, counters: Mapping[str, int] | None = None, now: int | None = None) -> None:
        """Republish the last state and detail with fresh counters."""
        self.put(self.state, self.detail, counters, now)
