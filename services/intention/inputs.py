"""Turning the latest bus messages into one estimator sample, or a reason to stop.

Pure: messages and the current time come in, an :class:`EstimatorInputs` (or ``None`` with
the reason) goes out. Every input must be present, valid and younger than ``max_age_s``;
otherwise the estimate is a stop and never uses stale data. Two more stops, for safety
(docs/reliability.md):

* an input stamped more than ``clock_tolerance_s`` *ahead* of now: its age would read as
  zero until the clock caught up (a wrong clock, or a replay into a live prefix), so it
  could not go stale (the rule every consumer applies: schemas/freshness.py);
* a force sample flagged ``over_rated_load``: beyond the sensor's rated range the reading
  no longer measures the operator's push (saturation at ±32000 counts, SPEC113 §6.1), and
  such a load on the grip means something other than operating is going on.

A sensor that freezes (the same counts repeated, fresh stamps) is not stale by age.
:class:`FreezeWatch` measures how long the force values have stayed bit-identical; a shell
passes that duration to :func:`gather` as ``unchanged_s`` with a ``frozen_after_s`` limit.
A real sensor's noise changes the low count bits between samples, but the simulated sensor
without noise repeats exactly, so the limit is off (None) unless configured.
"""

from __future__ import annotations

from dataclasses import dataclass

from schemas.freshness import DEFAULT_CLOCK_TOLERANCE_S, Freshness, Verdict
from schemas.messages import ForceSample, ObstacleState, StepLength
from services.intention.estimator import EstimatorInputs


@dataclass(frozen=True, slots=True)
class Gathered:
    """The sample to estimate from (None when stale) and what it was built from."""

    inputs: EstimatorInputs | None
    stale_reason: str
    force_stamp_ns: int | None
    step_length_stamp_ns: int | None
    obstacle_stamp_ns: int | None
    oldest_input_age_s: float | None


def _age_s(stamp_ns: int, now_ns: int) -> float:
    return max(0.0, (now_ns - stamp_ns) / 1e9)


@dataclass(frozen=True, slots=True)
class FreezeWatch:
    """How long the six force/moment values have been bit-identical (a frozen sensor).

    ``since_ns`` is the stamp of the first sample showing the current values; a sample
    whose values differ restarts it. Feed every force sample, or at least the latest one
    of each estimate period: a sensor that changes and changes back between two looks is
    not frozen, and is missed only in that harmless direction.
    """

    values: tuple[float, ...] | None = None
    since_ns: int = 0

    def update(self, force: ForceSample | None) -> FreezeWatch:
        if force is None:
            return self
        values = (force.fx_n, force.fy_n, force.fz_n, force.mx_nm, force.my_nm, force.mz_nm)
        if values == self.values:
            return self
        return FreezeWatch(values, force.header.stamp_ns)

    def unchanged_s(self, force: ForceSample | None) -> float:
        """Seconds the values of ``force`` (the latest sample) have not changed."""
        if force is None or self.values is None:
            return 0.0
        return _age_s(self.since_ns, force.header.stamp_ns)


def _timing_problem(name: str, stamp_ns: int, now_ns: int, freshness: Freshness) -> str:
    verdict = freshness.judge(stamp_ns, now_ns)
    if verdict is Verdict.STALE:
        age = _age_s(stamp_ns, now_ns)
        return f"{name}: {age:.2f} s old (limit {freshness.max_age_s:.2f} s)"
    if verdict is Verdict.FUTURE:
        return f"{name}: stamped {(stamp_ns - now_ns) / 1e9:.3f} s in the future"
    return ""


def _force_problem(force: ForceSample, unchanged_s: float, frozen_after_s: float | None) -> str:
    if not force.valid:
        return "force: sensor reports an error"
    if force.status.over_rated_load:
        return "force: load beyond the sensor's rating"
    if frozen_after_s is not None and unchanged_s > frozen_after_s:
        return f"force: values unchanged for {unchanged_s:.2f} s (frozen sensor?)"
    return ""


def _problem(
    force: ForceSample | None,
    step: StepLength | None,
    obstacle: ObstacleState | None,
    now_ns: int,
    freshness: Freshness,
    unchanged_s: float = 0.0,
    frozen_after_s: float | None = None,
) -> str:
    """Empty when every input is usable, else the first reason it is not."""
    named = (("force", force), ("step_length", step), ("obstacle", obstacle))
    for name, msg in named:
        if msg is None:
            return f"{name}: none received"
        timing = _timing_problem(name, msg.header.stamp_ns, now_ns, freshness)
        if timing:
            return timing
    assert force is not None and step is not None
    force_reason = _force_problem(force, unchanged_s, frozen_after_s)
    if force_reason:
        return force_reason
    if not step.valid or step.step_length_mm is None:
        return f"step_length: {step.markers_found} of 2 markers found"
    return ""


def gather(
    force: ForceSample | None,
    step: StepLength | None,
    obstacle: ObstacleState | None,
    now_ns: int,
    max_age_s: float,
    *,
    unchanged_s: float = 0.0,
    frozen_after_s: float | None = None,
    clock_tolerance_s: float = DEFAULT_CLOCK_TOLERANCE_S,
) -> Gathered:
    """Combine the newest messages into a sample taken at ``now_ns``.

    ``unchanged_s`` is how long the force values have been identical
    (:meth:`FreezeWatch.unchanged_s`); beyond ``frozen_after_s`` (None: never) it is a stop.
    """
    stamps = [m.header.stamp_ns for m in (force, step, obstacle) if m is not None]
    oldest = _age_s(min(stamps), now_ns) if stamps else None
    freshness = Freshness(max_age_s, clock_tolerance_s)
    reason = _problem(force, step, obstacle, now_ns, freshness, unchanged_s, frozen_after_s)
    inputs = None
    if not reason:
        assert force is not None and step is not None and obstacle is not None
        assert step.step_length_mm is not None
        inputs = EstimatorInputs(
            fx_n=force.fx_n,
            fy_n=force.fy_n,
            fz_n=force.fz_n,
            step_length_mm=step.step_length_mm,
            obstacles=tuple((s.distance_m, s.approach_velocity_mps) for s in obstacle.sensors),
        )
    return Gathered(
        inputs=inputs,
        stale_reason=reason,
        force_stamp_ns=None if force is None else force.header.stamp_ns,
        step_length_stamp_ns=None if step is None else step.header.stamp_ns,
        obstacle_stamp_ns=None if obstacle is None else obstacle.header.stamp_ns,
        oldest_input_age_s=oldest,
    )
