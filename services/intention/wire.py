"""The messages the estimator's results become, live (service.py) and offline (tools/estimate).

Both paths publish the same fields, so a re-estimated recording compares message by message
with the live one; only the header differs (the live publisher's sequence and source, or the
offline tool's). Non-finite indices (a stale stop carries NaN) go on the wire as null.
"""

from __future__ import annotations

import math

from schemas.messages import Header, IntentionEstimate, MisoperationEpisode
from services.intention.estimator import Episode, EstimateResult
from services.intention.inputs import Gathered


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def estimate_message(header: Header, result: EstimateResult, used: Gathered) -> IntentionEstimate:
    """The IntentionEstimate for ``result``, estimated from the inputs ``used``."""
    return IntentionEstimate(
        header=header,
        movement=_finite(result.movement),
        arm=_finite(result.arm),
        risk=_finite(result.risk),
        movement_corrected=_finite(result.movement_corrected),
        arm_corrected=_finite(result.arm_corrected),
        risk_corrected=_finite(result.risk_corrected),
        behavior=result.behavior,
        raw_behavior=result.raw_behavior,
        stale=result.stale,
        stale_reason=used.stale_reason,
        force_stamp_ns=used.force_stamp_ns,
        step_length_stamp_ns=used.step_length_stamp_ns,
        obstacle_stamp_ns=used.obstacle_stamp_ns,
        oldest_input_age_s=used.oldest_input_age_s,
    )


def episode_message(header: Header, episode: Episode) -> MisoperationEpisode:
    """The MisoperationEpisode published when ``episode`` closes."""
    return MisoperationEpisode(
        header=header,
        start_stamp_ns=episode.start_ns,
        end_stamp_ns=episode.end_ns,
        duration_s=episode.duration_s,
        raw_behavior=episode.raw_behavior,
        kept_behavior=episode.kept_behavior,
        samples=episode.samples,
    )
