"""Obstacle distance and approach velocity from successive ToF readings (pure, no clock).

Each of the four VL53L0X sensors reports ``range_mm`` and ``range_status`` in every TELEMETRY
frame, stamped with the follower's ``uptime_ms`` (u32, wraps). Per sensor:

* A reading is a distance only if ``status == 0`` and ``range_mm < 8190``; 8190/8191 are the
  VL53L0X's out-of-range codes, 65535 a driver timeout (docs/sources.md §2). Anything
  else means "no obstacle": ``distance_m = None``, velocity 0, and that sensor's history is
  cleared, so a later target never inherits a slope from an earlier one.
* The approach velocity [m/s], positive when closing, is minus the least-squares slope of
  distance over the samples of the last ``window_s`` (default 0.25 s). A least-squares slope
  over a window W weights every sample and lags the true rate by about W/2 (0.125 s), the
  filter's effective time constant. Why not a raw difference: at 33 ms per ranging and a
  4–7 % standard deviation (ST datasheet Table 12), a two-point derivative at 1 m has a noise of
  about 2 m/s; the slope over ~8 samples in 0.25 s brings that to roughly 0.2–0.3 m/s.
* With fewer than ``min_samples`` samples in the window (at least 2) the velocity is 0.0:
  one or two readings are no evidence of motion, and the estimator needs a number.
* A gap longer than ``max_gap_s`` between frames (or the follower's uptime going backwards,
  i.e. a reboot) restarts every sensor's history.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from services.gateway.protocol import RANGE_OUT_OF_RANGE_MM, SENSOR_POSITIONS

UPTIME_MODULUS_MS = 1 << 32


class ObstacleError(Exception):
    """Base of this module's errors."""


class ReadingShapeError(ObstacleError):
    """The number of ranges and statuses does not match the sensors being tracked."""


@dataclass(frozen=True, slots=True)
class ObstacleParams:
    """Filter settings (see the module docstring)."""

    window_s: float = 0.25
    max_gap_s: float = 0.5
    max_samples: int = 32  # bound on history per sensor, whatever the telemetry rate
    # Velocity is reported as 0 until the window holds this many samples: a target just
    # entering range (or flickering at the 2 m edge) gives a slope from two noisy points.
    min_samples: int = 2


@dataclass(frozen=True, slots=True)
class SensorEstimate:
    """One sensor's output: ``distance_m`` None means nothing in range."""

    position: str
    distance_m: float | None
    approach_velocity_mps: float


@dataclass(frozen=True, slots=True)
class ObstacleTracker:
    """Explicit filter state: the follower time and each sensor's recent (t_s, distance_m)."""

    last_uptime_ms: int | None = None
    time_s: float = 0.0
    history: tuple[tuple[tuple[float, float], ...], ...] = field(
        default_factory=lambda: tuple(() for _ in SENSOR_POSITIONS)
    )


def is_valid_range(range_mm: int, status: int) -> bool:
    """True when a reading is a real distance (status 0 and below the 8190 code)."""
    return status == 0 and 0 <= range_mm < RANGE_OUT_OF_RANGE_MM


def uptime_delta_ms(new_ms: int, old_ms: int) -> int:
    """``new - old`` modulo 2**32, signed: negative means the follower clock went back."""
    d = (new_ms - old_ms) % UPTIME_MODULUS_MS
    return d - UPTIME_MODULUS_MS if d >= UPTIME_MODULUS_MS // 2 else d


def slope(samples: tuple[tuple[float, float], ...]) -> float:
    """Least-squares slope d(distance)/dt [m/s] of (t_s, distance_m) samples; 0 if < 2."""
    n = len(samples)
    if n < 2:
        return 0.0
    mean_t = sum(t for t, _ in samples) / n
    mean_d = sum(d for _, d in samples) / n
    var_t = sum((t - mean_t) ** 2 for t, _ in samples)
    if var_t <= 0.0:
        return 0.0
    return sum((t - mean_t) * (d - mean_d) for t, d in samples) / var_t


def _advance_time(
    tracker: ObstacleTracker, uptime_ms: int, params: ObstacleParams
) -> tuple[float, bool]:
    """Follower time [s] of this frame and whether the histories must restart."""
    if tracker.last_uptime_ms is None:
        return 0.0, True
    dt_s = uptime_delta_ms(uptime_ms, tracker.last_uptime_ms) / 1000.0
    if dt_s < 0.0 or dt_s > params.max_gap_s:
        return tracker.time_s, True
    return tracker.time_s + dt_s, False


def _sensor_step(
    history: tuple[tuple[float, float], ...],
    t_s: float,
    range_mm: int,
    status: int,
    params: ObstacleParams,
) -> tuple[tuple[tuple[float, float], ...], float | None, float]:
    if not is_valid_range(range_mm, status):
        return (), None, 0.0
    distance_m = range_mm / 1000.0
    kept = tuple(s for s in history if t_s - s[0] < params.window_s)
    kept = (*kept, (t_s, distance_m))[-params.max_samples :]
    velocity = -slope(kept) if len(kept) >= params.min_samples else 0.0
    return kept, distance_m, velocity


def update(
    tracker: ObstacleTracker,
    ranges_mm: tuple[int, ...],
    statuses: tuple[int, ...],
    uptime_ms: int,
    params: ObstacleParams,
) -> tuple[ObstacleTracker, tuple[SensorEstimate, ...]]:
    """Fold one telemetry reading into the tracker; return the new state and the estimates.

    A frame with the same ``uptime_ms`` as the previous one re-reports that instant: its
    reading replaces the earlier sample at that time instead of adding a second one.
    """
    n = len(SENSOR_POSITIONS)
    if len(ranges_mm) != n or len(statuses) != n:
        raise ReadingShapeError(f"need {n} ranges and statuses, got {len(ranges_mm)}")
    t_s, restart = _advance_time(tracker, uptime_ms, params)
    histories = tuple(() for _ in range(n)) if restart else tracker.history
    new_hist: list[tuple[tuple[float, float], ...]] = []
    out: list[SensorEstimate] = []
    for pos, hist, r, s in zip(SENSOR_POSITIONS, histories, ranges_mm, statuses, strict=True):
        if hist and hist[-1][0] == t_s and is_valid_range(r, s):
            hist = hist[:-1]  # same instant reported again: keep the newest reading only
        h, d, v = _sensor_step(hist, t_s, r, s, params)
        new_hist.append(h)
        out.append(SensorEstimate(pos, d, v))
    state = ObstacleTracker(last_uptime_ms=uptime_ms, time_s=t_s, history=tuple(new_hist))
    return state, tuple(out)
