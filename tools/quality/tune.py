"""Designing the estimator's parameters on campaign sessions (``lfr tune``).

The paper names the missing design method for G_M, G_A, G_R and n. This is a seeded random
search: trial 0 is the starting parameters, every further trial draws each searched
parameter uniformly from its range below. A trial is *feasible* when its follow delay on the
tuning sessions has median <= ``max_median_s`` and p90 <= ``max_p90_s``; the best feasible
trial has the highest share of bursts suppressed (ties: lower p90, then the earlier trial).
Figures for the result are then measured on held-out sessions the search never saw.

- paper: G_M, G_A in [0.5, 3.0], G_R in [0, 1.5], n in [5, 60] samples;
- adaptive: confirm_samples 1–3, burst_samples 6–12, depart_ratio [0.2, 0.9],
  depart_floor_n [1, 4] N, reference_rate [0.2, 1.0].

Pure: sessions and a seed in, parameters and figures out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.intention.params import EstimatorParams
from tools.quality.campaign import Session
from tools.quality.metrics import MethodScore, score_method


class TuneError(ValueError):
    """Base of the errors of this module."""


class TuneMethodError(TuneError):
    """A method that cannot be tuned."""


@dataclass(frozen=True, slots=True)
class Trial:
    """One evaluated parameter set."""

    index: int
    params: EstimatorParams
    suppression: float
    follow_median_s: float
    follow_p90_s: float
    feasible: bool


@dataclass(frozen=True, slots=True)
class TuneResult:
    """The chosen trial, whether any trial was feasible, and every trial in order."""

    best: Trial
    any_feasible: bool
    trials: tuple[Trial, ...]


def _draw_paper(rng: np.random.Generator, base: EstimatorParams) -> EstimatorParams:
    return base.model_copy(
        update={
            "method": "paper",
            "gain_movement": round(float(rng.uniform(0.5, 3.0)), 3),
            "gain_arm": round(float(rng.uniform(0.5, 3.0)), 3),
            "gain_risk": round(float(rng.uniform(0.0, 1.5)), 3),
            "history_length": int(rng.integers(5, 61)),
        }
    )


def _draw_adaptive(rng: np.random.Generator, base: EstimatorParams) -> EstimatorParams:
    adaptive = base.adaptive.model_copy(
        update={
            "confirm_samples": int(rng.integers(1, 4)),
            "burst_samples": int(rng.integers(6, 13)),
            "depart_ratio": round(float(rng.uniform(0.2, 0.9)), 3),
            "depart_floor_n": round(float(rng.uniform(1.0, 4.0)), 3),
            "reference_rate": round(float(rng.uniform(0.2, 1.0)), 3),
        }
    )
    return base.model_copy(update={"method": "adaptive", "adaptive": adaptive})


def evaluate(
    index: int,
    params: EstimatorParams,
    sessions: Sequence[Session],
    max_median_s: float,
    max_p90_s: float,
) -> Trial:
    """Score one parameter set on ``sessions``."""
    score: MethodScore = score_method(params, sessions)
    done, total = score.suppression()
    median = score.follow_quantile(0.5)
    p90 = score.follow_quantile(0.9)
    feasible = median <= max_median_s + 1e-9 and p90 <= max_p90_s + 1e-9
    return Trial(index, params, done / max(total, 1), median, p90, feasible)


def _rank(trial: Trial) -> tuple[bool, float, float, int]:
    return (trial.feasible, trial.suppression, -trial.follow_p90_s, -trial.index)


def tune(
    method: str,
    base: EstimatorParams,
    sessions: Sequence[Session],
    trials: int,
    seed: int,
    max_median_s: float,
    max_p90_s: float,
) -> TuneResult:
    """Random search for ``method`` ('paper' or 'adaptive') starting from ``base``."""
    if method not in ("paper", "adaptive"):
        raise TuneMethodError(f"cannot tune {method!r}: choose paper or adaptive")
    draw = _draw_paper if method == "paper" else _draw_adaptive
    rng = np.random.default_rng(seed)
    start = base.model_copy(update={"method": method, "use_history": True})
    candidates = [start] + [draw(rng, start) for _ in range(max(0, trials - 1))]
    evaluated = tuple(
        evaluate(k, p, sessions, max_median_s, max_p90_s) for k, p in enumerate(candidates)
    )
    best = max(evaluated, key=_rank)
    return TuneResult(best, any(t.feasible for t in evaluated), evaluated)


class SplitError(TuneError):
    """Recordings that cannot be split into a tuning and a held-out set."""


def split_recordings(
    names: Sequence[str], share: float, seed: int, held_out: Sequence[str] = ()
) -> tuple[list[str], list[str]]:
    """(tuning, held-out) names: ``held_out`` when given, else a seeded ``share`` of them.

    The seeded split permutes the sorted names with ``numpy.random.default_rng(seed)`` and
    holds out the first ``max(1, round(share * n))``; both sets keep at least one recording.
    """
    ordered = sorted(names)
    if held_out:
        unknown = [n for n in held_out if n not in ordered]
        if unknown:
            raise SplitError(f"held-out {', '.join(unknown)}: not a labelled recording here")
        held = sorted(set(held_out))
    else:
        if not 0.0 < share < 1.0:
            raise SplitError(f"held-out share {share:g}: must be between 0 and 1")
        count = max(1, round(share * len(ordered)))
        order = np.random.default_rng(seed).permutation(len(ordered))
        held = sorted(ordered[int(i)] for i in order[:count])
    tuning = [n for n in ordered if n not in held]
    if not tuning or not held:
        raise SplitError(
            f"{len(ordered)} labelled recordings: need at least one to tune on and one held out"
        )
    return tuning, held
