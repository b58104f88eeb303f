"""When a stamped message may still be acted on: one rule for every consumer.

A header's ``stamp_ns`` is Unix time taken where the data was measured (schemas/messages.py).
A consumer compares it with its own clock and acts only when the message is

* not older than ``max_age_s`` (a late command must never move the robot), and
* not stamped more than ``clock_tolerance_s`` ahead of the consumer's clock: such a stamp is
  a wrong clock or a replay into a live prefix, and its age would read as zero until the
  clock caught up, so it could never go stale.

The tolerance is what the two hosts' clocks may disagree by (docs/reliability.md, "Clocks"):
with chrony on one LAN they agree to well under a millisecond, so 50 ms is a wide margin that
still lets no command live more than ``max_age_s + clock_tolerance_s`` by the leader's clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

NS_PER_S = 1_000_000_000
DEFAULT_CLOCK_TOLERANCE_S = 0.05


class Verdict(StrEnum):
    """What a consumer may do with one stamped message."""

    FRESH = "fresh"
    STALE = "stale"
    FUTURE = "future"


@dataclass(frozen=True, slots=True)
class Freshness:
    """The age bound and the clock tolerance of one consumer [s]."""

    max_age_s: float
    clock_tolerance_s: float = DEFAULT_CLOCK_TOLERANCE_S

    def __post_init__(self) -> None:
        if not (self.max_age_s > 0 and self.clock_tolerance_s >= 0):
            raise ValueError(f"max_age_s must be > 0 and clock_tolerance_s >= 0: {self}")

    def judge(self, stamp_ns: int, now_ns: int) -> Verdict:
        """Fresh, stale (older than ``max_age_s``) or from the future (beyond the tolerance)."""
        age_ns = now_ns - stamp_ns
        if age_ns > self.max_age_s * NS_PER_S:
            return Verdict.STALE
        if -age_ns > self.clock_tolerance_s * NS_PER_S:
            return Verdict.FUTURE
        return Verdict.FRESH

    def is_fresh(self, stamp_ns: int, now_ns: int) -> bool:
        return self.judge(stamp_ns, now_ns) is Verdict.FRESH
