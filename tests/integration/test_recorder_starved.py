"""The recorder on an oversubscribed host: every message of a no-drop key reaches the file.

The ``lfr sim`` pipeline runs natively on loopback (`python -m bench.soak` starts it: free ports, a
fresh robot id) with the recorder as a process of its own, all at the sim profile's rates,
while a CPU hog (stress-ng, else busy Python processes) runs 2 × nproc workers beside it for
``LFR_STARVED_S`` seconds (20 s by default; 60 s is the full check). Then the pipeline stops,
then the recorder.

Counted against the publishers' own account: each service's bus logs, at close, every key it
put with the messages sent and the last seq (header seq, +1 per message). Asserted per key
whose QoS blocks rather than drops (schemas/topics.py): the file holds every seq from its
first recorded one up to the publisher's last, none twice; the recorder's closing tally has
received = recorded and nothing dropped from its inbox. For keys that may drop (leader/force,
sim/truth) the loss share is printed, not asserted.

    LFR_STARVED_S=60 .venv/bin/pytest tests/integration/test_recorder_starved.py -q -s
"""

from __future__ import annotations

import multiprocessing
import os
import re
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from bench.soak import KEYS, child_env, start
from schemas.topics import TOPICS
from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port
from tools.sim import stop_all

STARVED_S = float(os.environ.get("LFR_STARVED_S", "20"))
STARTUP_TIMEOUT_S = 90.0  # imports alone take tens of seconds on a loaded 2-CPU host
_PUBLISHED = re.compile(
    r"published (\S+): (\d+) messages, last seq (\d+|None), longest put ([\d.]+) ms"
)
_TALLY = re.compile(r"recorded (\d+) messages in \d+ files \(received (\d+), dropped (\d+)")


@dataclass(frozen=True)
class Sent:
    """One publisher's account of a key, from its closing log line."""

    service: str
    count: int
    last_seq: int
    longest_put_ms: float


def _busy() -> None:
    while True:
        pass


@contextmanager
def cpu_hog(workers: int, seconds: float) -> Iterator[str]:
    """``workers`` busy CPU workers for at most ``seconds``; yields what runs them."""
    if shutil.which("stress-ng"):
        hog = subprocess.Popen(
            ["stress-ng", "--cpu", str(workers), "--timeout", f"{seconds:.0f}s", "--quiet"]
        )
        try:
            yield f"stress-ng --cpu {workers}"
        finally:
            hog.terminate()
            hog.wait(10)
        return
    # scripts/install-test-deps.sh installs stress-ng; without it, the same load in Python.
    procs = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(workers)]
    for proc in procs:
        proc.start()
    try:
        yield f"{workers} busy Python processes"
    finally:
        for proc in procs:
            proc.terminate()
            proc.join(5)


def _sent_by_publishers(logs: Path) -> dict[str, Sent]:
    sent: dict[str, Sent] = {}
    for log in sorted(logs.glob("*.log")):
        for key, count, last, longest in _PUBLISHED.findall(log.read_text(errors="replace")):
            if last != "None":
                sent[key] = Sent(log.stem, int(count), int(last), float(longest))
    return sent


def _recorded_seqs(directory: Path) -> dict[str, list[int]]:
    seqs: dict[str, list[int]] = {}
    for path in sorted(directory.glob("*.mcap")):
        with path.open("rb") as stream:
            for _s, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                seqs.setdefault(channel.topic, []).append(message.sequence)
    return seqs


def _wait_until_flowing(hub: Bus, children: dict[str, subprocess.Popen[bytes]]) -> None:
    """Until every soak key has delivered a message; then the hub stops listening, so that
    only the recorder subscribes while the CPUs are hogged."""
    inboxes = [hub.subscribe(topic, capacity=4) for topic in KEYS]
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    try:
        while not all(inbox.received for inbox in inboxes):
            dead = [name for name, child in children.items() if child.poll() is not None]
            assert not dead, f"exited during start-up: {dead}"
            silent = [t.suffix for t, i in zip(KEYS, inboxes, strict=True) if not i.received]
            assert time.monotonic() < deadline, f"silent after {STARTUP_TIMEOUT_S} s: {silent}"
            hub.wait(0.1)
            for inbox in inboxes:
                inbox.poll()
    finally:
        for inbox in inboxes:
            hub.unsubscribe(inbox)


