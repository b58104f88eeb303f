"""Fixtures for tests that run the built image under compose (the ``compose`` marker).

Every test in this directory is marked ``compose`` and gets a 15-minute timeout (a cold run
builds the base image and lfr:dev first, about 2 minutes here). Without a reachable Docker
engine the tests skip, and the reason is printed on the terminal, not only in ``-rs``.

Fixtures:
- ``lfr_image`` (session): the image tag, built with scripts/build-image.sh (which builds
  lfr-base:bookworm first when no base is present). ``LFR_COMPOSE_SKIP_BUILD=1`` uses the
  existing image as is.
- ``compose_project`` (session): a :class:`Compose` with a project name unique to this session
  and a free loopback port for the router; ``down -v`` at session end as a safety net.
- ``compose`` (function): the same project, ``down -v`` after each test, even on failure, so
  every test starts from nothing; a failed test gets the containers' logs in its report.

:class:`Compose` works with either front end (`docker compose` plugin or `docker-compose`
1.29), which is why it waits for health itself instead of using the plugin's ``up --wait``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pytest

from tests.helpers import free_tcp_port

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[1]
COMPOSE_FILE = REPO_ROOT / "compose.yaml"
BUILD_TIMEOUT_S = 900.0
COMPOSE_TIMEOUT_S = 180.0


class ComposeError(Exception):
    """A compose or docker command failed, or a service did not become healthy in time."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.is_relative_to(HERE):
            item.add_marker(pytest.mark.compose)
            item.add_marker(pytest.mark.timeout(BUILD_TIMEOUT_S))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):
    outcome = yield
    report = outcome.get_result()
    if report.when == "call":
        item.stash[_CALL_FAILED] = report.failed


_CALL_FAILED = pytest.StashKey[bool]()


@cache
def compose_command() -> tuple[str, ...]:
    """The compose front end: ``docker compose`` if the plugin works, else ``docker-compose``.

    ``LFR_COMPOSE`` forces one, as in scripts/compose.sh.
    """
    forced = os.environ.get("LFR_COMPOSE")
    if forced:
        return tuple(forced.split())
    plugin = subprocess.run(
        ["docker", "compose", "version"], capture_output=True, timeout=30, check=False
    )
    if plugin.returncode == 0:
        return ("docker", "compose")
    if shutil.which("docker-compose"):
        return ("docker-compose",)
    raise ComposeError("neither 'docker compose' (plugin) nor 'docker-compose' is available")


