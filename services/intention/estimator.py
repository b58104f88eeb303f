"""The operating-intention estimator: fuzzy indices, history, behavior map, misoperation.

One sample goes through

1. equation (1) for movement M, arm operation A and risk R (``fuzzy``); with several distance
   sensors R is evaluated per sensor and the most dangerous (the maximum) is used;
2. equation (2) for the corrected M', A', R' (``history``); with ``risk_history =
   "conservative"`` the map uses max(R, R') instead of R' (history may raise risk, never lower
   it: the paper's own Scenario-3 warning that history delays the response to risk). With
   ``method = "adaptive"`` the adaptive method (``adaptive``) corrects them instead;
3. the behavior map (``behavior_map``), on the corrected values (the behavior) and on the raw
   values (the raw behavior);
4. misoperation episodes: a maximal run of samples with the same (raw, kept) behavior pair,
   the two different, is one episode where history overrode the input (the paper's stated
   future work). It opens at the first such sample and closes at the first sample after it.

``LiveEstimator`` does this per sample for the live service; ``BatchEstimator`` does it on
arrays for files. Steps 1-3 are written once (``_Core``), over values that are floats for one
sample and arrays for many (see ``kind``): both carry their history across calls and give
bit-identical results by construction. What stays per path is the shape of the inputs (a
tuple of sensors with None for far, or 2-D arrays with inf) and of the results.
A missing distance (nothing in range) counts as far: beyond the VF peak, membership VF = 1.
Time arrives as ``stamp_ns`` arguments; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, NamedTuple

import numpy as np
import numpy.typing as npt

from schemas.messages import Behavior
from services.intention.adaptive import AdaptiveFilter
from services.intention.behavior_map import BEHAVIORS, STOP, BehaviorMap
from services.intention.fuzzy import (
    ARM_TABLE,
    MOVEMENT_TABLE,
    RISK_TABLE,
    Partition,
    Rules2,
    Rules3,
)
from services.intention.history import History
from services.intention.kind import MANY, ONE, CodeArray, Kind, X
from services.intention.kind import FloatArray as FloatArray  # re-exported for the tools
from services.intention.params import EstimatorParams

StampArray = npt.NDArray[np.int64]
# The estimate of one sample or of a chunk: M, A, R, M', A', R', then the behavior codes of
# the corrected and of the raw point (ints for one sample, code arrays for a chunk).
Estimate = tuple[X, X, X, X, X, X, Any, Any]


class EstimatorError(ValueError):
    """Base of the errors of this module."""


class BatchShapeError(EstimatorError):
    """Batch input arrays whose shapes do not agree."""


@dataclass(frozen=True, slots=True)
class EstimatorInputs:
    """One sample of operator and environment inputs.

    ``obstacles`` holds one ``(distance_m, approach_velocity_mps)`` pair per distance sensor;
    ``distance_m`` None means nothing in range (far). An empty tuple means no sensor sees
    anything: far, at 0 m/s.
    """

    fx_n: float
    fy_n: float
    fz_n: float
    step_length_mm: float
    obstacles: Sequence[tuple[float | None, float]] = ()

    def is_finite(self) -> bool:
        """True when every value is a finite number (None distances allowed)."""
        # One NaN or inf makes the sum non-finite; a finite sum that overflows to inf would
        # need |values| near 1e308, which no sensor produces, so rejecting it is harmless.
        total = self.fx_n + self.fy_n + self.fz_n + self.step_length_mm
        for distance_m, velocity_mps in self.obstacles:
            total += velocity_mps if distance_m is None else velocity_mps + distance_m
        return math.isfinite(total)


@dataclass(frozen=True, slots=True)
class Episode:
    """A stretch where history kept a behavior other than the one the inputs said."""

    start_ns: int
    end_ns: int
    samples: int
    raw_behavior: Behavior
    kept_behavior: Behavior

    @property
    def duration_s(self) -> float:
        """End minus start [s]."""
        return (self.end_ns - self.start_ns) / 1e9


class EstimateResult(NamedTuple):
    """The estimate for one sample (a NamedTuple: immutable and cheap to build per sample).

    Stale results carry NaN indices, ``behavior == raw_behavior == "stop"`` and
    ``stale=True``.
    """

    stamp_ns: int
    movement: float
    arm: float
    risk: float
    movement_corrected: float
    arm_corrected: float
    risk_corrected: float
    behavior: Behavior
    raw_behavior: Behavior
    stale: bool
    episode: Episode | None = None


@dataclass(frozen=True, slots=True)
class BatchInputs:
    """Consecutive samples as arrays of shape (N,); distance/velocity (N,) or (N, sensors).

    A far (nothing in range) distance is ``inf``.
    """

    fx_n: FloatArray
    fy_n: FloatArray
    fz_n: FloatArray
    step_length_mm: FloatArray
    distance_m: FloatArray
    velocity_mps: FloatArray

    def __len__(self) -> int:
        return int(self.fx_n.shape[0])


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Outputs of the batch path; behaviors as codes into ``BEHAVIORS``."""

    movement: FloatArray
    arm: FloatArray
    risk: FloatArray
    movement_corrected: FloatArray
    arm_corrected: FloatArray
    risk_corrected: FloatArray
    behavior: CodeArray
    raw_behavior: CodeArray

    def __len__(self) -> int:
        return int(self.movement.shape[0])


