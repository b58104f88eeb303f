"""``lfr sim``: the whole simulated pipeline as native processes on loopback, no Docker.

The launcher holds a Zenoh peer listening on ``tcp/127.0.0.1:7447`` (the embedded default
every service connects to), starts each service of the pipeline as ``python -m
services.<module>``, shows the live estimate view, and stops everything on Ctrl-C or after
``--duration`` seconds. Services read their defaults from config/ (``--config-dir``).

``--scenario FILE`` makes the three simulators (sim_leptrino's force, the simulated camera's
step length, sim_follower's world) play FILE with one shared scenario start: a Unix instant
``--start-delay`` seconds after launch (``scenario_start_ns`` / the ``sim:`` source's
``start_ns``), so every device is at scenario time 0 at the same moment however long its
process took to come up; until then each holds the first segment. A scenario that does not
loop stops the run ``--tail`` seconds after its end unless ``--duration`` says otherwise.
``--record DIR`` also runs the recorder into DIR, labelled with the scenario name (``sim``
without a scenario). ``--force-decimation N`` publishes the mean of every N force frames
(1.2 kHz / N) instead of every frame, which keeps recordings small. Without options ``lfr
sim`` runs the default looping session as before.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from schemas.topics import ESTIMATE, FOLLOWER_STATE, FORCE, SIM_TRUTH, STEP_LENGTH, Topic
from services.common.bus import Bus, BusError
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.common.watch import HEADER, format_estimate
from services.scenario import Scenario, ScenarioError, load_scenario

HUB_ENDPOINT = "tcp/127.0.0.1:7447"
# The drivers' config files name the hardware ports; in the sim they dial the simulators.
SIM_LEPTRINO = "socket://127.0.0.1:5760"
SIM_FOLLOWER = "socket://127.0.0.1:5770"


@dataclass(frozen=True, slots=True)
class Process:
    name: str
    module: str
    env: tuple[tuple[str, str], ...] = ()


# Devices first, so the drivers find them listening.
SIM_PIPELINE = (
    Process("sim_leptrino", "services.leader_sensor.sim_device"),
    Process("sim_follower", "services.sim_follower"),
    Process("leader_sensor", "services.leader_sensor", (("LEADER_SENSOR_PORT", SIM_LEPTRINO),)),
    Process("vision", "services.vision", (("VISION_SOURCE", "sim:"),)),
    Process("gateway", "services.gateway", (("GATEWAY_PORT_URL", SIM_FOLLOWER),)),
    Process("intention", "services.intention"),
    Process("motion", "services.motion"),
)


RECORDER = Process("recorder", "services.recorder")
NS_PER_S = 1_000_000_000


# What must flow before scenario time 0 for the run to play the scenario from its start.
READY_TOPICS: tuple[Topic[Any], ...] = (FORCE, STEP_LENGTH, FOLLOWER_STATE)


@dataclass(frozen=True, slots=True)
class Plan:
    """What one ``lfr sim`` run starts and for how long (built from the arguments)."""

    processes: tuple[Process, ...]
    end_after_s: float | None  # from launch; None runs until Ctrl-C
    ready_by_s: float | None = None  # from launch: scenario time 0, when inputs must flow


def scenario_env(path: Path, start_ns: int) -> dict[str, tuple[tuple[str, str], ...]]:
    """Per simulator, the settings that make it play ``path`` from the shared ``start_ns``."""
    target = str(path.resolve())
    return {
        "sim_leptrino": (
            ("SIM_LEPTRINO_SCENARIO", target),
            ("SIM_LEPTRINO_SCENARIO_START_NS", str(start_ns)),
        ),
        "sim_follower": (
            ("SIM_FOLLOWER_SCENARIO", target),
            ("SIM_FOLLOWER_SCENARIO_START_NS", str(start_ns)),
        ),
        "vision": (("VISION_SOURCE", f"sim:{target}?start_ns={start_ns}"),),
    }


def recorder_process(directory: Path, label: str) -> Process:
    """The recorder writing ``<label>_<UTC start>.mcap`` files into ``directory``."""
    return replace(
        RECORDER,
        env=(
            ("RECORDER_SINK__DIRECTORY", str(directory.resolve())),
            ("RECORDER_SINK__LABEL", label),
            ("RECORDER_PROFILE", "sim"),
        ),
    )


def force_decimation_env(decimation: int) -> tuple[tuple[str, str], ...]:
    """leader_sensor settings publishing the boxcar mean of every ``decimation`` frames."""
    if decimation == 1:
        return ()
    return (
        ("LEADER_SENSOR_PROCESSING__DECIMATION", str(decimation)),
        ("LEADER_SENSOR_PROCESSING__DECIMATION_MODE", "mean"),
    )


def _with_env(proc: Process, extra: dict[str, tuple[tuple[str, str], ...]]) -> Process:
    added = extra.get(proc.name, ())
    # Later entries win in the child's environment (dict update), so these override defaults.
    return replace(proc, env=proc.env + added) if added else proc


def plan(
    pipeline: tuple[Process, ...],
    scenario: tuple[Path, Scenario] | None,
    start_ns: int,
    launch_ns: int,
    record_dir: Path | None = None,
    duration_s: float | None = None,
    tail_s: float = 2.0,
    force_decimation: int = 1,
) -> Plan:
    """The processes to start, in order, and when to stop (``*_ns`` are Unix times)."""
    extra: dict[str, tuple[tuple[str, str], ...]] = {}
    if scenario is not None:
        extra.update(scenario_env(scenario[0], start_ns))
    extra["leader_sensor"] = force_decimation_env(force_decimation)
    processes = tuple(_with_env(p, extra) for p in pipeline)
    if record_dir is not None:
        label = "sim" if scenario is None else scenario[1].name
        # First, so the file holds every service's first messages.
        processes = (recorder_process(record_dir, label), *processes)
    end_after_s = duration_s
    if end_after_s is None and scenario is not None and not scenario[1].loop:
        end_after_s = (start_ns - launch_ns) / NS_PER_S + scenario[1].duration_s + tail_s
    ready_by_s = None if scenario is None else (start_ns - launch_ns) / NS_PER_S
    return Plan(processes, end_after_s, ready_by_s)


def available(pipeline: tuple[Process, ...]) -> list[Process]:
    return [p for p in pipeline if importlib.util.find_spec(p.module) is not None]


def _child_env(config_dir: str, robot_id: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        LFR_CONFIG_DIR=config_dir,
        LFR_ROBOT_ID=robot_id,
        LFR_ZENOH__MODE="peer",
        LFR_ZENOH__CONNECT=f'["{HUB_ENDPOINT}"]',
    )
    return env


def start(processes: list[Process], env: dict[str, str]) -> list[subprocess.Popen[bytes]]:
    children = []
    for proc in processes:
        child_env = env | dict(proc.env)
        children.append(subprocess.Popen([sys.executable, "-m", proc.module], env=child_env))
        time.sleep(0.3)  # let device servers bind before their drivers dial
    return children


def stop_all(children: list[subprocess.Popen[bytes]], grace_s: float = 5.0) -> None:
    for child in children:
        if child.poll() is None:
            child.terminate()
    deadline = time.monotonic() + grace_s
    for child in children:
        try:
            child.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()


class _Readiness:
    """Which of :data:`READY_TOPICS` have delivered a message, checked once at scenario start."""

    def __init__(self, bus: Bus, deadline_s: float | None) -> None:
        self.inboxes = [bus.subscribe(topic, capacity=4) for topic in READY_TOPICS]
        self.deadline = deadline_s  # monotonic [s]
        self.late: list[str] | None = None  # set at the deadline: keys still silent then

    def check(self) -> None:
        for inbox in self.inboxes:
            inbox.poll()
        if self.deadline is None or self.late is not None or time.monotonic() < self.deadline:
            return
        self.late = [t.suffix for t, i in zip(READY_TOPICS, self.inboxes, strict=True)
                     if i.last is None]  # fmt: skip
        if self.late:
            missing = ", ".join(self.late)
            print(f"lfr sim: at scenario time 0 nothing yet on {missing}: the run misses the "
                  "scenario's start (raise --start-delay)", file=sys.stderr)  # fmt: skip


def _show(
    bus: Bus,
    run_plan: Plan,
    launched_s: float,
    processes: list[Process],
    children: list[subprocess.Popen[bytes]],
) -> int:
    """Print estimates until the plan's end (times from ``launched_s``, monotonic [s])."""
    estimates = bus.subscribe(ESTIMATE)
    truth = bus.subscribe(SIM_TRUTH, capacity=4)
    ready_by_s = run_plan.ready_by_s
    ready = _Readiness(bus, None if ready_by_s is None else launched_s + ready_by_s)
    print(HEADER, flush=True)
    duration_s = run_plan.end_after_s
    end = None if duration_s is None else launched_s + duration_s
    shown = 0
    while end is None or time.monotonic() < end:
        bus.wait(0.5)
        for received in estimates.poll():
            print(format_estimate(received.msg, now_ns()), flush=True)
            shown += 1
        truth.poll()
        ready.check()
        for proc, child in zip(processes, children, strict=True):
            if child.poll() is not None:
                print(f"lfr sim: {proc.name} exited with {child.returncode}", file=sys.stderr)
                return 1
    last = truth.last
    if last is not None:
        t = last.msg
        print(f"follower at x={t.x_m:.2f} m y={t.y_m:.2f} m, collisions {t.collisions}")
    print(f"{shown} estimates received", flush=True)
    return 0 if shown and not ready.late else 1


