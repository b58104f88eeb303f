"""``lfr label`` and ``lfr tune --recordings`` on the shipped recordings (made by
scripts/make_recordings.py with ``lfr sim --scenario``, so their labels are known: the scenario
files). The recordings are copied, never labelled in place."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from schemas.messages import Behavior
from services.intention.params import EstimatorParams, load_params
from tools.cli import main as lfr
from tools.quality.label_cli import attached
from tools.quality.labels import sidecar
from tools.quality.metrics import score_method
from tools.quality.recorded import _recorded_inputs, session_from_recording

REPO = Path(__file__).resolve().parents[2]
NAMES = ("scenario1_foot_slip", "scenario2_legs_closed", "scenario3_obstacle")


def scenario(name: str) -> str:
    return str(REPO / "config" / "scenarios" / f"{name}.yaml")


@pytest.fixture(scope="module")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The three shipped recordings, labelled from their scenarios, in one directory."""
    directory = tmp_path_factory.mktemp("labelled")
    for name in NAMES:
        copy = directory / f"{name}.mcap"
        shutil.copy(REPO / "recordings" / f"{name}.mcap", copy)
        assert lfr(["label", str(copy), "--from-scenario", scenario(name)]) == 0
    return directory


def test_labels_from_the_scenario_sit_on_the_recorded_foot_slip(labelled: Path) -> None:
    labels = attached(labelled / "scenario1_foot_slip.mcap")
    assert labels is not None
    change, slip = labels
    assert (change.kind, change.intention) == ("change", Behavior.OPERATE_ARM)
    assert (slip.kind, slip.intention) == ("misoperation", Behavior.OPERATE_ARM)
    assert slip.end_s is not None
    # The scenario's segment times: 4 s idle, 8 s of arm work, then the 1 s slip.
    assert slip.start_s - change.start_s == pytest.approx(8.0)
    assert slip.end_s - slip.start_s == pytest.approx(1.0)
    # ... and they fall where the recorded inputs do it: force on, step length up and down.
    force_t, force, step_t, step = _recorded_inputs(labelled / "scenario1_foot_slip.mcap")
    magnitude = np.linalg.norm(force, axis=1)
    assert magnitude[force_t < change.start_s - 0.05].max() < 2.0
    assert magnitude[(force_t > change.start_s + 0.05) & (force_t < slip.start_s)].min() > 10.0
    inside = (step_t > slip.start_s + 0.05) & (step_t < slip.end_s - 0.05)
    assert step[inside].min() > 350.0
    around = ((step_t > slip.start_s - 1) & (step_t < slip.start_s - 0.05)) | (
        (step_t > slip.end_s + 0.05) & (step_t < slip.end_s + 1)
    )
    assert step[around].max() < 200.0


