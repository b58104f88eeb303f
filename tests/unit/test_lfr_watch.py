"""``lfr watch``: the live table's labelled columns, and one clear line (non-zero exit) for an
endpoint that is malformed or where nothing answers."""

from __future__ import annotations

import argparse
import threading

import pytest

from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port
from tests.messages import header, intention_estimate
from tools import watch

S = 1_000_000_000


def test_the_table_labels_the_input_age_and_the_lag_under_their_headers() -> None:
    assert watch.HEADER.endswith("| input age | lag")
    stamp = 1_700_000_000 * S
    aged = intention_estimate(header(stamp), oldest_input_age_s=0.07)
    line = watch.format_estimate(aged, stamp + 60_000_000)
    assert line.endswith("|    0.07 s | +60 ms")
    # Each value starts under its own heading, with or without an age.
    no_age = intention_estimate(header(stamp), oldest_input_age_s=None)
    for row in (line, watch.format_estimate(no_age, stamp)):
        assert row.rindex("|") == watch.HEADER.rindex("|")
        assert row.index("|", row.rindex("|") - 12) == watch.HEADER.index("| input age")


def _watch_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    watch.register(parser.add_subparsers())
    return parser.parse_args(["watch", *argv])


def _run(args: argparse.Namespace) -> int:
    result: int = args.func(args)
    return result


@pytest.mark.parametrize("bad", ["foo", "127.0.0.1:7447", "tcp/"])
def test_a_malformed_endpoint_is_one_line_naming_it(
    bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run(_watch_args("--connect", bad, "--timeout", "1")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--connect {bad} is not a zenoh endpoint" in err
    assert ".rs:" not in err


def test_nothing_answering_is_one_line_naming_the_endpoint_and_exit_3(
    capsys: pytest.CaptureFixture[str],
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    assert _run(_watch_args("--connect", endpoint, "--timeout", "1")) == 3
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and f"nothing answers at {endpoint}" in captured.err
    assert captured.out == ""


def test_the_rust_source_location_leaves_zenoh_errors() -> None:
    text = "Endpoints must be of the form x: foo at /root/.cargo/git/a/endpoint.rs:615. (more)"
    assert watch.without_rust_location(text) == "Endpoints must be of the form x: foo (more)"


def test_a_reachable_endpoint_is_watched(capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), "r1", "hub")
    stop = threading.Event()

    def publish() -> None:
        while not stop.wait(0.05):
            hub.put_raw("lfr/r1/test/x", b'{"a": 1}', "application/json")

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    try:
        assert (
            _run(_watch_args("test/x", "--connect", endpoint, "--count", "1", "--timeout", "10"))
            == 0
        )
    finally:
        stop.set()
        publisher.join()
        hub.close()
    assert capsys.readouterr().out == 'lfr/r1/test/x {"a":1}\n'