def _run(tmp_path: Path, robot_id: str) -> tuple[str, float, Path, Path]:
    """Run recorder + pipeline, hog the CPUs for STARVED_S, stop; the hog, load, dirs."""
    logs, rec = tmp_path / "logs", tmp_path / "rec"
    logs.mkdir()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    ports = {"leptrino": free_tcp_port(), "control": free_tcp_port(), "follower": free_tcp_port()}
    env = child_env(endpoint, robot_id) | {"LFR_LOG_LEVEL": "INFO"}
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), robot_id, "hub")
    with ExitStack() as files:
        recorder_log = files.enter_context((logs / "recorder.log").open("wb"))
        recorder = subprocess.Popen(
            [sys.executable, "-m", "services.recorder"],
            stderr=recorder_log,
            env=env | {"RECORDER_SINK__DIRECTORY": str(rec), "RECORDER_SINK__LABEL": "starved"},
        )
        children: dict[str, subprocess.Popen[bytes]] = {}
        try:
            time.sleep(1.0)  # the recorder subscribes before the first publisher starts
            children = start(env, ports, logs, files)
            _wait_until_flowing(hub, children)
            workers = 2 * (os.cpu_count() or 1)
            with cpu_hog(workers, STARVED_S) as hog:
                time.sleep(STARVED_S)
                load = os.getloadavg()[0]
            dead = [name for name, child in children.items() if child.poll() is not None]
            assert not dead, f"exited under load: {dead}"
        finally:
            stop_all(list(children.values()), grace_s=15.0)
            time.sleep(1.0)  # the last statuses cross to the recorder before it stops
            stop_all([recorder], grace_s=15.0)
            hub.close()
    assert recorder.returncode == 0, (logs / "recorder.log").read_text()[-2000:]
    return hog, load, logs, rec


def test_the_recorder_misses_nothing_on_no_drop_keys_with_the_cpus_oversubscribed(
    tmp_path: Path,
) -> None:
    robot_id = "starved" + uuid.uuid4().hex[:6]
    hog, load, logs, rec = _run(tmp_path, robot_id)
    sent = _sent_by_publishers(logs)
    recorded = _recorded_seqs(rec)
    tally = _TALLY.search((logs / "recorder.log").read_text(errors="replace"))
    assert tally is not None, "no closing tally in the recorder's log"
    n_recorded, n_received, n_dropped = (int(g) for g in tally.groups())

    print(f"\n{STARVED_S:g} s under {hog} (load average {load:.1f} at the end), then stopped")
    print(
        f"{'key':<24}{'QoS':>6}{'sent':>8}{'recorded':>10}{'first':>7}{'missing':>9}"
        f"{'share':>8}{'longest put':>13}"
    )
    failures = []
    for topic in TOPICS:
        key = topic.key(robot_id)
        account = sent.get(key)
        if account is None:
            continue  # not published in the sim (operator/zero_force, intention/misoperation)
        seqs = recorded.get(key, [])
        first = min(seqs) if seqs else 0
        expected = set(range(first, account.last_seq + 1))
        missing = len(expected - set(seqs))
        share = missing / max(1, len(expected))
        block = topic.qos.block
        print(
            f"{topic.suffix:<24}{'BLOCK' if block else 'DROP':>6}{account.count:>8}"
            f"{len(seqs):>10}{first:>7}{missing:>9}{share:>8.2%}"
            f"{account.longest_put_ms:>10.1f} ms"
        )
        if block and (not seqs or missing or len(seqs) != len(set(seqs))):
            failures.append(f"{topic.suffix}: {missing} of {len(expected)} missing")
    print(f"recorder: received {n_received}, recorded {n_recorded}, inbox dropped {n_dropped}")
    assert {t.key(robot_id) for t in KEYS} <= set(sent), "a soak key was never published"
    assert n_received == n_recorded and n_dropped == 0
    assert sum(len(v) for v in recorded.values()) == n_recorded
    assert not failures, failures
