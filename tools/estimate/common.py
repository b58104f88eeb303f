"""What ``lfr estimate`` (cli) and ``lfr plot`` (plot_cli) share: options, inputs and errors."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mcapkit.reader import ReaderError
from services.intention.params import EstimatorParams, load_params
from services.scenario import load_scenario
from tools.estimate.csv_io import DEFAULT_CHUNK_ROWS, read_input_csv
from tools.estimate.sampling import RecordingError, RecordingSampler, Sampling
from tools.estimate.sources import InputChunk, scenario_chunks

SCENARIO_SUFFIXES = (".yaml", ".yml")
MCAP_SUFFIX = ".mcap"
CHUNK_ROWS = DEFAULT_CHUNK_ROWS  # rows per chunk: bounds memory, amortises numpy overhead


class RecordingInputError(ValueError):
    """A recording that cannot be re-estimated (wraps the sampling and reading errors)."""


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


def is_mcap(path: Path) -> bool:
    return path.suffix.lower() == MCAP_SUFFIX


def sampling_from_args(args: argparse.Namespace) -> Sampling:
    """The MCAP sampling options; unset ones come from the recording (see sampling)."""
    try:
        return Sampling(
            rate_hz=getattr(args, "rate_hz", None),
            max_input_age_s=getattr(args, "max_input_age_s", None),
            sample_at=getattr(args, "sample_at", None) or "auto",
            align=not getattr(args, "no_align", False),
            robot_id=getattr(args, "robot", None),
        )
    except RecordingError as exc:
        raise RecordingInputError(str(exc)) from exc


@contextmanager
def open_recording(source: Path, sampling: Sampling) -> Iterator[RecordingSampler]:
    """A sampler over the recording; its errors (also while iterating) as RecordingInputError."""
    with source.open("rb") as stream:
        try:
            yield RecordingSampler(stream, sampling)
        except (RecordingError, ReaderError) as exc:
            raise RecordingInputError(str(exc)) from exc
