"""Record sim-rate traffic on loopback Zenoh, stop cleanly (zero loss, counted against what the
publishers sent), SIGKILL a recorder (at most ~1 s lost), and replay into a second prefix."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from mcapkit.check import check
from mcapkit.sink import SinkParams
from schemas.topics import ESTIMATE, FORCE, MOTION_COMMAND, RANGES, STEP_LENGTH, Topic
from services.common.bus import Bus, Publisher, RawSample
from services.recorder.service import RecorderSettings
from services.recorder.service import serve as record
from services.replay.service import ReplaySettings, play
from tests import messages as msgs
from tests.helpers import running, wait_for

# The sim profile's rates [Hz].
RATES_HZ: dict[Topic[Any], float] = {
    FORCE: 1200.0,
    STEP_LENGTH: 30.0,
    RANGES: 30.0,
    MOTION_COMMAND: 50.0,
    ESTIMATE: 5.0,
}
DURATION_S = float(os.environ.get("LFR_RECORD_TEST_S", "3"))


def _publish_at_sim_rates(bus: Bus, duration_s: float, stop: threading.Event | None = None):
    """Publish every topic at its rate for ``duration_s``; returns {key: messages sent}.

    With BLOCK on every key, forces included (live they may drop): the zero-loss assertions
    below are about the recorder, not about the bus under a loaded host."""
    publishers = {topic: bus.publisher(topic, qos=topic.qos.blocking()) for topic in RATES_HZ}
    sent = dict.fromkeys(RATES_HZ, 0)
    start_s = time.monotonic()
    while (elapsed_s := time.monotonic() - start_s) < duration_s:
        if stop is not None and stop.is_set():
            break
        for topic, rate_hz in RATES_HZ.items():
            while sent[topic] < elapsed_s * rate_hz:
                pub = publishers[topic]
                pub.put(msgs.message(topic.model, pub.header()))
                sent[topic] += 1
        time.sleep(0.001)
    return {bus.key(topic): count for topic, count in sent.items()}


def _wait_until_recording(bus: Bus, directory: Path) -> None:
    """Discovery takes a moment: probe until the recorder has opened its file."""
    probe: Publisher[Any] = bus.publisher(ESTIMATE)

    def probe_once() -> bool:
        probe.put(msgs.message(ESTIMATE.model, probe.header()))
        return any(directory.glob("*"))

    wait_for(probe_once)


def _sequences(path: Path) -> dict[str, list[int]]:
    found: dict[str, list[int]] = {}
    with path.open("rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            found.setdefault(channel.topic, []).append(message.sequence)
    return found


def test_record_sim_rates_with_zero_loss_then_replay_into_a_second_prefix(
    make_bus, robot_id, zenoh_settings, tmp_path: Path
) -> None:
    directory = tmp_path / "rec"
    settings = RecorderSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        profile="sim",
        sink=SinkParams(directory=directory, label="test"),
    )
    with running(record, settings, make_bus("recorder")):
        sim = make_bus("sim")
        _wait_until_recording(sim, directory)
        probes = ESTIMATE.key(robot_id)
        sent = _publish_at_sim_rates(sim, DURATION_S)
        time.sleep(0.5)  # let the last samples cross the loopback link before SIGTERM's stop
    [path] = list(directory.glob("*.mcap"))
    report = check(path)
    assert report.complete
    recorded = _sequences(path)
    print(
        f"clean stop after {DURATION_S} s: sent {sum(sent.values())}, recorded "
        f"{report.message_count} (incl. probes)"
    )
    for key, count in sent.items():
        got = recorded[key]
        if key == probes:  # the estimate publisher also sent the probes first
            got = got[-count:]
        missing = sorted(set(range(got[0], got[0] + count)) - set(got))
        if missing:
            print(f"{key}: missing seqs {missing[:20]}")
        assert len(got) == count, key  # zero loss, counted against the publishers
        assert got == list(range(got[0], got[0] + count)), key  # in order, no gaps
    metadata = dict(report.metadata)
    assert metadata["lfr"]["profile"] == "sim"
    assert metadata["config/recorder"]["robot_id"] == robot_id
    schemas = {c.topic: c.schema_name for c in report.channels}
    assert schemas[FORCE.key(robot_id)] == "ForceSample"

    # Replay into a second prefix, faster than real time, and hear every message.
    second = "t" + uuid.uuid4().hex[:10]
    listener = make_bus("listener")
    raw = listener.subscribe_raw(f"lfr/{second}/**", capacity=2_000_000)  # polled after play
    typed = Bus(listener.session, second, "listener").subscribe(STEP_LENGTH, capacity=1_000_000)
    replayer = make_bus("replay")
    time.sleep(0.5)  # discovery of the listener's subscriptions
    replay = ReplaySettings(
        robot_id=robot_id, zenoh=zenoh_settings, file=path, rate=4.0, target_robot_id=second
    )
    total = sum(len(v) for v in recorded.values())
    assert play(replay, replayer, threading.Event()) == total
    heard: list[RawSample] = []

    def all_heard() -> bool:
        heard.extend(raw.poll())
        return len(heard) >= total

    with contextlib.suppress(AssertionError):
        wait_for(all_heard, timeout_s=10)
    print(f"replayed at 4x: heard {len(heard)} of {total} (listener inbox dropped {raw.dropped})")
    assert len(heard) == total
    assert {s.key for s in heard} == {k.replace(robot_id, second) for k in recorded}
    assert {s.encoding for s in heard if s.key.endswith("leader/force")} == {
        "application/json;ForceSample"
    }
    steps = typed.poll()
    assert len(steps) == len(recorded[STEP_LENGTH.key(robot_id)]) and typed.invalid == 0
    assert json.loads(heard[0].payload)["header"]["source"] == "sim"


def test_a_sigkilled_recorder_loses_at_most_about_one_second(
    make_bus, robot_id, hub_endpoint, tmp_path: Path
) -> None:
    directory = tmp_path / "rec"
    env = {
        **os.environ,
        "LFR_CONFIG_DIR": str(tmp_path / "no-config"),
        "RECORDER_ROBOT_ID": robot_id,
        "RECORDER_ZENOH__CONNECT": json.dumps([hub_endpoint]),
        "RECORDER_SINK__DIRECTORY": str(directory),
        "RECORDER_LOG_LEVEL": "WARNING",
    }
    child = subprocess.Popen([sys.executable, "-m", "services.recorder"], env=env)
    try:
        sim = make_bus("sim")
        _wait_until_recording(sim, directory)
        sent = _publish_at_sim_rates(sim, DURATION_S)
        time.sleep(0.3)  # delivered, so the loss counted below is the recorder's alone
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    [path] = list(directory.glob("*.mcap"))
    report = check(path)
    assert not report.complete and report.readable
    force = next(c for c in report.channels if c.topic == FORCE.key(robot_id))
    sent_force = sent[FORCE.key(robot_id)]
    lost_s = (sent_force - force.message_count) / RATES_HZ[FORCE]
    print(
        f"SIGKILL after {DURATION_S} s: {sent_force - force.message_count} of {sent_force} "
        f"force samples lost = {lost_s:.3f} s"
    )
    assert 0 <= lost_s <= 1.2, lost_s
    assert force.message_count > 0


def test_the_closing_tally_adds_up_when_stopped_mid_stream(
    make_bus, robot_id, zenoh_settings, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Stopped while messages still arrive: everything it counted as received is in the file."""
    directory = tmp_path / "rec"
    settings = RecorderSettings(
        robot_id=robot_id, zenoh=zenoh_settings, sink=SinkParams(directory=directory, label="tally")
    )
    stop_publishing = threading.Event()
    sim = make_bus("sim")
    with caplog.at_level("INFO", logger="recorder"):
        with running(record, settings, make_bus("recorder")):
            _wait_until_recording(sim, directory)
            publisher = threading.Thread(
                target=_publish_at_sim_rates, args=(sim, 30.0, stop_publishing), daemon=True
            )
            publisher.start()
            time.sleep(1.0)
        stop_publishing.set()  # only after the recorder stopped: it stops mid-stream
        publisher.join(5)
    [path] = list(directory.glob("*.mcap"))
    tally = re.search(
        r"recorded (\d+) messages in \d+ files \(received (\d+), dropped (\d+)", caplog.text
    )
    assert tally is not None, caplog.text
    recorded, received, dropped = (int(g) for g in tally.groups())
    assert dropped == 0
    assert recorded == received == check(path).message_count
