"""Turning the latest bus messages into one estimator sample, or a reason to stop.

Pure: messages and the current time come in, an :class:`EstimatorInputs` (or ``None`` with
the reason) goes out. Every input must be present, valid and younger than ``max_age_s``;
otherwise the estimate is a stop and never uses stale data.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _problem(
    force: ForceSample | None,
    step: StepLength | None,
    obstacle: ObstacleState | None,
    now_ns: int,
    max_age_s: float,
) -> str:
    """Empty when every input is usable, else the first reason it is not."""
    named = (("force", force), ("step_length", step), ("obstacle", obstacle))
    for name, msg in named:
        if msg is None:
            return f"{name}: none received"
        age = _age_s(msg.header.stamp_ns, now_ns)
        if age > max_age_s:
            return f"{name}: {age:.2f} s old (limit {max_age_s:.2f} s)"
    assert force is not None and step is not None
    if not force.valid:
        return "force: sensor reports an error"
    if not step.valid or step.step_length_mm is None:
        return f"step_length: {step.markers_found} of 2 markers found"
    return ""


def gather(
    force: ForceSample | None,
    step: StepLength | None,
    obstacle: ObstacleState | None,
    now_ns: int,
    max_age_s: float,
) -> Gathered:
    """Combine the newest messages into a sample taken at ``now_ns``."""
    stamps = [m.header.stamp_ns for m in (force, step, obstacle) if m is not None]
    oldest = _age_s(min(stamps), now_ns) if stamps else None
    reason = _problem(force, step, obstacle, now_ns, max_age_s)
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
