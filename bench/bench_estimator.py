"""Estimator benchmark: our live and batch paths against simpful, and ``lfr estimate``.

simpful (zero-order Sugeno, crisp consequents, AND_PRODUCT) implements the paper's simplified
fuzzy inference exactly (docs/sources.md §5), so it is the peer: it
evaluates the same three rule bases (Tables 3-5) on the same membership functions here, in
the same run, and the figures that matter are the ratios. simpful does only the inference;
our live figure is a full estimate (three indices, history, behavior map, episodes).

Run: .venv/bin/python bench/bench_estimator.py [--rows 1000000] [--quick]
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.intention.estimator import (
    BatchEstimator,
    BatchInputs,
    EstimatorInputs,
    LiveEstimator,
)
from services.intention.fuzzy import (
    ARM_TABLE,
    DISTANCE_LABELS,
    FORCE_LABELS,
    MOVEMENT_TABLE,
    RISK_TABLE,
    STEP_LABELS,
    VELOCITY_LABELS,
)
from services.intention.params import EstimatorParams

ROOT = Path(__file__).resolve().parent.parent
_OUTPUT_NAMES = {-1.0: "neg1", -0.5: "neg05", 0.0: "zero", 0.5: "pos05", 1.0: "pos1"}


def _simpful_partition(
    simpful: Any, peaks: tuple[float, ...], labels: tuple[str, ...]
) -> list[Any]:
    """Point-based shouldered sets: the same partition as services.intention.fuzzy."""
    sets = []
    last = len(peaks) - 1
    for k, label in enumerate(labels):
        points = []
        if k > 0:
            points.append([peaks[k - 1], 0.0])
        points.append([peaks[k], 1.0])
        if k < last:
            points.append([peaks[k + 1], 0.0])
        sets.append(simpful.FuzzySet(points=points, term=label))
    return sets


def _rules() -> list[str]:
    rules = []
    for (i, d), (j, v) in itertools.product(enumerate(DISTANCE_LABELS), enumerate(VELOCITY_LABELS)):
        out = _OUTPUT_NAMES[RISK_TABLE[i][j]]
        rules.append(f"IF (distance IS {d}) AND (velocity IS {v}) THEN (risk IS {out})")
    for (a, fa), (b, fb), (c, s) in itertools.product(
        enumerate(FORCE_LABELS), enumerate(FORCE_LABELS), enumerate(STEP_LABELS)
    ):
        move = _OUTPUT_NAMES[MOVEMENT_TABLE[a][b][c]]
        arm = _OUTPUT_NAMES[ARM_TABLE[a][b][c]]
        rules.append(
            f"IF (fx IS {fa}) AND (fy IS {fb}) AND (step IS {s}) THEN (movement IS {move})"
        )
        rules.append(f"IF (fx IS {fa}) AND (fz IS {fb}) AND (step IS {s}) THEN (arm IS {arm})")
    return rules


def build_simpful(params: EstimatorParams) -> Any:
    """One simpful system holding the three rule bases (25 + 18 + 18 rules)."""
    import simpful

    system = simpful.FuzzySystem(operators=["AND_PRODUCT"], show_banner=False, verbose=False)
    variables = {
        "distance": (params.distance_peaks_m, DISTANCE_LABELS),
        "velocity": (params.velocity_peaks_mps, VELOCITY_LABELS),
        "fx": (params.force_peaks_n, FORCE_LABELS),
        "fy": (params.force_peaks_n, FORCE_LABELS),
        "fz": (params.force_peaks_n, FORCE_LABELS),
        "step": (params.step_peaks_mm, STEP_LABELS),
    }
    for name, (peaks, labels) in variables.items():
        lv = simpful.LinguisticVariable(
            _simpful_partition(simpful, peaks, labels),
            concept=name,
            universe_of_discourse=[peaks[0] - 1.0, peaks[-1] + 1.0],
        )
        system.add_linguistic_variable(name, lv, verbose=False)
    for value, name in _OUTPUT_NAMES.items():
        system.set_crisp_output_value(name, value, verbose=False)
    system.add_rules(_rules(), verbose=False)
    return system


def random_inputs(count: int, seed: int) -> BatchInputs:
    rng = np.random.default_rng(seed)
    return BatchInputs(
        fx_n=rng.uniform(-15, 15, count),
        fy_n=rng.uniform(-15, 15, count),
        fz_n=rng.uniform(-15, 15, count),
        step_length_mm=rng.uniform(50, 450, count),
        distance_m=rng.uniform(0.0, 1.5, count),
        velocity_mps=rng.uniform(0.0, 0.5, count),
    )


def _scalar_samples(batch: BatchInputs) -> list[EstimatorInputs]:
    return [
        EstimatorInputs(fx, fy, fz, s, ((d, v),))
        for fx, fy, fz, s, d, v in zip(
            batch.fx_n.tolist(),
            batch.fy_n.tolist(),
            batch.fz_n.tolist(),
            batch.step_length_mm.tolist(),
            batch.distance_m.tolist(),
            batch.velocity_mps.tolist(),
            strict=True,
        )
    ]


def bench_live(samples: list[EstimatorInputs], repeats: int) -> tuple[float, float]:
    """Median and p99 µs per full live estimate."""
    estimator = LiveEstimator(EstimatorParams())
    per_call: list[float] = []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        for k, x in enumerate(samples):
            t0 = clock()
            estimator.step(x, k)
            per_call.append((clock() - t0) / 1e3)
    # Per-call timing includes the clock read; report also the loop average below.
    arr = np.array(per_call)
    return float(np.median(arr)), float(np.percentile(arr, 99))


def bench_live_loop(samples: list[EstimatorInputs], repeats: int) -> float:
    estimator = LiveEstimator(EstimatorParams())
    step = estimator.step
    t0 = time.perf_counter()
    for _ in range(repeats):
        for k, x in enumerate(samples):
            step(x, k)
    return (time.perf_counter() - t0) / (repeats * len(samples)) * 1e6


def bench_simpful(system: Any, batch: BatchInputs, count: int) -> float:
    """µs per evaluation of the three rule bases by simpful."""
    names = ("fx", "fy", "fz", "step", "distance", "velocity")
    columns = (
        batch.fx_n,
        batch.fy_n,
        batch.fz_n,
        batch.step_length_mm,
        batch.distance_m,
        batch.velocity_mps,
    )
    rows = list(zip(*(c[:count].tolist() for c in columns), strict=True))
    t0 = time.perf_counter()
    for row in rows:
        for name, value in zip(names, row, strict=True):
            system.set_variable(name, value, verbose=False)
        system.Sugeno_inference(["risk", "movement", "arm"])
    return (time.perf_counter() - t0) / len(rows) * 1e6


def _chunks(batch: BatchInputs, rows: int) -> list[BatchInputs]:
    names = ("fx_n", "fy_n", "fz_n", "step_length_mm", "distance_m", "velocity_mps")
    return [
        BatchInputs(*(getattr(batch, n)[a : a + rows] for n in names))
        for a in range(0, len(batch), rows)
    ]


def bench_batch(batch: BatchInputs, repeats: int, chunk_rows: int) -> float:
    """Samples/s of the batch path (history on) fed ``chunk_rows`` at a time, best of repeats."""
    chunks = _chunks(batch, chunk_rows)
    best = float("inf")
    for _ in range(repeats):
        estimator = BatchEstimator(EstimatorParams())
        t0 = time.perf_counter()
        for chunk in chunks:
            estimator.run(chunk)
        best = min(best, time.perf_counter() - t0)
    return len(batch) / best


def write_csv(path: Path, rows: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    chunk = 100_000
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["t", "fx", "fy", "fz", "step_length", "distance", "velocity"])
        for start in range(0, rows, chunk):
            n = min(chunk, rows - start)
            t = (np.arange(start, start + n) * 0.2).round(1)
            f_ = rng.normal(0, 8, (n, 3)).round(3)
            s = rng.uniform(50, 450, n).round(1)
            d = rng.uniform(0.05, 2.0, n).round(3).astype(str)
            d[rng.random(n) < 0.1] = ""
            v = rng.uniform(-0.1, 0.5, n).round(3)
            writer.writerows(zip(t, f_[:, 0], f_[:, 1], f_[:, 2], s, d, v, strict=True))


def bench_cli(path: Path, out: Path) -> tuple[float, float]:
    """Wall time [s] and peak RSS [MiB] of ``lfr estimate`` as a whole process.

    ``wait4`` gives the maximum RSS over the process and its (format worker) child, each
    counted on its own.
    """
    cmd = [
        sys.executable,
        "-m",
        "tools.estimate.cli",
        "estimate",
        str(path),
        "--output",
        str(out),
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.perf_counter() - t0
    if status != 0:
        raise RuntimeError(f"lfr estimate failed with status {status}")
    return elapsed, usage.ru_maxrss / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rows", type=int, default=1_000_000, help="rows of the CLI test CSV")
    parser.add_argument("--quick", action="store_true", help="fewer samples, for a smoke run")
    args = parser.parse_args()
    live_n, simpful_n, batch_n = (500, 200, 200_000) if args.quick else (5_000, 1_000, 1_000_000)

    # The CLI runs first, while this process is small: Linux carries a parent's peak RSS
    # over fork/exec into the child's ru_maxrss, so big arrays here would inflate it.
    with tempfile.TemporaryDirectory() as tmp:
        small, big = Path(tmp) / "small.csv", Path(tmp) / "big.csv"
        write_csv(small, max(args.rows // 10, 1), seed=4)
        write_csv(big, args.rows, seed=5)
        t_small, rss_small = bench_cli(small, Path(tmp) / "small_out.csv")
        t_big, rss_big = bench_cli(big, Path(tmp) / "big_out.csv")
    batch = random_inputs(batch_n, seed=1)
    samples = _scalar_samples(random_inputs(live_n, seed=2))
    simpful_us = bench_simpful(
        build_simpful(EstimatorParams()), random_inputs(simpful_n, 3), simpful_n
    )
    live_loop_us = bench_live_loop(samples, repeats=5)
    live_med_us, live_p99_us = bench_live(samples, repeats=2)
    batch_sps = bench_batch(batch, repeats=3, chunk_rows=65_536)  # as lfr estimate feeds it
    whole_sps = bench_batch(batch, repeats=3, chunk_rows=batch_n)
    simpful_sps = 1e6 / simpful_us

    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    print(
        f"simpful, three rule bases:        {simpful_us:10.1f} µs/sample"
        f"  ({simpful_sps:,.0f} samples/s)"
    )
    print(f"live path, full estimate (loop):  {live_loop_us:10.2f} µs/sample")
    print(
        f"live path, per call median / p99: {live_med_us:10.2f} / {live_p99_us:.2f} µs"
        " (incl. clock reads)"
    )
    print(
        f"live speed-up over simpful:       {simpful_us / live_loop_us:10.0f} x   (target >= 100 x)"
    )
    print(f"batch path, 65,536-row chunks:    {batch_sps:14,.0f} samples/s  (target >= 2,000,000)")
    print(f"batch path, one {batch_n:,}-sample call: {whole_sps:11,.0f} samples/s")
    print(f"batch speed-up over simpful:      {batch_sps / simpful_sps:10.0f} x")

    print(
        f"lfr estimate, {args.rows // 10:>9,} rows: {t_small:6.2f} s, peak RSS {rss_small:6.1f} MiB"
    )
    print(
        f"lfr estimate, {args.rows:>9,} rows: {t_big:6.2f} s, peak RSS {rss_big:6.1f} MiB"
        f"  (target < 10 s; RSS ratio {rss_big / rss_small:.2f} for 10x the rows)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
