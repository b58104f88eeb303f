"""Estimation-quality figures of one estimator method over campaign sessions.

Definitions, at the session's period (behaviors as codes of ``behavior_map.BEHAVIORS``):

- harmful: move or avoid_during_movement while operate_arm is intended; operate_arm or
  avoid_during_arm_operation while move is intended;
- a burst is *suppressed* when no sample from its start to 1 s after its end is harmful;
- follow delay of a genuine change into move or operate_arm: from the change's first sample
  to the first sample from which the behavior (avoid variants included) equals the new
  intention for 1 s, within the new segment; ``None`` when that never happens. Changes into
  stop are not scored (see ``campaign``);
- avoid engagement: in each obstacle run, the distance [m] at the first avoid_* sample, or
  ``None`` when avoid never engages;
- misoperation episodes (``EpisodeTracker``): how many close, and how many of those overlap
  a burst's scoring window (the rest are history overriding a genuine change).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from services.intention.behavior_map import (
    AVOID_DURING_ARM_OPERATION,
    AVOID_DURING_MOVEMENT,
    MOVE,
    OPERATE_ARM,
    STOP,
)
from services.intention.estimator import BatchEstimator, BatchInputs, EpisodeTracker
from services.intention.params import EstimatorParams
from tools.quality.campaign import Burst, Session

CodeArray = npt.NDArray[np.uint8]
BoolArray = npt.NDArray[np.bool_]
SETTLE_S = 1.0  # after a burst's end, and the hold that counts as "following"


class MetricsError(ValueError):
    """Base of the errors of this module."""


class BehaviorLengthError(MetricsError):
    """A behavior array whose length differs from the session's."""


@dataclass(frozen=True, slots=True)
class BurstOutcome:
    """One burst as scored."""

    length_s: float
    since_change_s: float
    kind: str
    suppressed: bool


@dataclass(frozen=True, slots=True)
class AvoidOutcome:
    """One obstacle run as scored: distance at the first avoid sample [m] or None."""

    kind: str
    distance_m: float | None


@dataclass(frozen=True, slots=True)
class FollowOutcome:
    """One genuine change as scored: from and to which intention, delay [s] or None."""

    previous: int
    intention: int
    delay_s: float | None


@dataclass(slots=True)
class MethodScore:
    """Everything measured for one method, accumulated over sessions."""

    bursts: list[BurstOutcome] = field(default_factory=list)
    follows: list[FollowOutcome] = field(default_factory=list)
    avoid: list[AvoidOutcome] = field(default_factory=list)
    episodes: int = 0
    episodes_on_bursts: int = 0

    def extend(self, other: MethodScore) -> None:
        """Add another score's events to this one."""
        self.bursts.extend(other.bursts)
        self.follows.extend(other.follows)
        self.avoid.extend(other.avoid)
        self.episodes += other.episodes
        self.episodes_on_bursts += other.episodes_on_bursts

    def suppression(self, min_s: float = 0.0, max_s: float = float("inf")) -> tuple[int, int]:
        """(suppressed, total) over bursts with min_s <= length <= max_s."""
        chosen = [b for b in self.bursts if min_s - 1e-9 <= b.length_s <= max_s + 1e-9]
        return sum(b.suppressed for b in chosen), len(chosen)

    def follow_quantile(self, q: float, driving_only: bool = False) -> float:
        """Quantile of follow delay [s]; never-followed changes count as infinite.

        ``driving_only`` keeps the changes between move and operate arm (not out of stop).
        """
        chosen = [f for f in self.follows if not driving_only or f.previous != STOP]
        if not chosen:
            return float("nan")
        values = np.array([np.inf if f.delay_s is None else f.delay_s for f in chosen])
        return float(np.quantile(values, q, method="inverted_cdf"))

    def not_followed(self) -> int:
        """Changes after which the new behavior never held for 1 s in the segment."""
        return sum(f.delay_s is None for f in self.follows)


def harmful(behavior: CodeArray, intention: CodeArray) -> BoolArray:
    """Per sample: the behavior drives the wrong part of the robot for the intention."""
    moving = (behavior == MOVE) | (behavior == AVOID_DURING_MOVEMENT)
    arm = (behavior == OPERATE_ARM) | (behavior == AVOID_DURING_ARM_OPERATION)
    result: BoolArray = ((intention == OPERATE_ARM) & moving) | ((intention == MOVE) & arm)
    return result


def _base(behavior: CodeArray) -> CodeArray:
    """Avoid variants folded onto their driving behavior (MOVE + 1, OPERATE_ARM + 1)."""
    folded: CodeArray = np.where(
        (behavior == AVOID_DURING_MOVEMENT) | (behavior == AVOID_DURING_ARM_OPERATION),
        behavior - 1,
        behavior,
    ).astype(np.uint8)
    return folded