def _plan_from_args(args: argparse.Namespace) -> Plan:
    """Raises ScenarioError for a scenario file that does not load."""
    scenario = None
    if args.scenario is not None:
        path = Path(args.scenario)
        scenario = (path, load_scenario(path))
    launch_ns = now_ns()
    start_ns = launch_ns + round(args.start_delay * NS_PER_S)
    if scenario is not None:
        print(f"lfr sim: {scenario[1].name} starts at scenario_start_ns={start_ns}", flush=True)
    return plan(
        tuple(available(SIM_PIPELINE)),
        scenario,
        start_ns,
        launch_ns,
        record_dir=None if args.record is None else Path(args.record),
        duration_s=args.duration,
        tail_s=args.tail,
        force_decimation=args.force_decimation,
    )


def run(args: argparse.Namespace) -> int:
    launched_s = time.monotonic()
    try:
        run_plan = _plan_from_args(args)
    except ScenarioError as exc:
        print(f"lfr sim: {exc}", file=sys.stderr)
        return 2
    processes = list(run_plan.processes)
    if not available(SIM_PIPELINE):
        print("lfr sim: no pipeline services are installed", file=sys.stderr)
        return 2
    if args.record is not None and importlib.util.find_spec(RECORDER.module) is None:
        print("lfr sim: --record needs the recorder service, not installed", file=sys.stderr)
        return 2
    try:
        hub = Bus.open(
            ZenohSettings(mode="peer", connect=(), listen=(HUB_ENDPOINT,)), args.robot, "sim"
        )
    except BusError as exc:
        print(f"lfr sim: cannot listen on {HUB_ENDPOINT} (another sim running?): {exc}")
        return 3
    children = start(processes, _child_env(args.config_dir, args.robot))
    try:
        return _show(hub, run_plan, launched_s, processes, children)
    except KeyboardInterrupt:
        return 0
    finally:
        # The recorder first, so the file ends on the running pipeline, not on its shutdown.
        recording = [c for p, c in zip(processes, children, strict=True) if p.name == "recorder"]
        stop_all(recording)
        stop_all(children)
        hub.close()


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser("sim", help="run the simulated pipeline natively on loopback")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--config-dir", default="config", help="directory of service configs")
    parser.add_argument("--robot", default="r1", help="robot id")
    parser.add_argument(
        "--scenario", metavar="FILE", help="scenario YAML all three simulators play together"
    )
    parser.add_argument(
        "--start-delay",
        type=float,
        default=10.0,
        metavar="S",
        help="scenario time 0 this long after launch, once every device is up (default 10 s)",
    )
    parser.add_argument(
        "--tail",
        type=float,
        default=2.0,
        metavar="S",
        help="a non-looping scenario: stop this long after its end (default 2 s)",
    )
    parser.add_argument("--record", metavar="DIR", help="also run the recorder into DIR")
    parser.add_argument(
        "--force-decimation",
        type=_positive_int,
        default=1,
        metavar="N",
        help="publish the mean of every N force frames (12: 100 Hz); default every frame",
    )
    parser.set_defaults(func=run)


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value
