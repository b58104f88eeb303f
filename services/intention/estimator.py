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
arrays for files. Both carry their history across calls and give bit-identical results.
A missing distance (nothing in range) counts as far: beyond the VF peak, membership VF = 1.
Time arrives as ``stamp_ns`` arguments; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from services.intention.adaptive import AdaptiveFilter
from services.intention.behavior_map import BEHAVIORS, STOP, Behavior, classify, classify_array
from services.intention.fuzzy import (
    ARM_TABLE,
    MOVEMENT_TABLE,
    RISK_TABLE,
    Partition,
    infer2,
    infer2_array,
    infer3,
    infer3_array,
)
from services.intention.history import History, HistoryArray
from services.intention.params import EstimatorParams

FloatArray = npt.NDArray[np.float64]
CodeArray = npt.NDArray[np.uint8]
StampArray = npt.NDArray[np.int64]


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
class MisoperationEpisode:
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
    episode: MisoperationEpisode | None = None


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


class _Model:
    """The three rule bases with their partitions, shared by both paths."""

    def __init__(self, params: EstimatorParams) -> None:
        self.distance = Partition(params.distance_peaks_m)
        self.velocity = Partition(params.velocity_peaks_mps)
        self.force = Partition(params.force_peaks_n)
        self.step = Partition(params.step_peaks_mm)
        self.risk_table = np.asarray(RISK_TABLE, dtype=np.float64)
        self.movement_table = np.asarray(MOVEMENT_TABLE, dtype=np.float64)
        self.arm_table = np.asarray(ARM_TABLE, dtype=np.float64)


def raw_indices(model: _Model, inputs: EstimatorInputs) -> tuple[float, float, float]:
    """Equation (1) for M, A and R of one sample (R: the maximum over the sensors)."""
    movement = infer3(
        MOVEMENT_TABLE, model.force, inputs.fx_n, inputs.fy_n, model.step, inputs.step_length_mm
    )
    arm = infer3(
        ARM_TABLE, model.force, inputs.fx_n, inputs.fz_n, model.step, inputs.step_length_mm
    )
    obstacles = inputs.obstacles or ((None, 0.0),)
    risk = -math.inf
    for distance_m, velocity_mps in obstacles:
        d = math.inf if distance_m is None else distance_m
        r = infer2(RISK_TABLE, model.distance, d, model.velocity, velocity_mps)
        risk = r if r > risk else risk
    return movement, arm, risk


