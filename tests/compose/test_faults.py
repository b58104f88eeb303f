"""Faults under compose: the follower stops, stays stopped, and the pipeline resumes.

One sim-profile stack per module runs config/scenarios/sim_circle.yaml (the follower drives
round a small circle in an empty room, so every case finds the wheels turning). The test
joins the bus as a Zenoh client of the router's published loopback port and, case after
case, waits until sim/truth shows the wheels turning, then injects one fault:

* ``kill`` (``docker kill -s KILL``), ``stop`` (``docker stop``: SIGTERM, a clean shutdown)
  and ``pause`` (``docker pause``: frozen, sockets still open) of intention, motion, gateway,
  leader_sensor and vision;
* ``cut``: the router is disconnected from the leader-side network (compose.yaml ``networks``),
  so no bus message crosses between the leader side (devices, intention, motion) and the
  follower side (gateway, sim_follower). ``docker pause`` is not a network cut
  (docs/reliability.md): established TCP connections stay and only stop carrying data.

Docker's restart policy treats ``kill`` and ``stop`` as manual stops, so every case brings its
container (or the network) back explicitly, and the next case starts from a running stack.

What each case asserts, all timed on message stamps (every container shares the host clock):

* **stop**: the first still sim/truth sample after the fault comes at most 100 ms after the
  last valid command the follower received while still moving (its ``last_command_age_s``)
  wherever the gateway lives, and at most the firmware watchdog's 250 ms when the gateway
  itself is killed, stopped or paused; plus one observation period (sim/truth at 100 Hz).
  A motion-path fault stops the command stream (gateway STOP after 60 ms of silence, or the
  watchdog); a leader-side fault makes the estimate stale, so motion sends emergency-stop
  commands.
* **stays stopped** until the fault is undone, and the wheels never turn on a command older
  than the watchdog. sim/truth drops towards a starved test (QoS DROP): where the test missed
  more than 0.2 s of it, the pose on both sides of the gap must be the same.
* **no late command reaches the follower**: the gateway forwards a command only while
  ``now <= deadline_ns`` (services/gateway/link.py) and counts the rest in ``dropped_late``
  (follower/link DeviceStatus). Commands held back by a pause or a cut arrive late and must
  show up there, and the follower must not move again before a command stamped after the
  restore exists (a forwarded backlog command would move it earlier).
* **resumes within RESUME_S** of the restore (8 s idle, 20 s in ``make test-stress``): a
  non-stale estimate stamped after it, a motion command made from such an estimate, the
  follower receiving commands again with its watchdog clear, and the gateway's link ``ok``.
  The next case waiting for moving wheels shows the wheels can move again. Printed per case
  beside it: how long the docker CLI took to restore, and when the victim's first message on
  its own key came (its restart to first message).

Then, with the record profile, a clean ``docker stop`` of the recorder: its MCAP file must be
complete (``lfr recordings check`` semantics, mcapkit/check.py) and hold every message
the test subscriber saw, per key, from the recorder's first message up to the stop.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from mcapkit.check import check
from schemas.messages import DeviceStatus, IntentionEstimate, MotionCommand, SimTruth
from schemas.topics import ESTIMATE, FOLLOWER_LINK, MOTION_COMMAND, SIM_TRUTH
from services.common.bus import Bus, Inbox, RawSample
from services.common.settings import ZenohSettings
from tests.compose.conftest import Compose, ComposeError, announce

ROBOT = "r1"
VICTIMS = ("intention", "motion", "gateway", "leader_sensor", "vision")
# The key each victim publishes, to time its restart to its first message.
OWN_KEY = {
    "intention": "intention/estimate",
    "motion": "motion/command",
    "gateway": "follower/link",
    "leader_sensor": "leader/force_status",  # not the 1.2 kHz force: too costly to watch
    "vision": "leader/step_length",
}
FAULTS = ("kill", "stop", "pause")
CASES = [(v, f) for v in VICTIMS for f in FAULTS] + [("leader_side", "cut")]
WATCHDOG_S = 0.25  # services/sim_follower/firmware.py WATCHDOG_TIMEOUT_NS
# Where the gateway lives it stops the wheels itself: STOP once nothing fresh has come for
# its stale limit (config/gateway.yaml), or the emergency-stop command of a stale estimate.
GATEWAY_STOP_S = 0.1
# Observation slack: one world step (100 Hz) plus one sim/truth period (100 Hz in compose).
SLACK_S = 0.02
FAULT_S = 2.0  # how long each fault lasts
# The stop that lasts must come this soon after the fault is in effect (the docker CLI has
# returned: it takes from 0.1 s to over 1 s to kill or freeze a container on a loaded host, and
# that is docker's time, not ours), so the wheels are seen at rest for most of it: a leader-side
# fault is noticed once an input is older than intention's max_input_age_s (0.5 s) at its next
# 5 Hz estimate (+0.2 s), motion brakes at 2 m/s² from the sim's speeds (+0.3 s), and a starved
# host may run each of those late (+0.2 s).
FAULT_TO_STOP_MAX_S = 1.2
# sim/truth runs at 100 Hz; across a longer silence the pose must not change by more than
# this (a still body's pose is constant; wheels that turned even briefly move it further).
MAX_TRUTH_GAP_S = 0.2
UNSEEN_MOVE_M = 0.001
UNSEEN_TURN_RAD = math.radians(0.2)
LINK_STATUS_PERIOD_S = 1.0  # config/gateway.yaml status_period_s
# Commands in flight at each end of a forwarded/received comparison: a status is stamped at
# the start of the gateway's loop turn that forwards, and the truth sample nearest to it may
# be 15 ms off; at 50 Hz, with a loaded host bunching commands, up to 5 over both ends.
ACCOUNT_TOLERANCE = 5
# Back within this of the restore. A killed or stopped service comes back through docker
# start (0.3-1.8 s) and its own start-up: Python imports, 1.8-2.5 s in the image while the
# stack keeps the two cores busy, then the zenoh session (0.1 s). intention, which imports
# the most (numpy, pydantic, zenoh), has measured 5.6-7.4 s from the restore to its first
# estimate on an otherwise idle host and 8.1 s on a busier one, hence 12 s. This bounds
# liveness, not safety: the wheels stay stopped meanwhile. `make test-stress` sets 20 s:
# beside four busy hogs a restarted container gets a small share of the two cores.
RESUME_S = float(os.environ.get("LFR_FAULT_RESUME_S", "12.0"))
MOVING_MPS = 0.02  # |left| + |right| above this is "turning" (test_sim_pipeline.py)
LEADER_NETWORK = "leader"


def _docker(*args: str, timeout_s: float = 60.0) -> None:
    done = subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout_s, check=False
    )
    if done.returncode != 0:
        raise ComposeError(f"docker {' '.join(args)} exited {done.returncode}: {done.stderr}")


def _inspect(container: str, template: str) -> str:
    done = subprocess.run(
        ["docker", "inspect", "-f", template, container],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    if done.returncode != 0:
        raise ComposeError(f"docker inspect {container} failed: {done.stderr}")
    return done.stdout.strip()


# --- observing the bus ---------------------------------------------------------------------


@dataclass
class Observer:
    """Everything the test saw on the four keys it judges by, in arrival order."""

    bus: Bus
    truths: list[SimTruth] = field(default_factory=list)
    estimates: list[IntentionEstimate] = field(default_factory=list)
    commands: list[MotionCommand] = field(default_factory=list)
    links: list[DeviceStatus] = field(default_factory=list)

    # When each key first carried a message after ``mark`` (arrival time, wall clock [ns]).
    mark_ns: int = 0
    first_after_mark: dict[str, int] = field(default_factory=dict)

    def __repr__(self) -> str:
        # pytest prints a failed test's arguments: the default repr of every sample seen would
        # take minutes to build on a busy host.
        counts = (len(x) for x in (self.truths, self.estimates, self.commands, self.links))
        return "Observer(truths={}, estimates={}, commands={}, links={})".format(*counts)

    def __post_init__(self) -> None:
        cap = 1_000_000
        self._truth: Inbox[SimTruth] = self.bus.subscribe(SIM_TRUTH, capacity=cap)
        self._est: Inbox[IntentionEstimate] = self.bus.subscribe(ESTIMATE, capacity=cap)
        self._cmd: Inbox[MotionCommand] = self.bus.subscribe(MOTION_COMMAND, capacity=cap)
        self._link: Inbox[DeviceStatus] = self.bus.subscribe(FOLLOWER_LINK, capacity=cap)
        self._leader = [
            self.bus.subscribe_raw(f"lfr/{ROBOT}/{OWN_KEY[name]}", capacity=cap)
            for name in ("leader_sensor", "vision")
        ]

    def mark(self, stamp_ns: int) -> None:
        """Start timing every key's first message from ``stamp_ns``."""
        self.drain()
        self.mark_ns, self.first_after_mark = stamp_ns, {}

    def _note(self, key: str, recv_ns: int) -> None:
        if recv_ns > self.mark_ns:
            self.first_after_mark.setdefault(key.removeprefix(f"lfr/{ROBOT}/"), recv_ns)

    def reset(self) -> None:
        """Forget what was seen, keeping the newest link status as a counter baseline."""
        self.drain()
        self.truths, self.estimates, self.commands = [], [], []
        self.links = self.links[-1:]

    def drain(self) -> None:
        pairs: tuple[tuple[Any, list[Any]], ...] = (
            (self._truth, self.truths),
            (self._est, self.estimates),
            (self._cmd, self.commands),
            (self._link, self.links),
        )
        for inbox, seen in pairs:
            for received in inbox.poll():
                seen.append(received.msg)
                self._note(received.key, received.recv_ns)
        for raw in self._leader:
            for sample in raw.poll():
                self._note(sample.key, sample.recv_ns)

    def watch(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.bus.wait(min(0.05, max(0.0, end - time.monotonic())))
            self.drain()

    def until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.bus.wait(0.05)
            self.drain()
            if done():
                return True
        return False

    def truths_after(self, start_ns: int) -> list[SimTruth]:
        return [t for t in self.truths if t.header.stamp_ns > start_ns]


def _moving(truth: SimTruth) -> bool:
    return abs(truth.left_wheel_mps) + abs(truth.right_wheel_mps) > MOVING_MPS


def _last_command_ns(truth: SimTruth) -> int | None:
    """When the follower last received a valid command, on the wall clock."""
    age = truth.last_command_age_s
    return None if age is None else truth.header.stamp_ns - round(age * 1e9)


def _wait_until_moving(obs: Observer, stack: Compose, timeout_s: float = 90.0) -> None:
    """Until the last 5 truth samples (50 ms) show the wheels turning on fresh commands."""

    def moving() -> bool:
        tail = obs.truths[-5:]
        return (
            len(tail) == 5
            and all(_moving(t) for t in tail)
            and all(t.last_command_age_s is not None and t.last_command_age_s < 0.1 for t in tail)
        )

    if not obs.until(moving, timeout_s):
        raise AssertionError(
            f"the simulated follower did not move within {timeout_s} s: {_last_seen(obs)}\n"
            + _log_tails(stack)
        )


def _log_tails(stack: Compose, lines: int = 15) -> str:
    """The last lines each container logged, for a failure message."""
    return stack.run("logs", "--no-color", "--tail", str(lines), check=False).stdout


# --- faults --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """What a fault acts on: a container, or the router's leader-side network attachment."""

    container: str
    network: str = ""


# runc's cgroup v1 freezer gives up ("unable to freeze") when the container's tasks have not
# all stopped within its short retry budget, which a busy host can exceed; runc then thaws the
# container, so the next try starts clean. Failing to inject the fault is docker's, not ours.
FREEZE_TRIES = 20


def _pause(container: str) -> None:
    for tries in range(1, FREEZE_TRIES + 1):
        try:
            _docker("pause", container)
        except ComposeError as error:
            if "unable to freeze" not in str(error) or tries == FREEZE_TRIES:
                raise
            time.sleep(0.1)
        else:
            if tries > 1:
                print(f"docker pause froze {container[:12]} at try {tries}")
            return


def _inject(fault: str, target: Target) -> None:
    if fault == "kill":
        _docker("kill", "-s", "KILL", target.container)
    elif fault == "stop":
        _docker("stop", "-t", "10", target.container)
    elif fault == "pause":
        _pause(target.container)
    elif fault == "cut":
        _docker("network", "disconnect", target.network, target.container)
    else:
        raise ValueError(fault)


def _restore(fault: str, target: Target) -> None:
    if fault in ("kill", "stop"):
        _docker("start", target.container)
    elif fault == "pause":
        _docker("unpause", target.container)
    elif fault == "cut":
        # The service name is the DNS alias the clients connect to (tcp/router:7447).
        _docker("network", "connect", "--alias", "router", target.network, target.container)
    else:
        raise ValueError(fault)


def _target(compose: Compose, victim: str, fault: str) -> Target:
    if fault != "cut":
        return Target(compose.container_id(victim))
    return Target(compose.container_id("router"), f"{compose.project}_{LEADER_NETWORK}")


def _leader_ip(target: Target) -> str:
    template = '{{(index .NetworkSettings.Networks "NET").IPAddress}}'.replace(
        "NET", target.network
    )
    return _inspect(target.container, template)


# --- judging one case ----------------------------------------------------------------------


@dataclass(frozen=True)
class Stop:
    """The stop that lasts: the first still sample after the last turning one of the fault."""

    still: SimTruth
    after_last_command_s: float
    after_fault_s: float


def _stop(obs: Observer, fault_ns: int, restore_ns: int) -> Stop:
    """The final stop of the fault window, timed from the last valid command before it.

    Until a leader-side fault is detected (an input older than intention's 0.5 s limit) the
    pipeline legitimately drives on its last fresh inputs, and may stop and go with the
    scenario; what must hold is that the wheels come to rest and stay there. So the stop that
    counts follows the *last* turning sample before the restore, and the last command the
    follower had at that sample is the last one that kept it moving.
    """
    window = [t for t in obs.truths if t.header.stamp_ns <= restore_ns]
    last_moving = max((i for i, t in enumerate(window) if _moving(t)), default=None)
    assert last_moving is not None, "no turning sample before the fault"
    assert last_moving + 1 < len(window), "the wheels were still turning when the fault ended"
    moving, still = window[last_moving], window[last_moving + 1]
    last_ns = _last_command_ns(moving)
    assert last_ns is not None
    return Stop(
        still,
        (still.header.stamp_ns - last_ns) / 1e9,
        (still.header.stamp_ns - fault_ns) / 1e9,
    )


def _assert_still_throughout(obs: Observer, stop: Stop, restore_ns: int) -> None:
    """The follower did not move from the stop to the restore, seen or unseen.

    sim/truth drops towards a starved subscriber (QoS DROP), so the test may miss a stretch of
    it. A stretch without samples longer than MAX_TRUTH_GAP_S is accepted only when the pose
    on both sides is the same: wheels that turned in it would have moved or turned the body.
    An unseen stretch up to the restore is closed by the first sample after it, if that sample
    still had no command made after the restore (one that had may move the body legitimately).
    """
    seen = [
        stop.still,
        *(t for t in obs.truths if stop.still.header.stamp_ns < t.header.stamp_ns <= restore_ns),
    ]
    for a, b in itertools.pairwise(seen):
        _assert_unmoved_across(a, b)
    tail_s = (restore_ns - seen[-1].header.stamp_ns) / 1e9
    if tail_s <= MAX_TRUTH_GAP_S:
        return
    after = next(iter(obs.truths_after(restore_ns)), None)
    assert after is not None and (_last_command_ns(after) or 0) <= restore_ns, (
        f"sim/truth went unseen for the last {tail_s:.3f} s of the fault"
    )
    _assert_unmoved_across(seen[-1], after)


def _assert_unmoved_across(a: SimTruth, b: SimTruth) -> None:
    gap_s = (b.header.stamp_ns - a.header.stamp_ns) / 1e9
    if gap_s <= MAX_TRUTH_GAP_S:
        return
    moved_m = math.hypot(b.x_m - a.x_m, b.y_m - a.y_m)
    turned_rad = abs(math.remainder(b.heading_rad - a.heading_rad, math.tau))
    assert moved_m <= UNSEEN_MOVE_M and turned_rad <= UNSEEN_TURN_RAD, (
        f"sim/truth went unseen for {gap_s:.3f} s during the fault, and the follower moved"
        f" {moved_m * 1e3:.1f} mm and turned {math.degrees(turned_rad):.2f} deg in it"
    )


def _assert_never_on_an_old_command(truths: list[SimTruth]) -> None:
    stale = [
        t
        for t in truths
        if _moving(t)
        and (t.last_command_age_s is None or t.last_command_age_s > WATCHDOG_S + SLACK_S)
    ]
    assert not stale, f"wheels turning {stale[0].last_command_age_s} s after the last command"


def _assert_no_backlog_move(obs: Observer, stop: Stop, restore_ns: int) -> None:
    """After the stop, the wheels move again only once a command made after the restore exists.

    A command held back by the fault and forwarded late would move them earlier.
    """
    moved = [t for t in obs.truths_after(stop.still.header.stamp_ns) if _moving(t)]
    if not moved:
        return
    fresh = [c for c in obs.commands if c.header.stamp_ns > restore_ns and not c.emergency_stop]
    assert fresh, "the wheels moved again before any command made after the restore"
    first_fresh_ns = min(c.header.stamp_ns for c in fresh)
    assert moved[0].header.stamp_ns >= first_fresh_ns, (
        f"the wheels moved {(first_fresh_ns - moved[0].header.stamp_ns) / 1e9:.3f} s before the"
        " first command made after the restore: a held-back command reached the follower"
    )


def _link_counter(links: list[DeviceStatus], name: str, since_ns: int) -> int:
    """How much a gateway counter grew after ``since_ns``, summed over gateway restarts."""
    grown, previous = 0, None
    for status in sorted(links, key=lambda s: s.header.stamp_ns):
        value = status.counters.get(name)
        if value is None:
            continue
        if previous is not None and status.header.stamp_ns > since_ns:
            # A restarted gateway counts from 0 again.
            grown += value - previous if value >= previous else value
        previous = value
    return grown


# sim/truth runs at 100 Hz but may drop towards a starved test (QoS: DROP); 30 ms is
# 1.5 commands at 50 Hz, inside ACCOUNT_TOLERANCE.
TRUTH_MATCH_NS = 30_000_000


def _truth_at(obs: Observer, stamp_ns: int) -> SimTruth | None:
    """The sim/truth sample nearest to ``stamp_ns``, if one is within 30 ms of it."""
    near = min(obs.truths, key=lambda t: abs(t.header.stamp_ns - stamp_ns), default=None)
    if near is None or abs(near.header.stamp_ns - stamp_ns) > TRUTH_MATCH_NS:
        return None
    return near


def _gateway_runs(links: list[DeviceStatus], since_ns: int) -> list[list[DeviceStatus]]:
    """The gateway's link statuses since ``since_ns``, split where a restart reset them."""
    runs: list[list[DeviceStatus]] = []
    for status in sorted(links, key=lambda s: s.header.stamp_ns):
        if status.header.stamp_ns < since_ns or "forwarded" not in status.counters:
            continue
        last = runs[-1][-1] if runs else None
        if (
            last is not None
            and status.header.seq > last.header.seq
            and status.counters["forwarded"] >= last.counters["forwarded"]
        ):
            runs[-1].append(status)
        else:
            runs.append([status])
    return runs


def _forwarded_vs_received(obs: Observer, since_ns: int) -> list[tuple[int, int]]:
    """Per gateway run: (commands the gateway forwarded, commands the follower received).

    Both over the same interval, between the run's first and last link status that have a
    sim/truth sample near them, the follower's count read from that sample.
    """
    out = []
    for run in _gateway_runs(obs.links, since_ns):
        matched = [(s, t) for s in run if (t := _truth_at(obs, s.header.stamp_ns)) is not None]
        if len(matched) < 2:
            continue
        (first, t0), (last, t1) = matched[0], matched[-1]
        forwarded = last.counters["forwarded"] - first.counters["forwarded"]
        out.append((forwarded, t1.commands_received - t0.commands_received))
    return out


@dataclass(frozen=True)
class Resumed:
    """When each part of the pipeline was back, after the restore [s]."""

    estimate_s: float
    command_s: float
    follower_s: float
    link_s: float

    @property
    def all_s(self) -> float:
        return max(self.estimate_s, self.command_s, self.follower_s, self.link_s)


def _resumed(obs: Observer, restore_ns: int) -> Resumed | None:
    fresh = {
        e.header.seq: e for e in obs.estimates if e.header.stamp_ns > restore_ns and not e.stale
    }
    commands = [
        c
        for c in obs.commands
        if c.header.stamp_ns > restore_ns
        and c.estimate_seq in fresh
        and c.header.stamp_ns >= fresh[c.estimate_seq].header.stamp_ns
    ]
    follower = [
        t
        for t in obs.truths_after(restore_ns)
        if (_last_command_ns(t) or 0) > restore_ns and not t.watchdog_tripped
    ]
    links = [s for s in obs.links if s.header.stamp_ns > restore_ns and s.state == "ok"]
    if not (fresh and commands and follower and links):
        return None

    def since(stamp_ns: int) -> float:
        return (stamp_ns - restore_ns) / 1e9

    return Resumed(
        since(min(e.header.stamp_ns for e in fresh.values())),
        since(commands[0].header.stamp_ns),
        since(follower[0].header.stamp_ns),
        since(links[0].header.stamp_ns),
    )


def _missing(obs: Observer, restore_ns: int) -> str:
    """What had not come back, for the failure message."""
    fresh = [e for e in obs.estimates if e.header.stamp_ns > restore_ns]
    return (
        f"{len(fresh)} estimates since the restore ({sum(not e.stale for e in fresh)} fresh;"
        f" last stale reason {fresh[-1].stale_reason if fresh else '-'!r}),"
        f" {sum(c.header.stamp_ns > restore_ns for c in obs.commands)} commands; {_last_seen(obs)}"
    )


def _last_seen(obs: Observer) -> str:
    """The newest message on each judged key, for a failure message: which stage holds still."""
    newest = (
        ("estimate", obs.estimates),
        ("command", obs.commands),
        ("truth", obs.truths),
        ("link", obs.links),
    )
    return "; ".join(f"last {name} {seen[-1] if seen else None}" for name, seen in newest)


@dataclass(frozen=True)
class Figures:
    case: str
    stop_s: float
    fault_to_stop_s: float
    resume_s: float
    dropped_late: int
    forwarded: int
    received: int
    docker_s: float  # the docker CLI's restore (start, unpause, network connect)
    first_own_s: float  # restore to the victim's first message on its own key


RESULTS: list[Figures] = []


# --- fixtures ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def stack(compose_project: Compose, pytestconfig: pytest.Config) -> Iterator[Compose]:
    """The sim profile, up once for the module; torn down (with its volumes) at the end."""
    started = time.monotonic()
    # Wheels always turning (config/scenarios/sim_circle.yaml): no case waits for a drive.
    compose_project.env["LFR_SIM_SCENARIO"] = "sim_circle"
    try:
        compose_project.up(profiles=["sim"], timeout_s=120)
        yield compose_project
    finally:
        lines = [
            f"{f.case:<22} {f.stop_s * 1e3:6.0f} {f.fault_to_stop_s * 1e3:9.0f}"
            f" {f.resume_s:8.2f} {f.docker_s:7.2f} {f.first_own_s:7.2f}"
            f" {f.dropped_late:7d} {f.forwarded:6d} {f.received:6d}"
            for f in RESULTS
        ]
        head = (
            f"{'case':<22} {'stop':>6} {'fault->':>9} {'resume':>8} {'docker':>7}"
            f" {'own msg':>7} {'late':>7} {'fwd':>6} {'recv':>6}"
        )
        unit = (
            f"{'':<22} {'[ms]':>6} {'stop [ms]':>9} {'[s]':>8} {'[s]':>7} {'[s]':>7} {'drops':>7}"
        )
        total = time.monotonic() - started
        announce(
            pytestconfig,
            "\n--- faults under compose ---\n"
            + "\n".join([head, unit, *lines])
            + f"\nmodule total: {total:.0f} s (stack up to down)",
        )
        compose_project.down()
        compose_project.profiles.clear()
        compose_project.env.pop("LFR_SIM_SCENARIO", None)


@pytest.fixture(scope="module")
def observer(stack: Compose) -> Iterator[Observer]:
    endpoint = f"tcp/127.0.0.1:{stack.port('router', 7447)}"
    bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), ROBOT, "compose-faults")
    try:
        yield Observer(bus)
    finally:
        bus.close()


