"""``lfr estimate`` and ``lfr plot``: the estimator over files.

    lfr estimate INPUT --output OUTPUT [--config FILE] [--no-history]
                 [--risk-history paper|conservative] [--method paper|adaptive]
    lfr plot INPUT --output FILE.png [--axes movement,arm|movement,risk] [--config FILE]

INPUT is a CSV as described in ``csv_io`` or, as a convenience, a scenario YAML from
config/scenarios/ (played at the paper's 0.2 s period with its seeded noise). ``lfr plot``
also accepts the output CSV of ``lfr estimate`` (raw columns = without history, corrected
columns = with history).

An MCAP recording (``.mcap``) is also an INPUT of both commands:

    lfr estimate REC.mcap --output OUT.csv|OUT.mcap [--robot ID] [--sample-at auto|estimates|grid]
                 [--rate-hz HZ] [--max-input-age-s S] [--no-align]   (+ the estimator options)
    lfr plot REC.mcap --output FILE.png [--robot ID]                  (+ the plot options)

Its leader/force, leader/step_length and follower/obstacle are sampled as the live intention
service samples them (``sampling``: at the recorded estimates' instants by default, else on
a grid at the rate). OUT.csv has the columns above with ``t`` = seconds since the first sample
(stale samples: ``nan`` indices, ``stop``); OUT.mcap holds ``intention/estimate`` and
``intention/misoperation`` under the recording's robot prefix. Unset sampling options come from
the recording's ``config/intention`` metadata, else the service defaults.

Exit codes: 0 success; 2 bad input, bad config or usage (message names the row and column
for a bad cell; no output file is left behind); 1 when the output cannot be written.
The output is written to a temporary file beside OUTPUT and renamed over it on success.
``lfr plot`` is handled in ``plot_cli``; what both commands share is in ``common``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import sys
import tempfile
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import ExitStack
from itertools import islice
from pathlib import Path

import numpy as np

from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from mcapkit.wire import flatten
from schemas.messages import IntentionEstimate, MisoperationEpisode
from services.intention.estimator import BatchEstimator
from services.intention.params import EstimatorParams, ParamsError
from services.scenario import ScenarioError
from tools.cli import fail
from tools.estimate import plot_cli
from tools.estimate.common import (
    CHUNK_ROWS,
    RecordingInputError,
    input_chunks,
    is_mcap,
    open_recording,
    params_from_args,
    sampling_from_args,
)
from tools.estimate.csv_io import OUTPUT_HEADER, CsvError, format_rows
from tools.estimate.sampling import Sampling, batch_result, output_messages, reestimate

# Options that only mean something for an MCAP input (argparse dest names).
MCAP_OPTIONS = ("robot", "sample_at", "rate_hz", "max_input_age_s", "no_align")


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


def _mcap_misuse(args: argparse.Namespace, source: Path, output: Path) -> str:
    """Why these options and files cannot go together, or empty."""
    if is_mcap(source):
        return ""
    given = [
        f"--{name.replace('_', '-')}"
        for name in MCAP_OPTIONS
        if getattr(args, name, None) not in (None, False)
    ]
    if given:
        return f"{', '.join(given)}: only for an MCAP input"
    if is_mcap(output):
        return "MCAP output needs an MCAP input (the recording gives the robot prefix)"
    return ""


def _write_recording_csv(
    source: Path, output: Path, params: EstimatorParams, sampling: Sampling
) -> int:
    with open_recording(source, sampling) as sampler, output.open("w", encoding="utf-8") as out:
        out.write(OUTPUT_HEADER + "\n")
        estimated, first_ns = reestimate(sampler, params), 0
        while batch := list(islice(estimated, CHUNK_ROWS)):
            first_ns = first_ns or batch[0].sample.now_ns
            stamps = np.array([e.sample.now_ns for e in batch], dtype=np.int64)
            result = batch_result([e.result for e in batch])
            out.write(format_rows((stamps - first_ns) / 1e9, result))
        return sampler.stats.samples


def _write_recording_mcap(
    source: Path, output: Path, params: EstimatorParams, sampling: Sampling
) -> int:
    """Through McapSink into a private directory beside ``output``, then moved onto it."""
    schemas = {
        m.__name__: SchemaSpec(m.__name__, json.dumps(m.model_json_schema()))
        for m in (IntentionEstimate, MisoperationEpisode)
    }
    with (
        open_recording(source, sampling) as sampler,
        tempfile.TemporaryDirectory(prefix=f".{output.name}.", dir=output.parent) as tmp,
    ):
        meta = {
            "source": source.name,
            "estimator": params.model_dump(mode="json"),
            "sampling": dataclasses.asdict(sampler.resolved),
        }
        # Offline there is no crash window to bound: chunks close by size or each minute.
        sink = McapSink(
            SinkParams(directory=Path(tmp), label="estimate", chunk_max_age_ns=60_000_000_000),
            {"lfr-estimate": flatten(meta)},
        )
        try:
            for item in output_messages(reestimate(sampler, params), sampler.resolved.robot_id):
                sink.write(
                    item.key,
                    item.message.model_dump_json().encode(),
                    log_time_ns=item.time_ns,
                    publish_time_ns=item.time_ns,
                    sequence=item.message.header.seq,
                    schema=schemas[type(item.message).__name__],
                )
        finally:
            sink.close()
        if not sink.stats.files:
            raise RecordingInputError("no samples in the recording: nothing to write")
        os.replace(sink.stats.files[0], output)
        return sampler.stats.samples


def _write_any(
    source: Path, tmp: Path, output: Path, params: EstimatorParams, args: argparse.Namespace
) -> int:
    if not is_mcap(source):
        return _write_estimates(source, tmp, params)
    if is_mcap(output):
        return _write_recording_mcap(source, tmp, params, sampling_from_args(args))
    return _write_recording_csv(source, tmp, params, sampling_from_args(args))


def run_estimate(args: argparse.Namespace) -> int:
    """Handler of ``lfr estimate``."""
    try:
        params = params_from_args(args)
    except ParamsError as exc:
        return fail("estimate", str(exc), 2)
    source, output = Path(args.input), Path(args.output)
    if not source.is_file():
        return fail("estimate", f"{source}: no such input file", 2)
    misuse = _mcap_misuse(args, source, output)
    if misuse:
        return fail("estimate", misuse, 2)
    directory = output.parent if str(output.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        return fail("estimate", f"cannot write next to {output}: {exc}", 1)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        rows = _write_any(source, tmp, output, params, args)
        os.replace(tmp, output)
    except (CsvError, ScenarioError, UnicodeDecodeError, RecordingInputError) as exc:
        return fail("estimate", f"{source}: {exc}", 2)
    except OSError as exc:
        return fail("estimate", str(exc), 1)
    finally:
        tmp.unlink(missing_ok=True)
    print(f"lfr estimate: {rows} rows -> {output}", file=sys.stderr)
    return 0


def add_recording_options(parser: argparse.ArgumentParser) -> None:
    """``lfr estimate``'s options for an MCAP input (see sampling for their meaning)."""
    group = parser.add_argument_group("MCAP input")
    group.add_argument("--robot", help="robot id (default: the only one recorded)")
    group.add_argument(
        "--sample-at",
        choices=("auto", "estimates", "grid"),
        help="sample instants: the recorded estimates' (auto when present) or a grid at --rate-hz",
    )
    group.add_argument("--rate-hz", type=float, help="grid rate [Hz] (default: recording's, 5)")
    group.add_argument(
        "--max-input-age-s", type=float, help="stale limit [s] (default: recording's, 0.5)"
    )
    group.add_argument(
        "--no-align",
        action="store_true",
        help="at recorded estimates, pick inputs by log time, not by the stamps they name",
    )


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``estimate`` and ``plot`` subcommands to the ``lfr`` parser."""
    est = subparsers.add_parser(
        "estimate",
        help="estimate operating intention over a CSV file",
        description="Run the intention estimator over INPUT and write one row per sample.",
    )
    est.add_argument(
        "input", help="input CSV (t,fx,fy,fz,step_length,distance,velocity) or MCAP recording"
    )
    est.add_argument("--output", required=True, help="output CSV (or .mcap for an MCAP input)")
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
        help="history correction: equation (2) (default) or the adaptive method",
    )
    add_recording_options(est)
    est.set_defaults(func=run_estimate)
    plot_cli.register(subparsers)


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
