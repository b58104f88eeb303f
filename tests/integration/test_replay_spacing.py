"""``lfr replay`` restamping: one shift per run, so the replayed stamps keep the recorded spacing
at any --rate while publication follows the rate (real bus on loopback, a synthetic recording)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from mcapkit.sink import McapSink, SinkParams
from services.common.bus import Bus
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.replay.service import ReplaySettings, play
from tests.helpers import free_tcp_port, peer_settings, wait_for

T0_NS = 1_767_225_600_000_000_000
MS = 1_000_000
# Irregular log times over 2 s, each stamp a few ms before its log time (as a live publisher's).
LOG_OFFSETS_MS = (0, 40, 45, 300, 310, 700, 1200, 1201, 1650, 2000)
STAMP_LAG_MS = (3, 1, 7, 2, 2, 9, 1, 4, 3, 5)
KEYS = ("lfr/r1/leader/force", "lfr/r1/follower/state")


def _recording(directory: Path) -> tuple[Path, list[int]]:
    sink = McapSink(SinkParams(directory=directory))
    stamps = []
    for i, (offset_ms, lag_ms) in enumerate(zip(LOG_OFFSETS_MS, STAMP_LAG_MS, strict=True)):
        log_ns = T0_NS + offset_ms * MS
        stamp = log_ns - lag_ms * MS
        stamps.append(stamp)
        payload = {"header": {"stamp_ns": stamp, "seq": i, "source": "t"}, "deadline_ns": stamp}
        sink.write(
            KEYS[i % 2],
            json.dumps(payload).encode(),
            log_time_ns=log_ns,
            publish_time_ns=log_ns,
            sequence=i,
        )
    sink.close()
    return sink.stats.files[0], stamps


@pytest.mark.parametrize("rate", [4.0, None], ids=["rate4", "max"])
def test_replayed_stamps_keep_the_recorded_spacing(tmp_path: Path, rate: float | None) -> None:
    path, recorded = _recording(tmp_path / "rec")
    hub_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(hub_endpoint,)), "r1", "hub")
    player = Bus.open(peer_settings(hub_endpoint), "r1", "replay")
    try:
        inbox = hub.subscribe_raw("lfr/r1/**")
        time.sleep(0.5)  # let the subscription reach the player
        settings = ReplaySettings(file=path, rate=rate)
        started_ns = now_ns()
        t0 = time.monotonic()
        assert play(settings, player, threading.Event()) == len(recorded)
        took_s = time.monotonic() - t0
        received: list[dict[str, Any]] = []

        def all_in() -> bool:
            received.extend(json.loads(s.payload) for s in inbox.poll())
            return len(received) == len(recorded)

        wait_for(all_in)
    finally:
        player.close()
        hub.close()
    by_seq = sorted(received, key=lambda m: m["header"]["seq"])
    stamps = [m["header"]["stamp_ns"] for m in by_seq]
    shift = stamps[0] - recorded[0]
    assert [s - shift for s in stamps] == recorded  # one offset for the whole run
    assert all(m["deadline_ns"] == m["header"]["stamp_ns"] for m in received)
    # The offset is the replay's start minus the first recorded log time.
    expected_shift = started_ns - T0_NS
    assert abs(shift - expected_shift) < 200 * MS
    if rate == 4.0:  # publication paced at 4x: 2 s of recording in about 0.5 s
        assert 0.4 < took_s < 1.5
    else:
        assert took_s < 0.4