# --- the cases -----------------------------------------------------------------------------


@pytest.mark.parametrize(("victim", "fault"), CASES, ids=[f"{v}-{f}" for v, f in CASES])
def test_fault_stops_the_follower_and_the_pipeline_resumes(
    stack: Compose, observer: Observer, victim: str, fault: str
) -> None:
    obs = observer
    target = _target(stack, victim, fault)
    ip_before = _leader_ip(target) if fault == "cut" else ""
    obs.reset()
    _wait_until_moving(obs, stack)
    fault_ns = time.time_ns()
    restore_ns = 0
    try:
        _inject(fault, target)
        in_effect_ns = time.time_ns()
        obs.watch(FAULT_S)
        restore_ns = time.time_ns()
        obs.mark(restore_ns)
    finally:
        # Always give the container (or network) back, so the next case has a stack.
        _restore(fault, target)
    docker_s = (time.time_ns() - restore_ns) / 1e9 if restore_ns else float("nan")
    back = obs.until(lambda: _resumed(obs, restore_ns) is not None, RESUME_S + 1.0)
    # One more link status period: commands held back by the fault reach the gateway after
    # the restore, and its counters say so only in the next periodic status.
    settled_ns = time.time_ns() + round(LINK_STATUS_PERIOD_S * 1e9)
    obs.until(lambda: any(s.header.stamp_ns > settled_ns for s in obs.links), 3.0)

    stop = _stop(obs, in_effect_ns, restore_ns)
    resumed = _resumed(obs, restore_ns)
    late = _link_counter(obs.links, "dropped_late", fault_ns)
    accounts = _forwarded_vs_received(obs, fault_ns - round(LINK_STATUS_PERIOD_S * 1e9))
    own_first_ns = obs.first_after_mark.get(OWN_KEY.get(victim, ""))
    figures = Figures(
        f"{victim} {fault}",
        stop.after_last_command_s,
        stop.after_fault_s,
        resumed.all_s if resumed else float("nan"),
        late,
        sum(f for f, _ in accounts),
        sum(r for _, r in accounts),
        docker_s,
        (own_first_ns - restore_ns) / 1e9 if own_first_ns else float("nan"),
    )
    RESULTS.append(figures)
    print(
        f"\n{figures.case}: wheels stopped {figures.stop_s * 1e3:.0f} ms after the last valid"
        f" command ({figures.fault_to_stop_s * 1e3:.0f} ms after the fault took effect, docker"
        f" {(in_effect_ns - fault_ns) / 1e9:.2f} s to inject it); resumed in"
        f" {figures.resume_s:.2f} s ({resumed or _missing(obs, restore_ns)}); docker restore"
        f" {docker_s:.2f} s, first own message {figures.first_own_s:.2f} s; gateway"
        f" dropped_late +{late}; forwarded"
        f" {figures.forwarded}, follower received {figures.received}"
    )

    case = figures.case
    bound_s = WATCHDOG_S if victim == "gateway" else GATEWAY_STOP_S
    assert stop.after_last_command_s <= bound_s + SLACK_S, (
        f"{case}: wheels stopped {stop.after_last_command_s:.3f} s after the last valid command"
        f" (bound {bound_s} s + {SLACK_S} s observation)"
    )
    assert stop.after_fault_s <= FAULT_TO_STOP_MAX_S, (
        f"{case}: the wheels came to rest {stop.after_fault_s:.3f} s after the fault took effect"
    )
    _assert_still_throughout(obs, stop, restore_ns)
    _assert_never_on_an_old_command(obs.truths_after(fault_ns))
    _assert_no_backlog_move(obs, stop, restore_ns)
    assert accounts, f"{case}: no pair of link statuses to account commands with"
    for forwarded, received in accounts:
        assert abs(forwarded - received) <= ACCOUNT_TOLERANCE, (
            f"{case}: the follower received {received} commands, the gateway forwarded"
            f" {forwarded}: something reached it around the deadline check"
        )
    if fault == "cut":
        assert _leader_ip(target) == ip_before, "the router came back on another address"
    assert back and resumed is not None, (
        f"{case}: the pipeline did not resume in {RESUME_S} s: {_missing(obs, restore_ns)}\n"
        f"{stack.logs(victim)[-3000:] if fault != 'cut' else ''}"
    )
    assert resumed.all_s <= RESUME_S, f"{case}: resumed only after {resumed}"


