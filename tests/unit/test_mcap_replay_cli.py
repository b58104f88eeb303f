"""``lfr replay``: argument handling, bad files (exit 2) and the progress bar; no bus needed."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from mcapkit.sink import McapSink, SinkParams
from services.replay.cli import register, settings_from_args

T0_NS = 1_767_225_600_000_000_000


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lfr")
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_arguments_land_in_the_settings(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("LFR_CONFIG_DIR", str(tmp_path))
    args = _parser().parse_args(
        [
            "replay",
            "x.mcap",
            "--rate",
            "max",
            "--loop",
            "--start",
            "2.5",
            "--duration",
            "10",
            "--keys",
            "lfr/*/leader/**",
            "--robot",
            "r2",
        ]
    )
    settings = settings_from_args(args)
    assert (settings.file, settings.rate, settings.loop) == (Path("x.mcap"), None, True)
    assert (settings.start_s, settings.duration_s) == (2.5, 10.0)
    assert (settings.keys, settings.target_robot_id) == (("lfr/*/leader/**",), "r2")
    with pytest.raises(SystemExit):
        _parser().parse_args(["replay", "x.mcap", "--rate", "0"])


def test_bad_files_and_arguments_exit_2(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("LFR_CONFIG_DIR", str(tmp_path))
    sink = McapSink(SinkParams(directory=tmp_path / "rec"))
    sink.write("lfr/r1/k", b"{}", log_time_ns=T0_NS, publish_time_ns=T0_NS, sequence=0)
    sink.close()
    good = sink.stats.files[0]
    crashed = tmp_path / "crashed.mcap"
    crashed.write_bytes(good.read_bytes()[:40])
    cases = [
        ([str(tmp_path / "missing.mcap")], "missing.mcap"),
        ([str(crashed)], "nothing to recover"),  # 40 bytes: not one complete message
        ([str(good), "--robot", "Bad/Id"], "--robot Bad/Id: not allowed"),
        ([str(good), "--keys", "lfr//x"], "empty chunk"),
    ]
    for argv, expected in cases:
        args = _parser().parse_args(["replay", *argv])
        assert args.func(args) == 2, argv
        assert expected in capsys.readouterr().err, argv
