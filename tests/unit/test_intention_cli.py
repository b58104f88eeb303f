"""``lfr estimate`` and ``lfr plot`` against their CLI contract (the README's usage)."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from services.intention.estimator import (
    BatchEstimator,
    EstimateResult,
    EstimatorInputs,
    LiveEstimator,
)
from services.intention.params import EstimatorParams
from tools.estimate import cli
from tools.estimate.cli import main
from tools.estimate.csv_io import OUTPUT_HEADER, CsvCellError, read_input_csv

ROOT = Path(__file__).resolve().parents[2]
HEADER = "t,fx,fy,fz,step_length,distance,velocity,comment"


def write_input(path: Path, rows: int, seed: int = 0) -> list[list[str]]:
    rng = np.random.default_rng(seed)
    table = []
    for k in range(rows):
        d = "" if k % 9 == 0 else repr(float(rng.uniform(0.0, 1.5)))
        cells = [repr(k * 0.2), *(repr(float(f)) for f in rng.normal(0, 9, 3))]
        cells += [repr(float(rng.uniform(50, 450))), d, repr(float(rng.uniform(-0.1, 0.5))), "x"]
        table.append(cells)
    path.write_text(HEADER + "\n" + "\n".join(",".join(r) for r in table) + "\n")
    return table


def read_output(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        assert f.readline().rstrip("\n") == OUTPUT_HEADER
        f.seek(0)
        return list(csv.DictReader(f))


def live_reference(table: list[list[str]], params: EstimatorParams) -> list[EstimateResult]:
    est = LiveEstimator(params)
    out = []
    for k, c in enumerate(table):
        d = None if c[5] == "" else float(c[5])
        x = EstimatorInputs(float(c[1]), float(c[2]), float(c[3]), float(c[4]), ((d, float(c[6])),))
        out.append(est.step(x, k))
    return out


@pytest.mark.parametrize(
    ("flags", "params"),
    [
        ([], EstimatorParams()),
        (["--no-history"], EstimatorParams(use_history=False)),
        (["--risk-history", "conservative"], EstimatorParams(risk_history="conservative")),
    ],
)
def test_estimate_matches_the_live_path_row_by_row(
    tmp_path: Path, flags: list[str], params: EstimatorParams
) -> None:
    table = write_input(tmp_path / "in.csv", 250)
    out = tmp_path / "out.csv"
    assert main(["estimate", str(tmp_path / "in.csv"), "--output", str(out), *flags]) == 0
    rows = read_output(out)
    expected = live_reference(table, params)
    assert len(rows) == len(expected)
    for row, cells, e in zip(rows, table, expected, strict=True):
        assert row["t"] == repr(float(cells[0]))
        for name in (
            "movement",
            "arm",
            "risk",
            "movement_corrected",
            "arm_corrected",
            "risk_corrected",
        ):
            assert row[name] == repr(getattr(e, name))  # full precision: repr round-trips
        assert (row["behavior"], row["raw_behavior"]) == (e.behavior, e.raw_behavior)
        if "--no-history" in flags:
            assert row["movement_corrected"] == row["movement"]


def test_chunked_reading_carries_history(tmp_path: Path) -> None:
    write_input(tmp_path / "in.csv", 120)
    text = (tmp_path / "in.csv").read_text()

    def run(chunk_rows: int) -> list[float]:
        est = BatchEstimator(EstimatorParams())
        chunks = read_input_csv(io.StringIO(text), chunk_rows=chunk_rows)
        values: list[float] = np.concatenate(
            [est.run(c.inputs).arm_corrected for c in chunks]
        ).tolist()
        return values

    assert run(7) == run(1000)


@pytest.mark.parametrize(
    ("row", "column", "value", "where"),
    [
        (3, "fx", "nan", "data row 3"),
        (5, "velocity", "fast", "data row 5"),
        (2, "step_length", "", "data row 2"),
        (4, "distance", "NaN", "data row 4"),
        (6, "t", "inf", "data row 6"),
    ],
)
def test_bad_cell_exits_2_naming_row_and_column(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    row: int,
    column: str,
    value: str,
    where: str,
) -> None:
    table = write_input(tmp_path / "in.csv", 10)
    table[row - 1][HEADER.split(",").index(column)] = value
    (tmp_path / "in.csv").write_text(HEADER + "\n" + "\n".join(",".join(r) for r in table) + "\n")
    out = tmp_path / "out.csv"
    assert main(["estimate", str(tmp_path / "in.csv"), "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert where in err and f"'{column}'" in err
    assert list(tmp_path.iterdir()) == [tmp_path / "in.csv"]  # no partial or temporary file


def test_missing_cell_and_missing_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "in.csv"
    path.write_text("t,fx,fy,fz,step_length,distance,velocity\n0,1,2,3,100,,0\n0.2,1,2,3,100\n")
    assert main(["estimate", str(path), "--output", str(tmp_path / "o.csv")]) == 2
    assert "data row 2" in capsys.readouterr().err
    path.write_text("t,fx,fy,step_length,distance,velocity\n0,1,2,100,,0\n")
    assert main(["estimate", str(path), "--output", str(tmp_path / "o.csv")]) == 2
    assert "fz" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_error_keeps_an_existing_output_untouched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cli, "CHUNK_ROWS", 32)  # several chunks: the format worker runs
    table = write_input(tmp_path / "in.csv", 300)
    out = tmp_path / "out.csv"
    out.write_text("previous\n")
    table[-1][1] = "oops"
    (tmp_path / "in.csv").write_text(HEADER + "\n" + "\n".join(",".join(r) for r in table) + "\n")
    assert main(["estimate", str(tmp_path / "in.csv"), "--output", str(out)]) == 2
    assert out.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv", "out.csv"]


def test_multi_chunk_output_equals_single_chunk_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_input(tmp_path / "in.csv", 300, seed=3)
    outputs = []
    for rows in (10_000, 32, 7):
        monkeypatch.setattr(cli, "CHUNK_ROWS", rows)
        out = tmp_path / f"out{rows}.csv"
        assert main(["estimate", str(tmp_path / "in.csv"), "--output", str(out)]) == 0
        outputs.append(out.read_bytes())
    assert outputs[0].count(b"\n") == 301
    assert outputs[1] == outputs[0] and outputs[2] == outputs[0]


def test_empty_distance_is_far(tmp_path: Path) -> None:
    path = tmp_path / "in.csv"
    path.write_text(
        "t,fx,fy,fz,step_length,distance,velocity\n0,12,0,0,450,,0\n0.2,12,0,0,450,5.0,0\n"
    )
    assert main(["estimate", str(path), "--output", str(tmp_path / "o.csv"), "--no-history"]) == 0
    rows = read_output(tmp_path / "o.csv")
    assert rows[0]["risk"] == rows[1]["risk"] == "-1.0"
    assert rows[0]["behavior"] == "move"


def test_bad_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_input(tmp_path / "in.csv", 3)
    (tmp_path / "bad.yaml").write_text("gain_arm: [1]\n")
    code = main(
        [
            "estimate",
            str(tmp_path / "in.csv"),
            "--output",
            str(tmp_path / "o.csv"),
            "--config",
            str(tmp_path / "bad.yaml"),
        ]
    )
    assert code == 2
    assert "gain_arm" in capsys.readouterr().err


def test_cell_error_attributes() -> None:
    text = (
        "t,fx,fy,fz,step_length,distance,velocity\n" + "0,0,0,0,100,,0\n" * 4 + "0,0,0,x,100,,0\n"
    )
    with pytest.raises(CsvCellError) as info:
        list(read_input_csv(io.StringIO(text), chunk_rows=2))
    assert (info.value.row, info.value.column) == (5, "fz")


def test_module_entry_point_runs(tmp_path: Path) -> None:
    write_input(tmp_path / "in.csv", 5)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.estimate.cli",
            "estimate",
            str(tmp_path / "in.csv"),
            "--output",
            str(tmp_path / "o.csv"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert len(read_output(tmp_path / "o.csv")) == 5