def follow_delay_s(
    behavior: CodeArray, index: int, end: int, intention: int, period_s: float
) -> float | None:
    """Delay until ``intention`` holds for 1 s within [index, end), or None."""
    hold = round(SETTLE_S / period_s)
    matches = _base(behavior[index:end]) == intention
    if matches.shape[0] < hold:
        return None
    runs = np.convolve(matches.astype(np.int32), np.ones(hold, dtype=np.int32), mode="valid")
    found = np.flatnonzero(runs == hold)
    return None if found.shape[0] == 0 else float(found[0]) * period_s


def burst_suppressed(harm: BoolArray, burst: Burst, period_s: float) -> bool:
    """No harmful sample from the burst start to 1 s after its end."""
    return not bool(harm[burst.start : burst.end + round(SETTLE_S / period_s)].any())


def _avoid_distance(session: Session, behavior: CodeArray, start: int, end: int) -> float | None:
    avoiding = (behavior[start:end] == AVOID_DURING_MOVEMENT) | (
        behavior[start:end] == AVOID_DURING_ARM_OPERATION
    )
    hits = np.flatnonzero(avoiding)
    distance = session.inputs.distance_m
    return None if hits.shape[0] == 0 else float(distance[start + int(hits[0])])


def _episodes(session: Session, raw: CodeArray, kept: CodeArray) -> tuple[int, int]:
    tracker = EpisodeTracker()
    closed = tracker.update_batch(session.stamps_ns, raw, kept)
    settle_ns = round(SETTLE_S * 1e9)
    period_ns = round(session.period_s * 1e9)
    windows = [(b.start * period_ns, b.end * period_ns + settle_ns) for b in session.bursts]
    on_bursts = sum(any(ep.start_ns < hi and ep.end_ns > lo for lo, hi in windows) for ep in closed)
    return len(closed), on_bursts


def score_session(session: Session, behavior: CodeArray, raw: CodeArray) -> MethodScore:
    """Score one session's behaviors (and raw behaviors, for the episodes)."""
    if behavior.shape != (len(session),):
        raise BehaviorLengthError(f"behavior has shape {behavior.shape}, not ({len(session)},)")
    period = session.period_s
    harm = harmful(behavior, session.intention)
    score = MethodScore()
    for burst in session.bursts:
        score.bursts.append(
            BurstOutcome(
                burst.length_s(period),
                burst.since_change_s,
                burst.kind,
                burst_suppressed(harm, burst, period),
            )
        )
    for change in session.changes:
        if change.intention in (MOVE, OPERATE_ARM):
            delay = follow_delay_s(behavior, change.index, change.end, change.intention, period)
            score.follows.append(FollowOutcome(change.previous, change.intention, delay))
    for run in session.obstacles:
        distance_m = _avoid_distance(session, behavior, run.start, run.end)
        score.avoid.append(AvoidOutcome(run.kind, distance_m))
    score.episodes, score.episodes_on_bursts = _episodes(session, raw, behavior)
    return score


def _part(inputs: BatchInputs, start: int, end: int) -> BatchInputs:
    return BatchInputs(
        *(getattr(inputs, f.name)[start:end] for f in dataclasses.fields(BatchInputs))
    )


def estimate_session(params: EstimatorParams, session: Session) -> tuple[CodeArray, CodeArray]:
    """(behavior, raw behavior) of a fresh BatchEstimator with ``params`` over ``session``.

    Stale samples (``session.stale``) are what the live service makes of them: a stop, raw
    stop too, and the history restarts from zeros at the next fresh sample.
    """
    estimator = BatchEstimator(params)
    stale = session.stale
    if stale is None or not stale.any():
        result = estimator.run(session.inputs)
        return result.behavior, result.raw_behavior
    behavior = np.full(len(session), STOP, dtype=np.uint8)
    raw = behavior.copy()
    edges = np.flatnonzero(np.diff(np.concatenate(([True], stale, [True])).astype(np.int8)))
    for start, end in zip(edges[::2], edges[1::2], strict=True):
        estimator.reset()
        part = estimator.run(_part(session.inputs, int(start), int(end)))
        behavior[start:end] = part.behavior
        raw[start:end] = part.raw_behavior
    return behavior, raw


def score_method(params: EstimatorParams, sessions: Iterable[Session]) -> MethodScore:
    """Run every session through a fresh BatchEstimator with ``params`` and score it."""
    total = MethodScore()
    for session in sessions:
        behavior, raw = estimate_session(params, session)
        total.extend(score_session(session, behavior, raw))
    return total


def avoid_comparison(
    method: Sequence[AvoidOutcome], reference: Sequence[AvoidOutcome]
) -> tuple[int, int, float]:
    """(runs where avoid engaged later than the reference, runs, median distance lost [m]).

    Later means at a smaller distance, or never where the reference engaged; distance lost
    is reference minus method distance (a never-engaging method loses the whole distance).
    """
    later = 0
    lost: list[float] = []
    for mine, ref in zip(method, reference, strict=True):
        if ref.distance_m is None:
            continue
        mine_m = 0.0 if mine.distance_m is None else mine.distance_m
        if mine.distance_m is None or mine_m < ref.distance_m - 1e-12:
            later += 1
        lost.append(ref.distance_m - mine_m)
    median = float(np.median(lost)) if lost else 0.0
    return later, len(lost), median
