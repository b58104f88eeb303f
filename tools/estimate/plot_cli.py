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

from services.intention.estimator import BatchEstimator, BatchResult
from services.intention.params import EstimatorParams, ParamsError
from services.scenario import ScenarioError
from tools.cli import fail
from tools.estimate.common import (
    SCENARIO_SUFFIXES,
    input_chunks,
    is_mcap,
    open_recording,
    params_from_args,
    sampling_from_args,
)
from tools.estimate.csv_io import CsvError
from tools.estimate.locus import AXES_CHOICES, Locus, locus_from_results
from tools.estimate.sampling import batch_result, reestimate
from tools.estimate.sources import concatenate


def _header(path: Path) -> list[str]:
    with path.open("r", encoding="utf-8", newline="") as stream:
        return [name.strip() for name in next(csv.reader(stream), [])]


def _locus_from_estimates(path: Path) -> Locus:
    """An ``lfr estimate`` output: raw columns without history, corrected columns with."""
    with path.open("r", encoding="utf-8", newline="") as stream:
        rows = list(csv.DictReader(stream))

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name]) for r in rows], dtype=np.float64)

    return Locus(
        t_s=col("t"),
        without_history={k: col(k) for k in ("movement", "arm", "risk")},
        with_history={k: col(f"{k}_corrected") for k in ("movement", "arm", "risk")},
    )


def _locus_from_recording(path: Path, params: EstimatorParams, args: argparse.Namespace) -> Locus:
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
    return locus_from_results(t_s, without, with_)


def _locus_from_inputs(path: Path, params: EstimatorParams) -> Locus:
    chunk = concatenate(input_chunks(path))
    results: list[BatchResult] = [
        BatchEstimator(params.model_copy(update={"use_history": use})).run(chunk.inputs)
        for use in (False, True)
    ]
    return locus_from_results(chunk.t_s, results[0], results[1])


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
    # Imported here, not at the top: matplotlib costs ~0.5 s of imports, and every `lfr`
    # command loads this module to register `lfr plot`; only drawing needs it.
    from tools.estimate import plot

    try:
        plot.render(locus, args.axes, output, title)
    except OSError as exc:
        return fail("plot", str(exc), 1)
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plot`` subcommand to the ``lfr`` parser."""
    parser = subparsers.add_parser(
        "plot",
        help="plot the estimate locus on the behavior map",
        description="Draw the locus without and with history side by side as a PNG.",
    )
    parser.add_argument(
        "input", help="input CSV, lfr estimate output CSV, scenario YAML or MCAP recording"
    )
    parser.add_argument("--output", required=True, help="PNG file to write")
    parser.add_argument(
        "--axes",
        choices=AXES_CHOICES,
        default="movement,arm",
        help="plane of the behavior map (first = horizontal axis)",
    )
    parser.add_argument("--config", help="estimator YAML (default: built-in defaults)")
    parser.add_argument(
        "--risk-history",
        choices=("paper", "conservative"),
        help="history on risk for the with-history panel",
    )
    parser.add_argument("--title", help="figure title (default: the input file name)")
    parser.add_argument("--robot", help="MCAP input: robot id (default: the only one recorded)")
    parser.set_defaults(func=run_plot)