class EpisodeTracker:
    """Finds misoperation episodes in a stream of (stamp, raw code, kept code)."""

    __slots__ = ("_count", "_pair", "_start_ns")

    def __init__(self) -> None:
        self._pair: tuple[int, int] | None = None
        self._start_ns = 0
        self._count = 0

    def update(self, stamp_ns: int, raw: int, kept: int) -> MisoperationEpisode | None:
        """Feed one sample; returns the episode that this sample closed, if any."""
        pair = self._pair
        if pair is not None and pair[0] == raw and pair[1] == kept:
            self._count += 1
            return None
        closed = None
        if pair is not None:
            closed = MisoperationEpisode(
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

    def update_batch(
        self, stamps_ns: StampArray, raw: CodeArray, kept: CodeArray
    ) -> list[MisoperationEpisode]:
        """Feed a chunk; only the samples where the pair changes need the scalar update."""
        if raw.shape[0] == 0:
            return []
        pair = raw.astype(np.int16) * 8 + kept
        changed = np.empty(pair.shape, dtype=bool)
        changed[1:] = pair[1:] != pair[:-1]
        changed[0] = True
        idx = np.flatnonzero(changed)
        closed: list[MisoperationEpisode] = []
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
        self._model = _Model(params)
        self._movement = History(params.history_length, params.gain_movement)
        self._arm = History(params.history_length, params.gain_arm)
        self._risk = History(params.history_length, params.gain_risk)
        self._history = params.use_history
        self._conservative = params.risk_history == "conservative"
        self._adaptive = AdaptiveFilter(params.adaptive) if params.method == "adaptive" else None
        self._episodes = EpisodeTracker()

    def step(self, inputs: EstimatorInputs | None, stamp_ns: int) -> EstimateResult:
        """Estimate one sample taken at ``stamp_ns``; None (stale or invalid) gives a stop."""
        if inputs is None or not inputs.is_finite():
            return self._stale(stamp_ns)
        movement, arm, risk = raw_indices(self._model, inputs)
        if self._history and self._adaptive is not None:
            movement_c, arm_c, risk_c = self._adaptive.step(
                movement, arm, risk, inputs.fx_n, inputs.fz_n
            )
        elif self._history:
            movement_c = self._movement.correct(movement)
            arm_c = self._arm.correct(arm)
            risk_c = self._risk.correct(risk)
            if self._conservative and risk > risk_c:
                risk_c = risk
        else:
            movement_c, arm_c, risk_c = movement, arm, risk
        kept = classify(movement_c, arm_c, risk_c)
        raw = classify(movement, arm, risk)
        episode = self._episodes.update(stamp_ns, raw, kept)
        return EstimateResult(
            stamp_ns,
            movement,
            arm,
            risk,
            movement_c,
            arm_c,
            risk_c,
            BEHAVIORS[kept],
            BEHAVIORS[raw],
            False,
            episode,
        )

    def _stale(self, stamp_ns: int) -> EstimateResult:
        """Stop, flagged stale; the history restarts from zeros when inputs return."""
        self.reset_history()
        episode = self._episodes.update(stamp_ns, STOP, STOP)
        nan = math.nan
        return EstimateResult(stamp_ns, nan, nan, nan, nan, nan, nan, "stop", "stop", True, episode)

    def reset_history(self) -> None:
        """Clear the three history windows to zeros (and the adaptive state)."""
        self._movement.reset()
        self._arm.reset()
        self._risk.reset()
        if self._adaptive is not None:
            self._adaptive.reset()

    def reset(self) -> None:
        """Back to the initial state: empty history, no open episode."""
        self.reset_history()
        self._episodes.reset()


def _risk_array(model: _Model, distance_m: FloatArray, velocity_mps: FloatArray) -> FloatArray:
    if distance_m.shape != velocity_mps.shape:
        raise BatchShapeError(
            f"distance shape {distance_m.shape} differs from velocity shape {velocity_mps.shape}"
        )
    if distance_m.ndim == 1:
        return infer2_array(
            model.risk_table, model.distance, distance_m, model.velocity, velocity_mps
        )
    per_sensor = [
        infer2_array(
            model.risk_table, model.distance, distance_m[:, s], model.velocity, velocity_mps[:, s]
        )
        for s in range(distance_m.shape[1])
    ]
    risk: FloatArray = np.max(np.stack(per_sensor, axis=1), axis=1)
    return risk


class BatchEstimator:
    """Vectorised estimator for files; call :meth:`run` on consecutive chunks."""

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self._model = _Model(params)
        self._movement = HistoryArray(params.history_length, params.gain_movement)
        self._arm = HistoryArray(params.history_length, params.gain_arm)
        self._risk = HistoryArray(params.history_length, params.gain_risk)
        self._adaptive = AdaptiveFilter(params.adaptive) if params.method == "adaptive" else None

    def run(self, inputs: BatchInputs) -> BatchResult:
        """Estimate a chunk of consecutive samples, continuing the history of earlier chunks."""
        n = len(inputs)
        for name in ("fy_n", "fz_n", "step_length_mm"):
            if getattr(inputs, name).shape != (n,):
                raise BatchShapeError(f"{name} has shape {getattr(inputs, name).shape}, not ({n},)")
        if inputs.distance_m.shape[0] != n:
            raise BatchShapeError(f"distance_m has {inputs.distance_m.shape[0]} rows, not {n}")
        m = self._model
        movement = infer3_array(
            m.movement_table, m.force, inputs.fx_n, inputs.fy_n, m.step, inputs.step_length_mm
        )
        arm = infer3_array(
            m.arm_table, m.force, inputs.fx_n, inputs.fz_n, m.step, inputs.step_length_mm
        )
        risk = _risk_array(m, inputs.distance_m, inputs.velocity_mps)
        if self.params.use_history and self._adaptive is not None:
            movement_c, arm_c, risk_c = self._adaptive.run(
                movement, arm, risk, inputs.fx_n, inputs.fz_n
            )
        elif self.params.use_history:
            movement_c = self._movement.correct(movement)
            arm_c = self._arm.correct(arm)
            risk_c = self._risk.correct(risk)
            if self.params.risk_history == "conservative":
                risk_c = np.maximum(risk_c, risk)
        else:
            movement_c, arm_c, risk_c = movement, arm, risk
        return BatchResult(
            movement,
            arm,
            risk,
            movement_c,
            arm_c,
            risk_c,
            classify_array(movement_c, arm_c, risk_c),
            classify_array(movement, arm, risk),
        )

    def reset(self) -> None:
        """Clear the history windows to zeros (and the adaptive state)."""
        self._movement.reset()
        self._arm.reset()
        self._risk.reset()
        if self._adaptive is not None:
            self._adaptive.reset()
