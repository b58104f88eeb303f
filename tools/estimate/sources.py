"""Where batch inputs come from: chunks of consecutive samples with their times.

The engine (``BatchEstimator``) only sees ``InputChunk``s, so each input format is a separate
reader producing them: CSV in ``csv_io``, scripted scenarios here. MCAP recordings are not
chunks of consecutive samples but input streams to be sampled as the live service samples them,
with stale stops that reset the history; ``sampling`` does that, per sample.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from itertools import islice

import numpy as np
import numpy.typing as npt

from services.intention.estimator import BatchInputs
from services.scenario import OperatorInputs, Scenario, sample

FloatArray = npt.NDArray[np.float64]

# The paper's sampling period (section 5.1): operation values recorded every 0.2 s.
PAPER_PERIOD_S = 0.2


@dataclass(frozen=True, slots=True)
class InputChunk:
    """Consecutive samples: their times [s] and the estimator inputs."""

    t_s: FloatArray
    inputs: BatchInputs

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def chunk_from_operator_inputs(samples: list[OperatorInputs]) -> InputChunk:
    """Arrays from scenario samples; no obstacle in range becomes an infinite distance."""
    force = np.array([s.force_n for s in samples], dtype=np.float64).reshape(-1, 3)
    distance = [
        math.inf if s.obstacle_distance_m is None else s.obstacle_distance_m for s in samples
    ]
    return InputChunk(
        t_s=np.array([s.t_s for s in samples], dtype=np.float64),
        inputs=BatchInputs(
            fx_n=force[:, 0].copy(),
            fy_n=force[:, 1].copy(),
            fz_n=force[:, 2].copy(),
            step_length_mm=np.array([s.step_length_mm for s in samples], dtype=np.float64),
            distance_m=np.array(distance, dtype=np.float64),
            velocity_mps=np.array([s.obstacle_velocity_mps for s in samples], dtype=np.float64),
        ),
    )


def scenario_chunks(
    scenario: Scenario,
    period_s: float = PAPER_PERIOD_S,
    seed: int | None = 0,
    chunk_rows: int = 65_536,
) -> Iterator[InputChunk]:
    """Play a scenario (with its noise, seeded) as chunks of samples every ``period_s``."""
    samples: Iterable[OperatorInputs] = sample(scenario, period_s=period_s, seed=seed)
    iterator = iter(samples)
    while batch := list(islice(iterator, chunk_rows)):
        yield chunk_from_operator_inputs(batch)


def concatenate(chunks: Iterable[InputChunk]) -> InputChunk:
    """One chunk holding all the given ones, in order (for small inputs such as scenarios)."""
    parts = list(chunks)

    def cat(name: str) -> FloatArray:
        return np.concatenate([getattr(p.inputs, name) for p in parts])

    return InputChunk(
        t_s=np.concatenate([p.t_s for p in parts]),
        inputs=BatchInputs(
            fx_n=cat("fx_n"),
            fy_n=cat("fy_n"),
            fz_n=cat("fz_n"),
            step_length_mm=cat("step_length_mm"),
            distance_m=cat("distance_m"),
            velocity_mps=cat("velocity_mps"),
        ),
    )
