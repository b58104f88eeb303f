"""CSV input and output of ``lfr estimate``.

Input: a header row, then one row per sample, in order. Required columns ``t`` [s], ``fx``,
``fy``, ``fz`` [N], ``step_length`` [mm], ``distance`` [m] and ``velocity`` [m/s, positive
approaching]; others are ignored. An empty ``distance`` cell means nothing in range (far,
carried as ``inf``). Any other cell must parse as a finite float: a NaN, an infinity, a word
or a missing cell raises :class:`CsvCellError` naming the 1-based data row (the header is not
counted) and the column.

Output: the header ``OUTPUT_HEADER``, one row per input row, floats as Python's ``repr``
(shortest string that reads back to the same double).

Rows are read and written in chunks, so memory does not grow with the file.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from itertools import islice
from typing import TextIO

import numpy as np
import numpy.typing as npt

from services.intention.behavior_map import BEHAVIORS
from services.intention.estimator import BatchInputs, BatchResult
from tools.estimate.sources import InputChunk

FloatArray = npt.NDArray[np.float64]

INPUT_COLUMNS = ("t", "fx", "fy", "fz", "step_length", "distance", "velocity")
OUTPUT_HEADER = (
    "t,movement,arm,risk,movement_corrected,arm_corrected,risk_corrected,behavior,raw_behavior"
)
DEFAULT_CHUNK_ROWS = 65_536


class CsvError(ValueError):
    """Base of the errors of this module."""


class CsvHeaderError(CsvError):
    """No header row, or a required column missing from it."""


class CsvCellError(CsvError):
    """A bad or missing cell; ``row`` is the 1-based data row (header not counted)."""

    def __init__(self, row: int, column: str, problem: str) -> None:
        super().__init__(
            f"data row {row} (1-based, header not counted), column '{column}': {problem}"
        )
        self.row = row
        self.column = column


def _column_indices(header: Sequence[str]) -> dict[str, int]:
    names = [name.strip() for name in header]
    missing = [c for c in INPUT_COLUMNS if c not in names]
    if missing:
        raise CsvHeaderError(f"header row: required column(s) missing: {', '.join(missing)}")
    return {c: names.index(c) for c in INPUT_COLUMNS}


def _cell_problem(cell: str) -> str:
    shown = cell if len(cell) <= 40 else cell[:37] + "..."
    return f"{shown!r} is not a finite number"


def _parse_slow(cells: Sequence[str], column: str, first_row: int, allow_empty: bool) -> FloatArray:
    """Cell by cell, to find the first bad one (or to map empty distances to inf)."""
    values = np.empty(len(cells), dtype=np.float64)
    for k, cell in enumerate(cells):
        if allow_empty and not cell.strip():
            values[k] = math.inf
            continue
        try:
            value = float(cell)
        except ValueError:
            raise CsvCellError(first_row + k, column, _cell_problem(cell)) from None
        if not math.isfinite(value):
            raise CsvCellError(first_row + k, column, _cell_problem(cell))
        values[k] = value
    return values


def _parse_column(
    cells: Sequence[str], column: str, first_row: int, allow_empty: bool
) -> FloatArray:
    """Fast path: ``float`` on every cell; on any failure, parse cell by cell to locate it."""
    try:
        values: FloatArray = np.fromiter(map(float, cells), dtype=np.float64, count=len(cells))
    except ValueError:
        return _parse_slow(cells, column, first_row, allow_empty)
    finite = np.isfinite(values)
    if not finite.all():
        k = int(np.argmin(finite))
        raise CsvCellError(first_row + k, column, _cell_problem(cells[k]))
    return values


def _check_lengths(rows: list[list[str]], index: dict[str, int], first_row: int) -> None:
    need = max(index.values()) + 1
    if min(map(len, rows)) >= need:
        return
    for k, row in enumerate(rows):
        for column in INPUT_COLUMNS:
            if index[column] >= len(row):
                raise CsvCellError(first_row + k, column, "missing cell")


def _parse_rows(rows: list[list[str]], index: dict[str, int], first_row: int) -> InputChunk:
    _check_lengths(rows, index, first_row)
    # zip(*rows) transposes in C; rows are at least as long as the highest needed index.
    transposed = list(zip(*rows, strict=False))
    columns = {
        name: _parse_column(transposed[i], name, first_row, allow_empty=name == "distance")
        for name, i in index.items()
    }
    return InputChunk(
        t_s=columns["t"],
        inputs=BatchInputs(
            fx_n=columns["fx"],
            fy_n=columns["fy"],
            fz_n=columns["fz"],
            step_length_mm=columns["step_length"],
            distance_m=columns["distance"],
            velocity_mps=columns["velocity"],
        ),
    )


def read_input_csv(stream: TextIO, chunk_rows: int = DEFAULT_CHUNK_ROWS) -> Iterator[InputChunk]:
    """Yield the samples of an input CSV in chunks of at most ``chunk_rows`` rows."""
    reader = csv.reader(stream)
    header = next(reader, None)
    if header is None:
        raise CsvHeaderError("empty input: no header row")
    index = _column_indices(header)
    first_row = 1
    while rows := list(islice(reader, chunk_rows)):
        yield _parse_rows(rows, index, first_row)
        first_row += len(rows)


def format_rows(t_s: FloatArray, result: BatchResult) -> str:
    """Output rows for one chunk, each ending in a newline (pure: may run in a worker)."""
    if len(result) == 0:
        return ""
    floats = (
        t_s,
        result.movement,
        result.arm,
        result.risk,
        result.movement_corrected,
        result.arm_corrected,
        result.risk_corrected,
    )
    columns = [list(map(repr, column.tolist())) for column in floats]
    columns.append([BEHAVIORS[code] for code in result.behavior.tolist()])
    columns.append([BEHAVIORS[code] for code in result.raw_behavior.tolist()])
    return "\n".join(map(",".join, zip(*columns, strict=True))) + "\n"
