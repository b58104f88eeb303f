"""A service as a real process: exit codes, SIGTERM, liveliness token, env overrides."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from schemas.topics import alive_key
from tests.helpers import wait_for


def _env(hub_endpoint: str, robot_id: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LFR_", "INTENTION_"))}
    env.update(LFR_ZENOH__CONNECT=f'["{hub_endpoint}"]', LFR_ROBOT_ID=robot_id)
    return env


def test_bad_config_exits_2_naming_the_field(tmp_path, hub_endpoint, robot_id):
    bad = tmp_path / "intention.yaml"
    bad.write_text("rate_hz: fast\n")
    proc = subprocess.run(
        [sys.executable, "-m", "services.intention", "--config", str(bad)],
        env=_env(hub_endpoint, robot_id),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "rate_hz" in proc.stderr and str(bad) in proc.stderr


def test_bad_referenced_estimator_file_exits_2(tmp_path, hub_endpoint, robot_id):
    (tmp_path / "estimator.yaml").write_text("gain_arm: [1]\n")
    (tmp_path / "intention.yaml").write_text("estimator_file: estimator.yaml\n")
    env = _env(hub_endpoint, robot_id) | {"LFR_CONFIG_DIR": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, "-m", "services.intention"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "gain_arm" in proc.stderr


def test_sigterm_stops_cleanly_and_liveliness_follows_the_process(make_bus, hub_endpoint, robot_id):
    bus = make_bus("watcher")
    key = alive_key("intention", robot_id)
    alive: list[str] = []
    gone: list[str] = []

    def on_token(sample) -> None:
        (gone if str(sample.kind) == "SampleKind.DELETE" else alive).append(str(sample.key_expr))

    sub = bus.session.liveliness().declare_subscriber(key, on_token)
    # The with block closes the child's pipes and reaps it, whatever the test does.
    with subprocess.Popen(
        [sys.executable, "-m", "services.intention"],
        env=_env(hub_endpoint, robot_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as proc:
        try:
            wait_for(lambda: alive, timeout_s=30)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=30) == 0
            wait_for(lambda: gone, timeout_s=10)
        finally:
            if proc.poll() is None:
                proc.kill()
            sub.undeclare()
    assert alive == [key]


# The child lowers its RLIMIT_RTPRIO to 0 and drops CAP_SYS_NICE from its bounding set (prctl
# PR_CAPBSET_DROP; refused, and not needed, when not root) before it execs the service, so the
# kernel must refuse SCHED_FIFO whoever runs the tests.
_UNPRIVILEGED = """
import ctypes, os, resource, sys
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
ctypes.CDLL(None, use_errno=True).prctl(24, 23, 0, 0, 0)
os.execv(sys.executable, [sys.executable, "-m", "services.intention"])
"""


def test_refused_sched_fifo_exits_2_naming_the_field(hub_endpoint, robot_id):
    proc = subprocess.run(
        [sys.executable, "-c", _UNPRIVILEGED],
        env=_env(hub_endpoint, robot_id) | {"INTENTION_SCHED_FIFO_PRIORITY": "10"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "sched_fifo_priority: 10 refused" in proc.stderr


def _may_use_sched_fifo(priority: int) -> bool:
    import resource

    return os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= priority


def _threads(pid: int) -> dict[int, str]:
    """Thread id -> name of every thread of ``pid``."""
    tasks = Path(f"/proc/{pid}/task")
    return {int(t.name): (t / "comm").read_text().strip() for t in tasks.iterdir()}


@pytest.mark.skipif(not _may_use_sched_fifo(10), reason="needs CAP_SYS_NICE or RLIMIT_RTPRIO")
def test_sched_fifo_reaches_the_main_and_every_zenoh_thread(make_bus, hub_endpoint, robot_id):
    bus = make_bus("watcher")
    alive: list[str] = []
    sub = bus.session.liveliness().declare_subscriber(
        alive_key("intention", robot_id), lambda s: alive.append(str(s.key_expr))
    )
    env = _env(hub_endpoint, robot_id) | {"INTENTION_SCHED_FIFO_PRIORITY": "10"}
    with subprocess.Popen(
        [sys.executable, "-m", "services.intention"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    ) as proc:
        try:
            wait_for(lambda: alive, timeout_s=30)  # the session is open: its threads exist
            threads = _threads(proc.pid)
            # zenoh names its runtimes' threads (net-0, rx-1, ...); Python's are "python"
            # (numpy's BLAS pool among them, started at import, before the setting applies)
            ours = {t for t, name in threads.items() if t == proc.pid or name != "python"}
            assert len(ours) > 3, threads
            policies = {threads[t]: os.sched_getscheduler(t) for t in ours}
            assert set(policies.values()) == {os.SCHED_FIFO}, policies
        finally:
            proc.terminate()
            proc.wait(timeout=30)
            sub.undeclare()
