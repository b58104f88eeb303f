"""Labels of a recording (tools.quality.labels), the recording split of ``lfr tune`` and the
session a labelled recording becomes (pure parts: no recording read here)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from schemas.messages import Behavior
from services.intention.behavior_map import BEHAVIORS, MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchInputs, EstimatorInputs, LiveEstimator
from services.intention.params import EstimatorParams
from services.scenario import load_scenario
from tools.quality.campaign import generate_session
from tools.quality.cli import LABELS_NOTES
from tools.quality.cli import main as quality_main
from tools.quality.labels import (
    INTENTIONS,
    Label,
    LabelError,
    check_against,
    format_labels,
    from_scenario,
    intention_at,
    parse_labels,
    sidecar,
)
from tools.quality.metrics import estimate_session
from tools.quality.recorded import labelled_session
from tools.quality.tune import SplitError, split_recordings

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
HEADER = "kind,start_s,end_s,intention\n"
GOOD = (
    "# hand-written\n"
    + HEADER
    + "change,4.0,,operate_arm\n"
    + "\n"
    + "misoperation,12,13.5,operate_arm\n"
    + "change,20,,move\n"
)


def error_of(text: str) -> str:
    with pytest.raises(LabelError) as caught:
        parse_labels(text, "f.csv")
    return str(caught.value)


def test_a_good_file_parses_with_its_rows() -> None:
    labels = parse_labels(GOOD, "f.csv")
    assert [(x.kind, x.start_s, x.end_s, x.intention, x.row) for x in labels] == [
        ("change", 4.0, None, Behavior.OPERATE_ARM, 3),
        ("misoperation", 12.0, 13.5, Behavior.OPERATE_ARM, 5),
        ("change", 20.0, None, Behavior.MOVE, 6),
    ]


def test_the_format_reads_back() -> None:
    labels = parse_labels(GOOD)
    again = parse_labels(format_labels(labels))
    assert [(x.kind, x.start_s, x.end_s, x.intention) for x in again] == [
        (x.kind, x.start_s, x.end_s, x.intention) for x in labels
    ]


def test_intentions_are_the_behaviors_an_operator_can_mean() -> None:
    assert set(INTENTIONS) == set(Behavior) - {
        Behavior.AVOID_DURING_MOVEMENT,
        Behavior.AVOID_DURING_ARM_OPERATION,
    }


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        ("jump,1,,move", "f.csv row 2, column kind: 'jump' is not one of misoperation, change"),
        ("change,1,,Move", "f.csv row 2, column intention: 'Move'"),
        ("change,1,,avoid_during_movement", "row 2, column intention: 'avoid_during_movement'"),
        ("change,one,,move", "f.csv row 2, column start_s: 'one' is not a number"),
        ("change,-1,,move", "f.csv row 2, column start_s: '-1' must be a finite number >= 0"),
        ("change,nan,,move", "f.csv row 2, column start_s"),
        ("change,1,2,move", "f.csv row 2, column end_s: a change is an instant"),
        ("misoperation,1,,stop", "f.csv row 2, column end_s: a misoperation needs an end"),
        ("misoperation,2,1,stop", "f.csv row 2, column end_s: 1 is not after 2"),
        ("change,1,move", "f.csv row 2, column intention: 3 cells, expected 4"),
    ],
)
def test_a_bad_cell_is_named_by_row_and_column(row: str, expected: str) -> None:
    assert expected in error_of(HEADER + row + "\n")


def test_a_bad_header_and_an_empty_file_are_refused() -> None:
    assert "f.csv row 1, column kind: header must be" in error_of("kind,start,end,intention\n")
    assert "f.csv row 1, column kind: empty file" in error_of("# nothing\n")


def test_the_rules_between_labels_name_the_row() -> None:
    overlap = HEADER + "misoperation,1,3,stop\nmisoperation,2,4,stop\n"
    assert "f.csv row 3, column start_s: overlaps the misoperation of row 2" in error_of(overlap)
    order = HEADER + "change,5,,move\nchange,2,,stop\n"
    assert "f.csv row 3, column start_s: changes must come in increasing time" in error_of(order)
    same = HEADER + "change,5,,move\nchange,6,,move\n"
    assert "f.csv row 3, column intention: the intention is already move" in error_of(same)
    first_stop = HEADER + "change,5,,stop\n"
    assert "row 2, column intention: the intention is already stop" in error_of(first_stop)
    inside = HEADER + "change,1,,move\nmisoperation,2,4,move\nchange,3,,stop\n"
    assert "f.csv row 4, column start_s: a change inside the misoperation of row 3" in error_of(
        inside
    )
    held = HEADER + "change,1,,move\nmisoperation,2,4,operate_arm\n"
    assert "f.csv row 3, column intention: the intention in force at 2 s is move" in error_of(held)


def test_a_label_past_the_recording_end_names_its_row_and_column() -> None:
    labels = parse_labels(HEADER + "change,1,,move\nmisoperation,5,31,move\n", "f.csv")
    check_against(labels, 31.0, "f.csv")
    with pytest.raises(LabelError, match=r"f.csv row 3, column end_s: 31 s is past"):
        check_against(labels, 30.0, "f.csv")


def test_the_intention_in_force_is_stop_before_the_first_change() -> None:
    labels = parse_labels(GOOD)
    assert intention_at(labels, 3.9) == Behavior.STOP
    assert intention_at(labels, 4.0) == Behavior.OPERATE_ARM
    assert intention_at(labels, 25.0) == Behavior.MOVE


def test_the_sidecar_sits_beside_the_recording() -> None:
    assert sidecar(Path("/d/r.mcap")) == Path("/d/r.mcap.labels.csv")


def test_scenario1_labels_are_its_segments_from_the_start() -> None:
    labels = from_scenario(load_scenario(SCENARIOS / "scenario1_foot_slip.yaml"), 5.5)
    # 4 s without grip force (stop), 8 s of arm work, the 1 s foot slip, 8 s of arm work.
    assert [(x.kind, x.start_s, x.end_s, x.intention) for x in labels] == [
        ("change", 9.5, None, Behavior.OPERATE_ARM),
        ("misoperation", 17.5, 18.5, Behavior.OPERATE_ARM),
    ]


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_scenario_misoperation_labels_are_its_misoperation_segments(path: Path) -> None:
    scenario = load_scenario(path)
    labels = from_scenario(scenario, 2.0)
    parse_labels(format_labels(labels))  # consistent by the file rules too
    spans: list[tuple[float, float]] = []
    at = 2.0
    for segment in scenario.segments:
        if segment.misoperation:
            if spans and spans[-1][1] == pytest.approx(at):
                spans[-1] = (spans[-1][0], at + segment.duration_s)
            else:
                spans.append((at, at + segment.duration_s))
        at += segment.duration_s
    found = [(x.start_s, x.end_s) for x in labels if x.kind == "misoperation"]
    assert len(found) == len(spans)
    for (start, end), (want_start, want_end) in zip(found, spans, strict=True):
        assert start == pytest.approx(want_start)
        assert end == pytest.approx(want_end)
    for label in labels:  # each label's intention is its segment's, or stop without grip
        if label.kind == "misoperation":
            assert label.intention == intention_at(labels, label.start_s)


def test_scenario3_opens_with_a_change_into_move() -> None:
    labels = from_scenario(load_scenario(SCENARIOS / "scenario3_obstacle.yaml"), 1.25)
    assert [(x.kind, x.start_s, x.intention) for x in labels] == [("change", 1.25, Behavior.MOVE)]


def test_the_split_is_seeded_and_keeps_one_in_each_set() -> None:
    names = [f"r{k}.mcap" for k in range(10)]
    tuning, held = split_recordings(names, 0.3, 7)
    assert len(held) == 3 and sorted(tuning + held) == sorted(names)
    assert split_recordings(list(reversed(names)), 0.3, 7) == (tuning, held)
    assert split_recordings(names, 0.3, 8) != (tuning, held)
    assert split_recordings(["a.mcap", "b.mcap"], 0.01, 0)[1] != []
    assert split_recordings(names, 0.3, 0, ["r4.mcap"]) == (
        [n for n in names if n != "r4.mcap"],
        ["r4.mcap"],
    )


@pytest.mark.parametrize(
    ("names", "share", "held", "message"),
    [
        (["a.mcap"], 0.3, (), "1 labelled recordings: need at least one to tune on"),
        (["a.mcap", "b.mcap"], 0.3, ("a.mcap", "b.mcap"), "need at least one to tune on"),
        (["a.mcap", "b.mcap"], 0.3, ("c.mcap",), "held-out c.mcap: not a labelled recording"),
        (["a.mcap", "b.mcap"], 1.0, (), "held-out share 1: must be between 0 and 1"),
    ],
)
def test_a_split_without_both_sets_is_refused(
    names: list[str], share: float, held: tuple[str, ...], message: str
) -> None:
    with pytest.raises(SplitError, match=message):
        split_recordings(names, share, 0, held)


def test_a_labelled_session_puts_bursts_and_changes_on_the_samples() -> None:
    times = np.arange(50, dtype=np.float64) * 0.2 + 0.1  # samples at 0.1, 0.3, ... 9.9 s
    zeros = np.zeros(50)
    inputs = BatchInputs(zeros, zeros, zeros, zeros, np.full(50, np.inf), zeros)
    labels = [
        Label("change", 1.0, None, Behavior.OPERATE_ARM),
        Label("misoperation", 3.0, 4.0, Behavior.OPERATE_ARM),
        Label("change", 6.0, None, Behavior.MOVE),
    ]
    session = labelled_session(times, inputs, labels, 0.2, 3)
    assert len(session) == 50 and session.seed == 3
    assert [(c.index, c.end, c.intention, c.previous) for c in session.changes] == [
        (5, 30, OPERATE_ARM, STOP),
        (30, 50, MOVE, OPERATE_ARM),
    ]
    (burst,) = session.bursts
    assert (burst.start, burst.end, burst.intention) == (15, 20, OPERATE_ARM)
    assert burst.kind == "labelled"
    assert burst.since_change_s == pytest.approx(2.0)
    assert session.intention[4] == STOP and session.intention[5] == OPERATE_ARM
    assert session.intention[29] == OPERATE_ARM and session.intention[30] == MOVE


def test_the_campaign_report_carries_the_labelled_tuning_notes(tmp_path: Path) -> None:
    report = tmp_path / "quality.md"
    assert quality_main(["campaign", "--seeds", "1000", "--report", str(report)]) == 0
    text = report.read_text(encoding="utf-8")
    measured = text.index("## How it is measured")
    labelled = text.index("## Tuning from labelled recordings")
    assert measured < labelled
    assert "##" not in text[measured + 2 : labelled]  # right after the notes, nothing between
    assert LABELS_NOTES in text


@pytest.mark.parametrize("method", ["paper", "adaptive"])
def test_stale_samples_score_as_the_live_service_answers_them(method: str) -> None:
    session = generate_session(3)
    stale = np.zeros(len(session), dtype=np.bool_)
    stale[[40, 41, 90, len(session) - 1]] = True
    marked = dataclasses.replace(session, stale=stale)
    params = EstimatorParams(method=method)
    behavior, raw = estimate_session(params, marked)
    live = LiveEstimator(params)
    inputs = session.inputs
    expected = []
    for k in range(len(session)):
        sample = EstimatorInputs(
            float(inputs.fx_n[k]),
            float(inputs.fy_n[k]),
            float(inputs.fz_n[k]),
            float(inputs.step_length_mm[k]),
            (
                (
                    None if np.isinf(inputs.distance_m[k]) else float(inputs.distance_m[k]),
                    float(inputs.velocity_mps[k]),
                ),
            ),
        )
        result = live.step(None if stale[k] else sample, k * 200_000_000)
        expected.append((BEHAVIORS.index(result.behavior), BEHAVIORS.index(result.raw_behavior)))
    assert list(zip(behavior.tolist(), raw.tolist(), strict=True)) == expected
    plain, _ = estimate_session(params, session)
    assert not np.array_equal(plain, behavior)  # the stale stops and resets made a difference


def test_holdout_files_need_recordings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["tune", "--method", "paper", "--holdout-files", "a.mcap"]
    assert quality_main([*argv, "--output", str(tmp_path / "x.yaml")]) == 2
    assert "--holdout-files: only with --recordings" in capsys.readouterr().err
    assert not (tmp_path / "x.yaml").exists()