def test_print_the_attached_labels(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert lfr(["label", str(labelled / "scenario2_legs_closed.mcap")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "kind,start_s,end_s,intention"
    assert [line.split(",")[0] for line in lines[1:]] == ["change", "misoperation"]
    assert lines[2].endswith(",move")


def test_a_scenario_the_recording_does_not_play_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "r.mcap"
    shutil.copy(REPO / "recordings" / "scenario1_foot_slip.mcap", copy)
    assert lfr(["label", str(copy), "--from-scenario", scenario("scenario2_legs_closed")]) == 2
    assert "does not fit" in capsys.readouterr().err
    assert not sidecar(copy).exists()


def test_a_label_outside_the_recording_is_refused_naming_the_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "r.mcap"
    shutil.copy(REPO / "recordings" / "scenario1_foot_slip.mcap", copy)
    labels = tmp_path / "labels.csv"
    labels.write_text("kind,start_s,end_s,intention\nchange,2,,move\nchange,29.5,,stop\n")
    assert lfr(["label", str(copy), "--from", str(labels)]) == 2
    err = capsys.readouterr().err
    assert f"{labels} row 3, column start_s: 29.5 s is past the recording's end" in err
    assert not sidecar(copy).exists()
    assert lfr(["label", str(copy)]) == 1  # nothing attached
    labels.write_text("kind,start_s,end_s,intention\nchange,2,,move\nchange,28.5,,stop\n")
    assert lfr(["label", str(copy), "--from", str(labels)]) == 0
    assert sidecar(copy).read_text().splitlines()[1:] == ["change,2,,move", "change,28.5,,stop"]


def test_the_labels_score_the_recording_as_the_paper_reports_it(labelled: Path) -> None:
    path = labelled / "scenario1_foot_slip.mcap"
    labels = attached(path)
    assert labels is not None
    session = session_from_recording(path, labels)
    assert [b.end - b.start for b in session.bursts] == [5]  # 1 s at 0.2 s
    paper = score_method(EstimatorParams(), [session])
    no_history = score_method(EstimatorParams(use_history=False), [session])
    assert paper.suppression() == (1, 1)  # Fig. 15: the slip is held as arm operation
    assert no_history.suppression() == (0, 1)  # without history the raw move gets through
    assert len(paper.follows) == 1 and paper.follows[0].delay_s is not None


def test_tune_on_labelled_recordings_reports_the_held_out_ones(
    labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (labelled / "unlabelled.mcap").write_bytes(b"")  # skipped, not read: no labels beside it
    output = tmp_path / "paper.yaml"
    argv = ["tune", "--method", "paper", "--recordings", str(labelled), "--trials", "6"]
    held = "scenario1_foot_slip.mcap"
    capsys.readouterr()
    code = lfr([*argv, "--holdout-files", held, "--output", str(output)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "unlabelled.mcap: no labels, skipped" in captured.err
    out = captured.out.splitlines()
    assert out[1].startswith(
        "Tuning recordings scenario2_legs_closed.mcap,scenario3_obstacle.mcap: suppression"
    )
    assert out[2].startswith(f"Held-out recordings {held}: suppression ")
    assert "(1/1)" in out[2] and "(1 changes)" in out[2]
    assert out[3].startswith("Held-out, starting parameters: suppression 100.0 % (1/1)")
    params = load_params(output)
    assert params.method == "paper"
    assert output.read_text().splitlines()[2] == "# " + out[2]
    (labelled / "unlabelled.mcap").unlink()


def test_tune_draws_the_held_out_share_with_its_seed(
    labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "--method", "adaptive", "--recordings", str(labelled), "--trials", "2"]
    helds = set()
    for seed in range(4):
        capsys.readouterr()
        output = tmp_path / f"a{seed}.yaml"
        assert lfr([*argv, "--split-seed", str(seed), "--output", str(output)]) in (0, 1)
        line = capsys.readouterr().out.splitlines()[2]
        assert line.startswith("Held-out recordings scenario")
        helds.add(line.split(":")[0])
        assert load_params(output).method == "adaptive"
    assert len(helds) > 1  # the seed moves the held-out recording


def test_tune_needs_a_recording_on_each_side(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "scenario1_foot_slip.mcap"
    shutil.copy(REPO / "recordings" / "scenario1_foot_slip.mcap", copy)
    output = tmp_path / "x.yaml"
    argv = ["tune", "--method", "paper", "--recordings", str(tmp_path), "--output", str(output)]
    assert lfr(argv) == 2
    assert "no labelled recording" in capsys.readouterr().err
    assert lfr(["label", str(copy), "--from-scenario", scenario("scenario1_foot_slip")]) == 0
    capsys.readouterr()
    assert lfr(argv) == 2
    assert "1 labelled recordings: need at least one to tune on and one held out" in (
        capsys.readouterr().err
    )
    assert lfr([*argv, "--seeds", "0-3"]) == 2
    assert "--seeds/--holdout: not with --recordings" in capsys.readouterr().err
    assert not output.exists()


def test_a_bad_labels_file_stops_tune_naming_the_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in NAMES[:2]:
        shutil.copy(REPO / "recordings" / f"{name}.mcap", tmp_path / f"{name}.mcap")
    bad = sidecar(tmp_path / "scenario2_legs_closed.mcap")
    bad.write_text("kind,start_s,end_s,intention\nchange,3,,moving\n")
    sidecar(tmp_path / "scenario1_foot_slip.mcap").write_text("kind,start_s,end_s,intention\n")
    argv = ["tune", "--method", "paper", "--recordings", str(tmp_path)]
    assert lfr([*argv, "--output", str(tmp_path / "x.yaml")]) == 2
    assert f"{bad} row 2, column intention: 'moving'" in capsys.readouterr().err