class _Core(Generic[X]):
    """Steps 1-3 compiled for one sample (floats) or for chunks (arrays), with the state."""

    def __init__(self, params: EstimatorParams, kind: Kind[X]) -> None:
        self.distance: Partition[X] = Partition(params.distance_peaks_m, kind)
        self.velocity: Partition[X] = Partition(params.velocity_peaks_mps, kind)
        self.force: Partition[X] = Partition(params.force_peaks_n, kind)
        self.step: Partition[X] = Partition(params.step_peaks_mm, kind)
        self.risk_rules: Rules2[X] = Rules2(RISK_TABLE, kind)
        self.movement_rules: Rules3[X] = Rules3(MOVEMENT_TABLE, kind)
        self.arm_rules: Rules3[X] = Rules3(ARM_TABLE, kind)
        self.map: BehaviorMap[X] = BehaviorMap(kind)
        self.kind: Kind[X] = kind
        self.movement: History[X] = History(params.history_length, params.gain_movement, kind)
        self.arm: History[X] = History(params.history_length, params.gain_arm, kind)
        self.risk: History[X] = History(params.history_length, params.gain_risk, kind)
        self.history = params.use_history
        self.conservative = params.risk_history == "conservative"
        self.adaptive = (
            AdaptiveFilter(
                params.adaptive, params.gain_movement, params.gain_arm, params.history_length
            )
            if params.method == "adaptive"
            else None
        )

    def most_dangerous(self, sensors: Iterable[tuple[X, X]]) -> X:
        """Equation (1) for R per (distance, velocity) sensor (at least one): their maximum."""
        infer, distance, velocity = self.risk_rules.infer, self.distance, self.velocity
        risk: X | None = None
        for d, v in sensors:
            r = infer(distance.locate(d), velocity.locate(v))
            risk = r if risk is None else self.kind.maximum(risk, r)
        assert risk is not None, "no sensor"
        return risk

    def estimate(self, fx_n: X, fy_n: X, fz_n: X, step_mm: X, risk: X) -> Estimate[X]:
        """Equation (1) for M and A, the correction, and the map on both points."""
        locate = self.force.locate
        fx = locate(fx_n)
        step = self.step.locate(step_mm)
        movement = self.movement_rules.infer(fx, locate(fy_n), step)
        arm = self.arm_rules.infer(fx, locate(fz_n), step)
        movement_c, arm_c, risk_c = self.correct(movement, arm, risk, fx_n, fz_n)
        classify = self.map.classify
        return (
            movement,
            arm,
            risk,
            movement_c,
            arm_c,
            risk_c,
            classify(movement_c, arm_c, risk_c),
            classify(movement, arm, risk),
        )

    def correct(self, movement: X, arm: X, risk: X, fx_n: X, fz_n: X) -> tuple[X, X, X]:
        """Step 2 as configured: none, the adaptive method, or equation (2)."""
        if not self.history:
            return movement, arm, risk
        if self.adaptive is not None:
            return self.adaptive.correct(movement, arm, risk, fx_n, fz_n)
        risk_c = self.risk.correct(risk)
        if self.conservative:
            risk_c = self.kind.maximum(risk_c, risk)  # history may raise R, never lower it
        return self.movement.correct(movement), self.arm.correct(arm), risk_c

    def reset(self) -> None:
        """Clear the three history windows to zeros (and the adaptive state)."""
        self.movement.reset()
        self.arm.reset()
        self.risk.reset()
        if self.adaptive is not None:
            self.adaptive.reset()


# No sensor sees anything: far, at 0 m/s.
_NOTHING_IN_RANGE: tuple[tuple[float | None, float], ...] = ((None, 0.0),)


