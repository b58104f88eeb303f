"""Adaptive-method benchmark: live per-sample cost and batch throughput against the paper's.

The project's limit (docs/benchmarks.md) is 20 us per live sample for the adaptive method. The
baseline is the paper's method (equation 2) through the same ``LiveEstimator.step`` and
``BatchEstimator.run`` in the same run, on the same campaign inputs (tools.quality.campaign), so
the ratio is what matters on a loaded machine; the absolute figures are this machine's.

Run: .venv/bin/python bench/bench_adaptive.py [--sessions 40] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import time

from services.intention.estimator import BatchEstimator, EstimatorInputs, LiveEstimator
from services.intention.params import EstimatorParams
from tools.quality.campaign import Session, generate_campaign


def live_samples(sessions: list[Session]) -> list[EstimatorInputs]:
    samples = []
    for s in sessions:
        i = s.inputs
        for k in range(len(s)):
            d = float(i.distance_m[k])
            obstacle = ((None if math.isinf(d) else d, float(i.velocity_mps[k])),)
            samples.append(
                EstimatorInputs(
                    float(i.fx_n[k]),
                    float(i.fy_n[k]),
                    float(i.fz_n[k]),
                    float(i.step_length_mm[k]),
                    obstacle,
                )
            )
    return samples


def live_us(params: EstimatorParams, samples: list[EstimatorInputs], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        estimator = LiveEstimator(params)
        step = estimator.step
        start = time.perf_counter()
        for k, sample in enumerate(samples):
            step(sample, k)
        best = min(best, time.perf_counter() - start)
    return best / len(samples) * 1e6


def batch_us(params: EstimatorParams, sessions: list[Session], repeat: int) -> float:
    best = math.inf
    total = sum(len(s) for s in sessions)
    for _ in range(repeat):
        start = time.perf_counter()
        for s in sessions:
            BatchEstimator(params).run(s.inputs)
        best = min(best, time.perf_counter() - start)
    return best / total * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sessions", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    sessions = generate_campaign(list(range(5000, 5000 + args.sessions)))
    samples = live_samples(sessions)
    methods = {
        "paper": EstimatorParams(),
        "adaptive": EstimatorParams(method="adaptive"),
        "no_history": EstimatorParams(use_history=False),
    }
    print(f"{len(samples)} samples from {len(sessions)} campaign sessions, best of {args.repeat}")
    live = {n: live_us(p, samples, args.repeat) for n, p in methods.items()}
    batch = {n: batch_us(p, sessions, args.repeat) for n, p in methods.items()}
    for name in methods:
        print(
            f"{name:11s} live {live[name]:6.2f} us/sample ({live[name] / live['paper']:.2f}x paper)"
            f"   batch {batch[name]:6.3f} us/sample ({batch[name] / batch['paper']:.2f}x paper)"
        )
    print(f"adaptive live limit 20 us: {'met' if live['adaptive'] <= 20.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
