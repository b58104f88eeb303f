"""``lfr campaign`` and ``lfr tune`` through their main(argv), and ``lfr estimate --method``."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from services.intention.params import load_params
from tools.estimate import cli as intention_cli
from tools.quality.cli import SeedsError, main, parse_seeds

ROOT = Path(__file__).resolve().parents[2]


def test_parse_seeds_takes_ranges_and_lists() -> None:
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    for bad in ("3-1", "a", "1-", "-2"):
        with pytest.raises(SeedsError):
            parse_seeds(bad)


def test_campaign_writes_the_report_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "quality.md"
    code = main(
        ["campaign", "--seeds", "0-5", "--methods", "paper,adaptive", "--report", str(report)]
    )
    assert code == 0
    table = capsys.readouterr().out
    assert [line.split("|")[1].strip() for line in table.splitlines()[2:]] == [
        "no_history",
        "paper",
        "adaptive",
    ]
    text = report.read_text(encoding="utf-8")
    assert "lfr campaign --seeds 0-5 --report" in text
    for name in ("length", "since"):
        assert (tmp_path / "plots" / f"quality_suppression_{name}.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "quality_follow_delay.png").is_file()


def test_campaign_rejects_an_unknown_method(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "--seeds", "0", "--methods", "magic"]) == 2
    assert "unknown method 'magic'" in capsys.readouterr().err


def test_tune_writes_a_loadable_config_and_reports_held_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    output = tmp_path / "tuned" / "adaptive.yaml"
    argv = ["tune", "--method", "adaptive", "--seeds", "0-3", "--holdout", "10-13"]
    code = main([*argv, "--trials", "4", "--output", str(output)])
    assert code in (0, 1)
    params = load_params(output)
    assert params.method == "adaptive"
    text = output.read_text(encoding="utf-8")
    assert "# Held-out seeds 10-13: suppression" in text
    assert "Held-out seeds 10-13" in capsys.readouterr().out


def test_tune_refuses_overlapping_seeds(tmp_path: Path) -> None:
    argv = ["tune", "--method", "paper", "--seeds", "0-3", "--holdout", "3-5"]
    assert main([*argv, "--output", str(tmp_path / "x.yaml")]) == 2
    assert not (tmp_path / "x.yaml").exists()


def _behaviors(path: Path) -> list[str]:
    with path.open(encoding="utf-8", newline="") as stream:
        return [row["behavior"] for row in csv.DictReader(stream)]


def test_estimate_method_adaptive_suppresses_the_paper_scenario_1_slip(tmp_path: Path) -> None:
    scenario = ROOT / "config" / "scenarios" / "scenario1_foot_slip.yaml"
    outputs = {}
    for method in ("paper", "adaptive"):
        out = tmp_path / f"{method}.csv"
        assert (
            intention_cli.main(
                ["estimate", str(scenario), "--output", str(out), "--method", method]
            )
            == 0
        )
        outputs[method] = _behaviors(out)
    default = tmp_path / "default.csv"
    assert intention_cli.main(["estimate", str(scenario), "--output", str(default)]) == 0
    assert _behaviors(default) == outputs["paper"]
    slip = slice(60, 70)  # 12 s .. 14 s: the 1 s slip and 1 s after it
    assert "move" not in outputs["adaptive"][slip]
