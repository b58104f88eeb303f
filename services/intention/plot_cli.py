"""``lfr plot``: the estimate locus of a file on the behavior map (see ``plot``).

INPUT may be an input CSV, a scenario YAML or an MCAP recording (the estimator runs twice,
without and with history; a recording is sampled as ``lfr estimate`` samples it, and its stale
samples — stops without indices — are left out of the locus) or the output CSV of
``lfr estimate`` (raw columns without, corrected with).
Exit codes as ``lfr estimate``: 2 for bad input or config, 1 when the PNG cannot be written.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from services.intention import plot
from services.intention.cli import (
    SCENARIO_SUFFIXES,
    fail,
    input_chunks,
    is_mcap,
    open_recording,
    params_from_args,
    sampling_from_args,
)
from services.intention.csv_io import CsvError
from services.intention.estimator import BatchEstimator, BatchResult
from services.intention.params import EstimatorParams, ParamsError
from services.intention.sources import concatenate
from services.scenario import ScenarioError


def _header(path: Path) -> list[str]:
    with path.open("r", encoding="utf-8", newline="") as stream:
        return [name.strip() for name in next(csv.reader(stream), [])]


def _locus_from_estimates(path: Path) -> plot.Locus:
    """An ``lfr estimate`` output: raw columns without history, corrected columns with."""
    with path.open("r", encoding="utf-8", newline="") as stream:
        rows = list(csv.DictReader(stream))

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name]) for r in rows], dtype=np.float64)

    return plot.Locus(
        t_s=col("t"),
        without_history={k: col(k) for k in ("movement", "arm", "risk")},
        with_history={k: col(f"{k}_corrected") for k in ("movement", "arm", "risk")},
    )


def _locus_from_recording(
    path: Path, params: EstimatorParams, args: argparse.Namespace
) -> plot.Locus:
    from services.intention.mcap_source import batch_result, reestimate

    with open_recording(path, sampling_from_args(args)) as sampler:
        samples = list(sampler)
    runs = [
        [e.result for e in reestimate(samples, params.model_copy(update={"use_history": use}))]
        for use in (False, True)
    ]
    keep = [k for k, result in enumerate(runs[0]) if not result.stale]
    first_ns = samples[0].now_ns if samples else 0
    t_s = np.array([(samples[k].now_ns - first_ns) / 1e9 for k in keep], dtype=np.float64)
    without, with_ = (batch_result([run[k] for k in keep]) for run in runs)
    return plot.locus_from_results(t_s, without, with_)


def _locus_from_inputs(path: Path, params: EstimatorParams) -> plot.Locus:
    chunk = concatenate(input_chunks(path))
    results: list[BatchResult] = [
        BatchEstimator(params.model_copy(update={"use_history": use})).run(chunk.inputs)
        for use in (False, True)
    ]
    return plot.locus_from_results(chunk.t_s, results[0], results[1])


def run_plot(args: argparse.Namespace) -> int:
    """Handler of ``lfr plot``."""
    source, output = Path(args.input), Path(args.output)
    try:
        params = params_from_args(args)
        if not source.is_file():
            return fail("plot", f"{source}: no such input file", 2)
        if is_mcap(source):
            locus = _locus_from_recording(source, params, args)
        else:
            is_estimate = source.suffix.lower() not in SCENARIO_SUFFIXES and (
                "movement_corrected" in _header(source)
            )
            locus = (
                _locus_from_estimates(source) if is_estimate else _locus_from_inputs(source, params)
            )
    except (ParamsError, CsvError, ScenarioError, KeyError, ValueError) as exc:
        return fail("plot", f"{source}: {exc}", 2)
    title = args.title or source.stem
    try:
        plot.render(locus, args.axes, output, title)
    except OSError as exc:
        return fail("plot", str(exc), 1)
    return 0
