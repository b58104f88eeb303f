"""``lfr recordings info|check``: output and exit codes on good, cut and bad files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from mcapkit.check import check
from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from tools.recordings import register

T0_NS = 1_767_225_600_000_000_000


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="lfr")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


def _recording(tmp_path: Path) -> Path:
    sink = McapSink(
        SinkParams(directory=tmp_path, chunk_size_bytes=2048), {"lfr": {"profile": "sim"}}
    )
    for i in range(400):  # 4 s: force at 100 Hz, estimates at 5 Hz
        t_ns = T0_NS + i * 10_000_000
        body = json.dumps({"header": {"seq": i}}).encode()
        sink.write(
            "lfr/r1/leader/force",
            body,
            log_time_ns=t_ns,
            publish_time_ns=t_ns,
            sequence=i,
            schema=SchemaSpec("ForceSample", "{}"),
        )
        if i % 20 == 0:
            sink.write(
                "lfr/r1/intention/estimate",
                body,
                log_time_ns=t_ns,
                publish_time_ns=t_ns,
                sequence=i // 20,
                schema=SchemaSpec("IntentionEstimate", "{}"),
            )
    sink.close()
    return sink.stats.files[0]


def test_info_lists_channels_counts_rates_duration_and_schemas(tmp_path, capsys) -> None:
    path = _recording(tmp_path)
    assert _run(["recordings", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "duration:    3.990 s" in out
    assert "messages:    420 in" in out and "(zstd)" in out
    force = next(line for line in out.splitlines() if "lfr/r1/leader/force" in line)
    assert "400 msgs" in force and "100.25 Hz" in force and "ForceSample" in force
    estimate = next(line for line in out.splitlines() if "intention/estimate" in line)
    assert "20 msgs" in estimate and "IntentionEstimate" in estimate
    assert "metadata:    lfr" in out


def test_info_on_a_crashed_file_scans_it(tmp_path, capsys) -> None:
    data = _recording(tmp_path).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert _run(["recordings", "info", str(cut)]) == 0
    out = capsys.readouterr().out
    assert "indexed:     NO" in out
    assert f"messages:    {check(cut).message_count} in" in out


def test_check_exit_codes_and_recover(tmp_path, capsys) -> None:
    path = _recording(tmp_path)
    assert _run(["recordings", "check", str(path)]) == 0
    assert ": complete" in capsys.readouterr().out
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:3000])
    assert _run(["recordings", "check", str(cut)]) == 3
    assert "INCOMPLETE" in capsys.readouterr().out
    out = tmp_path / "recovered.mcap"
    assert _run(["recordings", "check", str(cut), "--recover", str(out)]) == 3
    assert f"recovered {check(cut).message_count} messages" in capsys.readouterr().out
    assert _run(["recordings", "check", str(out)]) == 0


@pytest.mark.parametrize("verb", ["info", "check"])
def test_bad_files_exit_2_with_a_message(tmp_path, capsys, verb: str) -> None:
    assert _run(["recordings", verb, str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("hello, not an mcap file")
    assert _run(["recordings", verb, str(tmp_path / "notes.txt")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
