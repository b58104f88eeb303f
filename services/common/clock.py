"""The one place shells read the wall clock.

Stamps cross process (and host) boundaries, so they are Unix-epoch nanoseconds rather than a
process-local monotonic clock. Cores never call this: time reaches them as an argument.
"""

from __future__ import annotations

import time


def now_ns() -> int:
    """Current Unix time [ns]."""
    return time.time_ns()


def age_s(stamp_ns: int, now: int | None = None) -> float:
    """Seconds from ``stamp_ns`` to ``now`` (default: the current time); never negative."""
    return max(0.0, ((now_ns() if now is None else now) - stamp_ns) / 1e9)