class EpisodeTracker:
    """Finds misoperation episodes in a stream of (stamp, raw code, kept code)."""

    __slots__ = ("_count", "_pair", "_start_ns")

    def __init__(self) -> None:
        self._pair: tuple[int, int] | None = None
        self._start_ns = 0
        self._count = 0

    def update(self, stamp_ns: int, raw: int, kept: int) -> Episode | None:
        """Feed one sample; returns the episode that this sample closed, if any."""
        pair = self._pair
        if pair is not None and pair[0] == raw and pair[1] == kept:
            self._count += 1
            return None
        closed = None
        if pair is not None:
            closed = Episode(
                start_ns=self._start_ns,
                end_ns=stamp_ns,
                samples=self._count,
                raw_behavior=BEHAVIORS[pair[0]],
                kept_behavior=BEHAVIORS[pair[1]],
            )
        self._pair = (raw, kept) if raw != kept else None
        self._start_ns = stamp_ns
        self._count = 1
        return closed

    def update_batch(self, stamps_ns: StampArray, raw: CodeArray, kept: CodeArray) -> list[Episode]:
        """Feed a chunk; only the samples where the pair changes need the scalar update."""
        if raw.shape[0] == 0:
            return []
        pair = raw.astype(np.int16) * 8 + kept
        changed = np.empty(pair.shape, dtype=bool)
        changed[1:] = pair[1:] != pair[:-1]
        changed[0] = True
        idx = np.flatnonzero(changed)
        closed: list[Episode] = []
        run_ends = np.append(idx[1:], pair.shape[0])
        for start, end in zip(idx.tolist(), run_ends.tolist(), strict=True):
            episode = self.update(int(stamps_ns[start]), int(raw[start]), int(kept[start]))
            if episode is not None:
                closed.append(episode)
            self._count += end - start - 1
        return closed

    def reset(self) -> None:
        """Drop any open episode without reporting it."""
        self._pair = None
        self._count = 0


class LiveEstimator:
    """Per-sample estimator for the live service; carries its history between calls."""

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self._core = _Core(params, ONE)
        self._episodes = EpisodeTracker()

    def step(self, inputs: EstimatorInputs | None, stamp_ns: int) -> EstimateResult:
        """Estimate one sample taken at ``stamp_ns``; None (stale or invalid) gives a stop."""
        if inputs is None or not inputs.is_finite():
            return self._stale(stamp_ns)
        core = self._core
        sensors = inputs.obstacles or _NOTHING_IN_RANGE
        risk = core.most_dangerous((math.inf if d is None else d, v) for d, v in sensors)
        m, a, r, m_c, a_c, r_c, kept, raw = core.estimate(
            inputs.fx_n, inputs.fy_n, inputs.fz_n, inputs.step_length_mm, risk
        )
        episode = self._episodes.update(stamp_ns, raw, kept)
        return EstimateResult(
            stamp_ns, m, a, r, m_c, a_c, r_c, BEHAVIORS[kept], BEHAVIORS[raw], False, episode
        )

    def _stale(self, stamp_ns: int) -> EstimateResult:
        """Stop, flagged stale; the history restarts from zeros when inputs return."""
        self.reset_history()
        episode = self._episodes.update(stamp_ns, STOP, STOP)
        nan = math.nan
        return EstimateResult(
            stamp_ns, nan, nan, nan, nan, nan, nan, Behavior.STOP, Behavior.STOP, True, episode
        )

    def reset_history(self) -> None:
        """Clear the three history windows to zeros (and the adaptive state)."""
        self._core.reset()

    def reset(self) -> None:
        """Back to the initial state: empty history, no open episode."""
        self.reset_history()
        self._episodes.reset()


class BatchEstimator:
    """Vectorised estimator for files; call :meth:`run` on consecutive chunks."""

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self._core = _Core(params, MANY)

    def run(self, inputs: BatchInputs) -> BatchResult:
        """Estimate a chunk of consecutive samples, continuing the history of earlier chunks."""
        n = len(inputs)
        for name in ("fy_n", "fz_n", "step_length_mm"):
            if getattr(inputs, name).shape != (n,):
                raise BatchShapeError(f"{name} has shape {getattr(inputs, name).shape}, not ({n},)")
        distance, velocity = inputs.distance_m, inputs.velocity_mps
        if distance.shape[0] != n:
            raise BatchShapeError(f"distance_m has {distance.shape[0]} rows, not {n}")
        if distance.shape != velocity.shape:
            raise BatchShapeError(
                f"distance shape {distance.shape} differs from velocity shape {velocity.shape}"
            )
        sensors = (
            [(distance, velocity)]
            if distance.ndim == 1
            else [(distance[:, s], velocity[:, s]) for s in range(distance.shape[1])]
        )
        risk = self._core.most_dangerous(sensors)
        return BatchResult(
            *self._core.estimate(inputs.fx_n, inputs.fy_n, inputs.fz_n, inputs.step_length_mm, risk)
        )

    def reset(self) -> None:
        """Clear the history windows to zeros (and the adaptive state)."""
        self._core.reset()
