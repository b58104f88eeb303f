"""A service as a real process: exit codes, SIGTERM, liveliness token, env overrides."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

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