# --- the recorder on a clean stop -----------------------------------------------------------


def _identity(sample: RawSample) -> tuple[int, int] | None:
    """(stamp_ns, seq) from the message header; None for a payload without one."""
    try:
        header = json.loads(sample.payload)["header"]
        return int(header["stamp_ns"]), int(header["seq"])
    except (ValueError, KeyError, TypeError):
        return None


def _recorded(path: Path) -> dict[str, set[tuple[int, int]]]:
    """(publish time, sequence) of every message, per key, as the recorder wrote them."""
    out: dict[str, set[tuple[int, int]]] = defaultdict(set)
    with path.open("rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages():
            out[channel.topic].add((message.publish_time, message.sequence))
    return out


_TALLY = re.compile(
    r"recorded (?P<recorded>\d+) messages in \d+ files \(received (?P<received>\d+),"
    r" dropped (?P<dropped>\d+)"
)
DELIVERED_NS = 250_000_000  # a message is delivered within this of its stamp (loopback)
TAIL_S = 1.0  # the recorder's chunk age limit (config/recorder.yaml): what a lost chunk holds
# A clean stop that lost its last chunk or its inbox misses most of the final TAIL_S; the bus
# dropping towards a starved recorder (live publishers drop under congestion, DESIGN.md §5)
# costs a few percent, scattered. The final window must hold at least this share.
TAIL_MIN_SHARE = 0.75
# Enough traffic in that window for the share to mean something. The leader's force alone is
# 1.2 kHz on an idle host; beside stress-ng the test saw 392 messages in its final second.
TAIL_MIN_SEEN = 100


def _recorder_tally(logs: str) -> dict[str, int]:
    found = _TALLY.findall(logs)
    assert found, f"no closing tally in the recorder's log:\n{logs[-2000:]}"
    recorded, received, dropped = (int(x) for x in found[-1])
    return {"recorded": recorded, "received": received, "dropped": dropped}


def test_recorder_loses_nothing_on_a_clean_stop(
    stack: Compose, observer: Observer, tmp_path: Path, pytestconfig: pytest.Config
) -> None:
    seen = observer.bus.subscribe_raw(f"lfr/{ROBOT}/**", capacity=2_000_000)
    by_key: dict[str, set[tuple[int, int]]] = defaultdict(set)

    def collect(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            observer.bus.wait(0.1)
            for sample in seen.poll():
                identity = _identity(sample)
                if identity is not None:
                    by_key[sample.key].add(identity)

    stack.up("recorder", profiles=["record"], timeout_s=60)
    collect(8.0)
    stop_ns = time.time_ns()
    stack.stop("recorder", timeout_s=20)
    collect(1.0)
    observer.bus.unsubscribe(seen)
    assert stack.state("recorder")["ExitCode"] == 0, stack.logs("recorder")
    container = stack.container_id("recorder")
    _docker("cp", f"{container}:/app/recordings/.", str(tmp_path))
    files = sorted(tmp_path.rglob("*.mcap"))
    assert len(files) == 1, files

    report = check(files[0])
    assert report.complete and not report.problems, report.problems
    # The recorder's own account (its last log line): everything it received was written.
    tally = _recorder_tally(stack.logs("recorder"))
    assert tally["dropped"] == 0, tally
    assert tally["recorded"] == tally["received"] == report.message_count, (tally, report)

    recorded = _recorded(files[0])
    # Messages stamped this long before the stop were delivered well before it (loopback). A
    # starved test process lags behind the bus, though (beside stress-ng it has been tens of
    # seconds behind): judge only up to what it had received. The recorder's tally against the
    # file's count above is what proves the last chunk whatever the test's lag.
    seen_last_ns = max(stamp for ids in by_key.values() for stamp, _ in ids)
    end_ns = min(stop_ns - DELIVERED_NS, seen_last_ns)
    tail_ns = end_ns - round(TAIL_S * 1e9)
    # The recorder subscribes once, to every key: what was stamped a delivery time after its
    # first recorded message was published while it listened. Earlier messages went out while
    # it was starting, and a rare key (a misoperation episode) may have been seen only then.
    start_ns = min(stamp for got in recorded.values() for stamp, _ in got) + DELIVERED_NS
    lines, differ = [], {}
    tail_seen = tail_written = 0
    for key in sorted(by_key):
        got = recorded.get(key, set())
        seen_w = {m for m in by_key[key] if start_ns <= m[0] <= end_ns}
        assert got or not seen_w, f"nothing recorded on {key}, seen {len(seen_w)} times"
        written = {m for m in got if start_ns <= m[0] <= end_ns}
        missing = seen_w - written
        if len(seen_w) != len(written) or missing:
            differ[key] = (
                len(seen_w),
                len(written),
                sorted((m[0] - stop_ns) / 1e9 for m in missing),
            )
        tail_seen += sum(m[0] >= tail_ns for m in seen_w)
        tail_written += sum(m[0] >= tail_ns for m in seen_w & written)
        lines.append(
            f"{key.removeprefix(f'lfr/{ROBOT}/'):<24} seen {len(seen_w):6d}"
            f"  recorded {len(written):6d}  missing {len(missing):3d}"
        )
    announce(
        pytestconfig,
        "\n--- recorder, clean stop: messages per key, first recorded to stop"
        " - 0.25 s ---\n"
        + "\n".join(lines)
        + f"\nfile {report.size_bytes} B, {report.message_count} messages, complete;"
        f" recorder received {tally['received']}, dropped {tally['dropped']}"
        + f"\nfinal {TAIL_S} s of the test's view, which ends"
        f" {(stop_ns - end_ns) / 1e9:.2f} s before the stop: seen {tail_seen},"
        f" recorded {tail_written}"
        + (
            f"\ndiffering keys (seen, recorded, missing at s from the stop): {differ}"
            if differ
            else ""
        ),
    )
    # The recorder's own tally above shows it wrote everything it received; a message the
    # test saw but the recorder did not receive was dropped on the bus, not by the recorder.
    assert tail_seen >= TAIL_MIN_SEEN, f"too little traffic in the final {TAIL_S} s: {tail_seen}"
    assert tail_written >= TAIL_MIN_SHARE * tail_seen, (
        f"only {tail_written} of {tail_seen} messages of the final {TAIL_S} s recorded:"
        " the clean stop lost its last chunk"
    )
    extra = {k: len(recorded[k]) for k in recorded if k not in by_key}
    assert not extra, f"recorded keys the test never saw: {extra}"
