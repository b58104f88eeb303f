"""``lfr replay`` and ``lfr recordings info`` on what a new user hands them: a file that is no
recording, an empty or truncated one, an option out of range. Each is one line on stderr that
names the file or the option and what would be right, and a non-zero exit; no traceback."""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path

import pytest
from rich.console import Console

from mcapkit.sink import McapSink, SinkParams
from services.replay import cli as replay_cli
from services.replay.service import selection_of
from services.replay.source import Progress
from tools import recordings

T0_NS = 1_767_225_600_000_000_000
S = 1_000_000_000


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lfr")
    subparsers = parser.add_subparsers(dest="command", required=True)
    replay_cli.register(subparsers)
    recordings.register(subparsers)
    return parser


def _run(*argv: str) -> int:
    args = _parser().parse_args(list(argv))
    code: int = args.func(args)
    return code


def _good(tmp_path: Path) -> Path:
    """A complete 10 s recording of two keys."""
    sink = McapSink(SinkParams(directory=tmp_path / "rec"))
    for i in range(11):
        payload = json.dumps({"header": {"stamp_ns": T0_NS + i * S, "seq": i, "source": "t"}})
        for key in ("lfr/r1/leader/force", "lfr/r1/follower/state"):
            sink.write(
                key, payload.encode(), log_time_ns=T0_NS + i * S, publish_time_ns=T0_NS, sequence=i
            )
    sink.close()
    return sink.stats.files[0]


@pytest.fixture(autouse=True)
def _config_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LFR_CONFIG_DIR", str(tmp_path))


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err and "pydantic" not in err, err
    return err


def test_a_short_text_file_is_not_an_mcap_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")  # 6 bytes of text
    assert _run("replay", str(text)) == 2
    err = _one_line(capsys)
    assert "notes.mcap" in err and "not an MCAP file" in err and "--recover" not in err


def test_an_empty_file_gets_no_recover_advice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty.mcap"
    empty.touch()
    assert _run("replay", str(empty)) == 2
    err = _one_line(capsys)
    assert "empty" in err and "--recover" not in err
    assert _run("recordings", "info", str(empty)) == 2
    err = _one_line(capsys)
    assert "empty.mcap" in err and "empty" in err


def test_a_truncated_file_says_so_and_how_much_recover_saves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _good(tmp_path)
    cut = tmp_path / "cut.mcap"
    data = good.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert _run("replay", str(cut)) == 2
    err = _one_line(capsys)
    assert "cut.mcap" in err and "truncated" in err and "--recover" in err
    assert "exceeds" not in err and "length" not in err


@pytest.mark.parametrize(
    ("option", "value", "expected"),
    [
        ("--robot", "R9", "--robot R9"),
        ("--duration", "0", "--duration 0"),
        ("--start", "-5", "--start -5"),
        ("--keys", "lfr//x", "--keys lfr//x"),
    ],
)
def test_a_bad_option_is_one_line_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, value: str, expected: str
) -> None:
    good = _good(tmp_path)
    assert _run("replay", str(good), f"{option}={value}") == 2
    err = _one_line(capsys)
    assert err.startswith(f"lfr replay: {expected}: "), err
    assert "errors.pydantic.dev" not in err and "validation error" not in err


def test_start_past_the_end_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = _good(tmp_path)
    assert _run("replay", str(good), "--start", "99") == 2
    err = _one_line(capsys)
    assert "--start 99" in err and "10.0 s" in err


def test_keys_that_match_nothing_say_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = _good(tmp_path)
    assert _run("replay", str(good), "--keys", "leader/nothing") == 2
    err = _one_line(capsys)
    assert "--keys leader/nothing" in err and "lfr/r1/leader/force" in err


def test_relative_keys_are_under_the_recorded_robot(tmp_path: Path) -> None:
    args = _parser().parse_args(["replay", str(_good(tmp_path)), "--keys", "leader/force"])
    selection = selection_of(replay_cli.settings_from_args(args))
    assert selection.wants("lfr/r1/leader/force")
    assert not selection.wants("lfr/r1/follower/state")
    assert selection.wants("lfr/r2/leader/force")


def test_progress_off_a_terminal_is_one_final_line_without_carriage_returns() -> None:
    stream = io.StringIO()
    console = Console(file=stream, force_terminal=False, width=100)
    with replay_cli.ProgressView(console) as view:
        for i in range(500):
            view.update(Progress(sent=i, offset_ns=i * S // 50, period_ns=10 * S, iteration=0))
        view.update(Progress(sent=500, offset_ns=10 * S, period_ns=10 * S, iteration=0))
    text = stream.getvalue()
    assert "\r" not in text and text.count("\n") == 1, repr(text)
    assert "500 msgs" in text and "10.0/10.0 s" in text


def test_progress_on_a_terminal_is_redrawn_in_place() -> None:
    stream = io.StringIO()
    console = Console(file=stream, force_terminal=True, width=100)
    with replay_cli.ProgressView(console) as view:
        view.update(Progress(sent=1, offset_ns=S, period_ns=10 * S, iteration=0))
        view.refresh()
        view.update(Progress(sent=2, offset_ns=2 * S, period_ns=10 * S, iteration=0))
        view.refresh()
    assert "\r" in stream.getvalue() or "\x1b[" in stream.getvalue()


def test_progress_text_names_time_messages_and_loop() -> None:
    text = replay_cli.progress_text(Progress(120, 5 * S, 10 * S, 2))
    assert text == "5.0/10.0 s  120 msgs  loop 3"