def docker_unavailable_reason() -> str | None:
    """None if a Docker engine answers, else why not."""
    if shutil.which("docker") is None:
        return "the docker CLI is not installed"
    try:
        info = subprocess.run(
            ["docker", "info", "--format", "{{.ServerVersion}}"],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return "`docker info` did not answer within 30 s"
    if info.returncode != 0:
        return f"no Docker engine reachable: {info.stderr.strip() or info.stdout.strip()}"
    return None


def _docker(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout_s, check=False
    )


@dataclass
class Compose:
    """One compose project of this repository's compose.yaml (plus optional extra files)."""

    project: str
    env: dict[str, str]
    files: Sequence[Path] = (COMPOSE_FILE,)
    profiles: set[str] = field(default_factory=set)

    def run(
        self, *args: str, check: bool = True, timeout_s: float = COMPOSE_TIMEOUT_S
    ) -> subprocess.CompletedProcess[str]:
        """``<front end> -p PROJECT -f FILE... [--profile P]... ARGS``; raises on failure."""
        cmd = [*compose_command(), "-p", self.project]
        for path in self.files:
            cmd += ["-f", str(path)]
        for profile in sorted(self.profiles):
            cmd += ["--profile", profile]
        done = subprocess.run(
            [*cmd, *args],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env={**os.environ, **self.env},
            check=False,
        )
        if check and done.returncode != 0:
            raise ComposeError(
                f"{' '.join(cmd + list(args))} exited {done.returncode}:\n{done.stderr}"
            )
        return done

    def up(self, *services: str, profiles: Sequence[str] = (), timeout_s: float = 60.0) -> None:
        """Start ``services`` (all of the active profiles if none) and wait until healthy."""
        self.profiles.update(profiles)
        self.run("up", "-d", *services)
        self.wait_healthy(*services, timeout_s=timeout_s)

    def down(self) -> None:
        """Remove containers, networks and volumes of every profile used; never raises."""
        try:
            self.run("down", "-v", "--remove-orphans", "-t", "5", check=False)
        except subprocess.TimeoutExpired:
            print(f"compose down of {self.project} timed out", file=sys.stderr)

    def container_ids(self, service: str | None = None) -> list[str]:
        args = ["ps", "-a", "-q"] + ([service] if service else [])
        return self.run(*args).stdout.split()

    def container_id(self, service: str) -> str:
        ids = self.container_ids(service)
        if len(ids) != 1:
            raise ComposeError(f"expected one container for {service}, found {ids}")
        return ids[0]

    def state(self, service: str) -> dict[str, object]:
        """The container's ``.State`` from ``docker inspect`` (Status, ExitCode, Health...)."""
        done = _docker("inspect", "-f", "{{json .State}}", self.container_id(service))
        if done.returncode != 0:
            raise ComposeError(f"docker inspect failed: {done.stderr}")
        state: dict[str, object] = json.loads(done.stdout)
        return state

    def restart_count(self, service: str) -> int:
        """How often Docker's restart policy has restarted the service's container."""
        done = _docker("inspect", "-f", "{{.RestartCount}}", self.container_id(service))
        if done.returncode != 0:
            raise ComposeError(f"docker inspect failed: {done.stderr}")
        return int(done.stdout)

    def _ready(self, container: str) -> bool:
        done = _docker("inspect", "-f", "{{json .State}}", container)
        if done.returncode != 0:
            raise ComposeError(f"docker inspect {container} failed: {done.stderr}")
        state = json.loads(done.stdout)
        if state["Status"] in ("exited", "dead"):
            raise ComposeError(f"container {container} {state['Status']}: exit {state['ExitCode']}")
        health = state.get("Health")
        if health is None:
            return bool(state["Running"])
        return bool(health["Status"] == "healthy")

    def wait_healthy(self, *services: str, timeout_s: float = 60.0) -> None:
        """Wait until every container (of ``services``) is healthy, or running if no check."""
        deadline = time.monotonic() + timeout_s
        containers = [c for s in services for c in self.container_ids(s)] or self.container_ids()
        pending = list(containers)
        while pending:
            pending = [c for c in pending if not self._ready(c)]
            if pending and time.monotonic() > deadline:
                raise ComposeError(f"not healthy within {timeout_s} s: {pending}\n{self.logs()}")
            if pending:
                time.sleep(0.25)

    def kill(self, service: str, signal: str = "KILL") -> None:
        self.run("kill", "-s", signal, service)

    def stop(self, service: str, timeout_s: int = 10) -> None:
        self.run("stop", "-t", str(timeout_s), service)

    def start(self, service: str) -> None:
        self.run("start", service)

    def pause(self, service: str) -> None:
        self.run("pause", service)

    def unpause(self, service: str) -> None:
        self.run("unpause", service)

    def exec(self, service: str, *command: str) -> subprocess.CompletedProcess[str]:
        """Run ``command`` in the service's running container (no TTY); raises on failure."""
        return self.run("exec", "-T", service, *command)

    def logs(self, *services: str) -> str:
        return self.run("logs", "--no-color", *services, check=False).stdout

    def port(self, service: str, private_port: int) -> int:
        """The host port published for ``private_port`` (``compose port`` prints host:port)."""
        out = self.run("port", service, str(private_port)).stdout.strip()
        return int(out.rsplit(":", 1)[1])


def announce(config: pytest.Config, text: str) -> None:
    """Print past pytest's output capture: a skip of the whole suite, or a test's figures."""
    capture = config.pluginmanager.getplugin("capturemanager")
    if capture is None:
        print(text, file=sys.stderr)
        return
    with capture.global_and_fixture_disabled():
        print(text, file=sys.stderr, flush=True)


@pytest.fixture(scope="session")
def lfr_image(pytestconfig: pytest.Config) -> str:
    """The lfr image tag, built (with its base) unless LFR_COMPOSE_SKIP_BUILD=1."""
    reason = docker_unavailable_reason()
    if reason is not None:
        announce(pytestconfig, f"\n*** SKIPPING compose tests: {reason} ***")
        pytest.skip(reason)
    tag = os.environ.get("LFR_IMAGE", "lfr:dev")
    if os.environ.get("LFR_COMPOSE_SKIP_BUILD") == "1":
        return tag
    build = subprocess.run(
        [str(REPO_ROOT / "scripts" / "build-image.sh"), "--tag", tag],
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
        check=False,
    )
    if build.returncode != 0:
        tail = f"{build.stdout[-4000:]}\n{build.stderr[-4000:]}"
        raise ComposeError(f"build-image.sh failed:\n{tail}")
    return tag


@pytest.fixture(scope="session")
def compose_project(lfr_image: str) -> Iterator[Compose]:
    project = Compose(
        project=f"lfrtest{uuid.uuid4().hex[:8]}",
        env={"LFR_IMAGE": lfr_image, "LFR_ROUTER_PORT": str(free_tcp_port())},
    )
    try:
        yield project
    finally:
        project.down()


@pytest.fixture
def compose(compose_project: Compose, request: pytest.FixtureRequest) -> Iterator[Compose]:
    try:
        yield compose_project
    finally:
        if request.node.stash.get(_CALL_FAILED, False):
            print(f"--- compose logs ({compose_project.project}) ---\n{compose_project.logs()}")
        compose_project.down()
        compose_project.profiles.clear()
