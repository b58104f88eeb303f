"""``lfr plot`` writes a two-panel PNG from each kind of input it accepts."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.unit.test_intention_cli import ROOT, write_input
from tools.estimate.cli import main


@pytest.mark.parametrize("source", ["scenario", "input", "estimate"])
def test_plot_writes_a_png(tmp_path: Path, source: str) -> None:
    scenario = ROOT / "config" / "scenarios" / "scenario1_foot_slip.yaml"
    if source == "scenario":
        path = scenario
    elif source == "input":
        path = tmp_path / "in.csv"
        write_input(path, 60)
    else:
        path = tmp_path / "est.csv"
        assert main(["estimate", str(scenario), "--output", str(path)]) == 0
    png = tmp_path / "plot.png"
    assert main(["plot", str(path), "--output", str(png), "--axes", "movement,risk"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000
