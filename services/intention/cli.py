"""``lfr estimate`` and ``lfr plot``: the estimator over files (issue 3's CLI contract).

    lfr estimate INPUT --output OUTPUT [--config FILE] [--no-history]
                 [--risk-history paper|conservative] [--method paper|adaptive]
    lfr plot INPUT --output FILE.png [--axes movement,arm|movement,risk] [--config FILE]

INPUT is a CSV as described in ``csv_io`` or, as a convenience, a scenario YAML from
config/scenarios/ (played at the paper's 0.2 s period with its seeded noise). ``lfr plot``
also accepts the output CSV of ``lfr estimate`` (raw columns = without history, corrected
columns = with history).

Exit codes: 0 success; 2 bad input, bad config or usage (message names the row and column
for a bad cell; no output file is left behind); 1 when the output cannot be written.
The output is written to a temporary file beside OUTPUT and renamed over it on success.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import ExitStack
from pathlib import Path

from services.intention.csv_io import (
    DEFAULT_CHUNK_ROWS,
    OUTPUT_HEADER,
    CsvError,
    format_rows,
    read_input_csv,
)
from services.intention.estimator import BatchEstimator
from services.intention.params import EstimatorParams, ParamsError, load_params
from services.intention.sources import InputChunk, scenario_chunks
from services.scenario import ScenarioError, load_scenario

SCENARIO_SUFFIXES = (".yaml", ".yml")
CHUNK_ROWS = DEFAULT_CHUNK_ROWS  # rows per chunk: bounds memory, amortises numpy overhead
# Mirrors services.intention.plot.AXES_CHOICES; plot (and matplotlib, ~0.5 s of imports) is
# loaded only by ``lfr plot`` so that ``lfr estimate`` starts fast.
AXES_CHOICES = ("movement,arm", "movement,risk")


def fail(command: str, message: str, code: int) -> int:
    print(f"lfr {command}: {message}", file=sys.stderr)
    return code


def params_from_args(args: argparse.Namespace) -> EstimatorParams:
    params = EstimatorParams() if args.config is None else load_params(args.config)
    update: dict[str, object] = {}
    if getattr(args, "no_history", False):
        update["use_history"] = False
    if getattr(args, "risk_history", None) is not None:
        update["risk_history"] = args.risk_history
    if getattr(args, "method", None) is not None:
        update["method"] = args.method
    return params.model_copy(update=update) if update else params


def input_chunks(path: Path) -> Iterator[InputChunk]:
    """Input chunks from a scenario YAML or a CSV file (opened here, closed when exhausted)."""
    if path.suffix.lower() in SCENARIO_SUFFIXES:
        yield from scenario_chunks(load_scenario(path))
        return
    with path.open("r", encoding="utf-8", newline="") as stream:
        yield from read_input_csv(stream, chunk_rows=CHUNK_ROWS)


def _pool() -> ProcessPoolExecutor:
    methods = multiprocessing.get_all_start_methods()
    # fork starts in milliseconds with the modules already loaded; we hold no threads here.
    context = multiprocessing.get_context("fork") if "fork" in methods else None
    return ProcessPoolExecutor(max_workers=1, mp_context=context)


def _write_estimates(path: Path, output: Path, params: EstimatorParams) -> int:
    """Stream INPUT through the batch path into ``output``; returns the number of rows.

    Formatting floats with ``repr`` costs as much as everything else together, so from the
    second chunk on one worker process formats chunk k while this process reads, parses and
    estimates chunk k + 1. At most two chunks are in flight: memory stays bounded.
    """
    estimator = BatchEstimator(params)
    rows = 0
    with output.open("w", encoding="utf-8", newline="") as out, ExitStack() as stack:
        out.write(OUTPUT_HEADER + "\n")
        pool: ProcessPoolExecutor | None = None
        pending: Future[str] | None = None
        for chunk in input_chunks(path):
            result = estimator.run(chunk.inputs)
            rows += len(chunk)
            if pending is None and pool is None:
                pending = _done(format_rows(chunk.t_s, result))
                pool = stack.enter_context(_pool())
                continue
            assert pool is not None
            future = pool.submit(format_rows, chunk.t_s, result)
            if pending is not None:
                out.write(pending.result())
            pending = future
        if pending is not None:
            out.write(pending.result())
    return rows


def _done(text: str) -> Future[str]:
    future: Future[str] = Future()
    future.set_result(text)
    return future


def run_estimate(args: argparse.Namespace) -> int:
    """Handler of ``lfr estimate``."""
    try:
        params = params_from_args(args)
    except ParamsError as exc:
        return fail("estimate", str(exc), 2)
    source, output = Path(args.input), Path(args.output)
    if not source.is_file():
        return fail("estimate", f"{source}: no such input file", 2)
    directory = output.parent if str(output.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        return fail("estimate", f"cannot write next to {output}: {exc}", 1)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        rows = _write_estimates(source, tmp, params)
        os.replace(tmp, output)
    except (CsvError, ScenarioError, UnicodeDecodeError) as exc:
        return fail("estimate", f"{source}: {exc}", 2)
    except OSError as exc:
        return fail("estimate", str(exc), 1)
    finally:
        tmp.unlink(missing_ok=True)
    print(f"lfr estimate: {rows} rows -> {output}", file=sys.stderr)
    return 0


def run_plot(args: argparse.Namespace) -> int:
    """Handler of ``lfr plot`` (in plot_cli, imported here so only ``lfr plot`` loads it)."""
    from services.intention.plot_cli import run_plot as run

    return run(args)


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``estimate`` and ``plot`` subcommands to the ``lfr`` parser."""
    est = subparsers.add_parser(
        "estimate",
        help="estimate operating intention over a CSV file",
        description="Run the intention estimator over INPUT and write one row per sample.",
    )
    est.add_argument("input", help="input CSV (t,fx,fy,fz,step_length,distance,velocity)")
    est.add_argument("--output", required=True, help="output CSV")
    est.add_argument("--config", help="estimator YAML (default: built-in defaults)")
    est.add_argument("--no-history", action="store_true", help="do not apply equation (2)")
    est.add_argument(
        "--risk-history",
        choices=("paper", "conservative"),
        help="history on risk: as in the paper, or never lowering risk",
    )
    est.add_argument(
        "--method",
        choices=("paper", "adaptive"),
        help="history correction: equation (2) (default) or the adaptive method (issue 8)",
    )
    est.set_defaults(func=run_estimate)
    plot = subparsers.add_parser(
        "plot",
        help="plot the estimate locus on the behavior map",
        description="Draw the locus without and with history side by side as a PNG.",
    )
    plot.add_argument("input", help="input CSV, lfr estimate output CSV, or scenario YAML")
    plot.add_argument("--output", required=True, help="PNG file to write")
    plot.add_argument(
        "--axes",
        choices=AXES_CHOICES,
        default="movement,arm",
        help="plane of the behavior map (first = horizontal axis)",
    )
    plot.add_argument("--config", help="estimator YAML (default: built-in defaults)")
    plot.add_argument(
        "--risk-history",
        choices=("paper", "conservative"),
        help="history on risk for the with-history panel",
    )
    plot.add_argument("--title", help="figure title (default: the input file name)")
    plot.set_defaults(func=run_plot)


def main(argv: list[str] | None = None) -> int:
    """A stand-alone ``lfr`` with just these two subcommands."""
    parser = argparse.ArgumentParser(prog="lfr")
    subparsers = parser.add_subparsers(dest="command", required=True)
    register(subparsers)
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
