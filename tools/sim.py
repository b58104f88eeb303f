"""``lfr sim``: the whole simulated pipeline as native processes on loopback, no Docker.

The launcher holds a Zenoh peer listening on ``tcp/127.0.0.1:7447`` (the embedded default
every service connects to; ``--zenoh-endpoint`` moves it, and ``--leptrino-port``,
``--leptrino-control-port`` and ``--follower-port`` the simulators' 5760, 5761 and 5770, so
two runs can share a machine), starts each service of the pipeline (the registry's ``sim``
entries, services/registry.py) as ``python -m <package>``, shows the live estimate view, and
stops everything on Ctrl-C or after ``--duration`` seconds. Services read their defaults from
config/ (``--config-dir``); the launcher sets the settings the registry names for it.

``--scenario FILE`` makes the three simulators (sim_leptrino's force, the simulated camera's
step length, sim_follower's world) play FILE with one shared scenario start: a Unix instant
``--start-delay`` seconds after launch (``scenario_start_ns`` / the ``sim:`` source's
``start_ns``), so every device is at scenario time 0 at the same moment however long its
process took to come up; until then each holds the first segment. A scenario that does not
loop stops the run ``--tail`` seconds after its end unless ``--duration`` says otherwise.
``--record DIR`` also runs the recorder into DIR, labelled with the scenario name (``sim``
without a scenario). ``--force-decimation N`` publishes the mean of every N force frames
(1.2 kHz / N) instead of every frame, which keeps recordings small. ``--viz`` also runs the viz
service: open ws://localhost:8765 in Foxglove (README, "Live view in Foxglove"). Without
options ``lfr sim`` runs the default looping session as before.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from schemas.topics import ESTIMATE, FOLLOWER_STATE, FORCE, SIM_TRUTH, STEP_LENGTH, Topic
from services import registry
from services.common.bus import Bus, BusError
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.registry import BY_NAME, ServiceSpec, SimSetting
from services.scenario import Scenario, ScenarioError, load_scenario
from tools.watch import HEADER, format_estimate

Settings = dict[SimSetting, str]
Env = tuple[tuple[str, str], ...]
Children = list[subprocess.Popen[bytes]]


@dataclass(frozen=True, slots=True)
class Endpoints:
    """Where a run listens: the launcher's Zenoh endpoint and the simulators' TCP ports.

    The defaults are those of config/ (sim_leptrino.yaml, sim_follower.yaml) and of every
    service's embedded Zenoh default; other values let two runs share a machine.
    """

    zenoh: str = "tcp/127.0.0.1:7447"
    leptrino: int = 5760
    leptrino_control: int = 5761
    follower: int = 5770

    def settings(self) -> Settings:
        """What every run sets: each service gets those its registry entry names."""
        return {
            SimSetting.LEPTRINO_LISTEN: str(self.leptrino),
            SimSetting.LEPTRINO_CONTROL_LISTEN: str(self.leptrino_control),
            SimSetting.FOLLOWER_LISTEN: str(self.follower),
            # The drivers' config files name the hardware ports; here they dial the simulators.
            SimSetting.FORCE_SENSOR_PORT: f"socket://127.0.0.1:{self.leptrino}",
            SimSetting.FOLLOWER_PORT: f"socket://127.0.0.1:{self.follower}",
            SimSetting.SOURCE: "sim:",
        }


DEFAULT_ENDPOINTS = Endpoints()


@dataclass(frozen=True, slots=True)
class Process:
    """One child of the run: ``python -m <module>`` with ``env`` on top of the shared one."""

    name: str
    module: str
    env: Env = ()


def settings_env(spec: ServiceSpec, values: Settings) -> Env:
    """The environment giving ``spec`` those of ``values`` its registry entry names."""
    return tuple((spec.sim_env[k], v) for k, v in values.items() if k in spec.sim_env)


def _process(spec: ServiceSpec, values: Settings) -> Process:
    return Process(spec.name, spec.package, settings_env(spec, values))


def pipeline(endpoints: Endpoints) -> tuple[Process, ...]:
    """The registry's sim services in its order: devices first, so drivers find them listening."""
    return tuple(_process(spec, endpoints.settings()) for spec in registry.SIM_PIPELINE)


SIM_PIPELINE = pipeline(DEFAULT_ENDPOINTS)
RECORDER = _process(BY_NAME["recorder"], {})
VIZ = _process(BY_NAME["viz"], {})  # its port and bind address: config/viz.yaml
NS_PER_S = 1_000_000_000


# What must flow before scenario time 0 for the run to play the scenario from its start.
READY_TOPICS: tuple[Topic[Any], ...] = (FORCE, STEP_LENGTH, FOLLOWER_STATE)


@dataclass(frozen=True, slots=True)
class Plan:
    """What one ``lfr sim`` run starts and for how long (built from the arguments)."""

    processes: tuple[Process, ...]
    end_after_s: float | None  # from launch; None runs until Ctrl-C
    ready_by_s: float | None = None  # from launch: scenario time 0, when inputs must flow


def scenario_settings(path: Path, start_ns: int) -> Settings:
    """What makes the three simulators play ``path`` from the shared ``start_ns``."""
    target = str(path.resolve())
    return {
        SimSetting.SCENARIO: target,
        SimSetting.SCENARIO_START_NS: str(start_ns),
        SimSetting.SOURCE: f"sim:{target}?start_ns={start_ns}",  # the simulated camera
    }


def recorder_process(directory: Path, label: str) -> Process:
    """The recorder writing ``<label>_<UTC start>.mcap`` files into ``directory``."""
    values = {
        SimSetting.SINK_DIRECTORY: str(directory.resolve()),
        SimSetting.SINK_LABEL: label,
        SimSetting.PROFILE: "sim",
    }
    return replace(RECORDER, env=settings_env(BY_NAME[RECORDER.name], values))


def force_decimation_settings(decimation: int) -> Settings:
    """leader_sensor publishing the boxcar mean of every ``decimation`` frames."""
    if decimation == 1:
        return {}
    return {SimSetting.DECIMATION: str(decimation), SimSetting.DECIMATION_MODE: "mean"}


def _with_settings(proc: Process, values: Settings) -> Process:
    added = settings_env(BY_NAME[proc.name], values)
    # Later entries win in the child's environment (dict update), so these override defaults.
    return replace(proc, env=proc.env + added) if added else proc


def _end_after_s(
    scenario: Scenario | None, start_after_s: float, duration_s: float | None, tail_s: float
) -> float | None:
    """When the run stops, from launch: ``--duration``, else a one-shot scenario's end + tail."""
    if duration_s is not None or scenario is None or scenario.loop:
        return duration_s
    return start_after_s + scenario.duration_s + tail_s


def plan(
    pipeline: tuple[Process, ...],
    scenario: tuple[Path, Scenario] | None,
    start_ns: int,
    launch_ns: int,
    record_dir: Path | None = None,
    duration_s: float | None = None,
    tail_s: float = 2.0,
    force_decimation: int = 1,
    viz: bool = False,
    sched_fifo: int = 0,
) -> Plan:
    """The processes to start, in order, and when to stop (``*_ns`` are Unix times)."""
    values = force_decimation_settings(force_decimation)
    if sched_fifo:
        values[SimSetting.SCHED_FIFO_PRIORITY] = str(sched_fifo)
    if scenario is not None:
        values |= scenario_settings(scenario[0], start_ns)
    processes = tuple(_with_settings(p, values) for p in pipeline)
    if record_dir is not None:
        label = "sim" if scenario is None else scenario[1].name
        # First, so the file holds every service's first messages.
        processes = (recorder_process(record_dir, label), *processes)
    if viz:
        processes = (*processes, VIZ)
    start_after_s = (start_ns - launch_ns) / NS_PER_S
    played = None if scenario is None else scenario[1]
    end_after_s = _end_after_s(played, start_after_s, duration_s, tail_s)
    return Plan(processes, end_after_s, None if scenario is None else start_after_s)


def available(pipeline: tuple[Process, ...]) -> list[Process]:
    return [p for p in pipeline if importlib.util.find_spec(p.module) is not None]


def child_env(base: Mapping[str, str], config_dir: str, robot_id: str, hub: str) -> dict[str, str]:
    """Every child's environment: ``base`` (the launcher's) with the run's bus and config."""
    return dict(base) | {
        "LFR_CONFIG_DIR": config_dir,
        "LFR_ROBOT_ID": robot_id,
        "LFR_ZENOH__MODE": "peer",
        "LFR_ZENOH__CONNECT": json.dumps([hub]),  # the launcher's peer, --zenoh-endpoint
    }


def start(processes: list[Process], env: dict[str, str]) -> Children:
    children = []
    for proc in processes:
        child_env = env | dict(proc.env)
        children.append(subprocess.Popen([sys.executable, "-m", proc.module], env=child_env))
        time.sleep(0.3)  # let device servers bind before their drivers dial
    return children


def stop_all(children: Children, grace_s: float = 5.0) -> None:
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
        self.late = [
            t.suffix for t, i in zip(READY_TOPICS, self.inboxes, strict=True) if i.last is None
        ]
        if self.late:
            missing = ", ".join(self.late)
            print(
                f"lfr sim: at scenario time 0 nothing yet on {missing}: the run misses the "
                "scenario's start (raise --start-delay)",
                file=sys.stderr,
            )


def _exited(processes: list[Process], children: Children) -> bool:
    """Whether a child has exited (said on stderr): the run cannot go on without it."""
    for proc, child in zip(processes, children, strict=True):
        if child.poll() is not None:
            print(f"lfr sim: {proc.name} exited with {child.returncode}", file=sys.stderr)
            return True
    return False


def _show(
    bus: Bus, run_plan: Plan, launched_s: float, processes: list[Process], children: Children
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
        if _exited(processes, children):
            return 1
    if truth.last is not None:
        t = truth.last.msg
        print(f"follower at x={t.x_m:.2f} m y={t.y_m:.2f} m, collisions {t.collisions}")
    print(f"{shown} estimates received", flush=True)
    return 0 if shown and not ready.late else 1


def endpoints_from_args(args: argparse.Namespace) -> Endpoints:
    return Endpoints(
        zenoh=args.zenoh_endpoint,
        leptrino=args.leptrino_port,
        leptrino_control=args.leptrino_control_port,
        follower=args.follower_port,
    )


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
        tuple(available(pipeline(endpoints_from_args(args)))),
        scenario,
        start_ns,
        launch_ns,
        record_dir=None if args.record is None else Path(args.record),
        duration_s=args.duration,
        tail_s=args.tail,
        force_decimation=args.force_decimation,
        viz=args.viz,
        sched_fifo=args.sched_fifo,
    )


def _not_installed(args: argparse.Namespace) -> str | None:
    """Why the run cannot start for want of installed services, or None."""
    if not available(SIM_PIPELINE):
        return "no pipeline services are installed"
    if args.record is not None and importlib.util.find_spec(RECORDER.module) is None:
        return "--record needs the recorder service, not installed"
    if args.viz and importlib.util.find_spec(VIZ.module) is None:
        return "--viz needs the viz service, not installed"
    return None


def _stop(processes: list[Process], children: Children) -> None:
    # The recorder first, so the file ends on the running pipeline, not on its shutdown.
    recording = [c for p, c in zip(processes, children, strict=True) if p.name == RECORDER.name]
    stop_all(recording)
    stop_all(children)


def run(args: argparse.Namespace) -> int:
    launched_s = time.monotonic()
    try:
        run_plan = _plan_from_args(args)
    except ScenarioError as exc:
        print(f"lfr sim: {exc}", file=sys.stderr)
        return 2
    missing = _not_installed(args)
    if missing is not None:
        print(f"lfr sim: {missing}", file=sys.stderr)
        return 2
    endpoint = args.zenoh_endpoint
    hub_settings = ZenohSettings(mode="peer", connect=(), listen=(endpoint,))
    try:
        hub = Bus.open(hub_settings, args.robot, "sim")
    except BusError as exc:
        print(
            f"lfr sim: cannot listen on {endpoint} (another sim running? see --zenoh-endpoint):"
            f" {exc}",
            file=sys.stderr,
        )
        return 3
    processes = list(run_plan.processes)
    children = start(processes, child_env(os.environ, args.config_dir, args.robot, endpoint))
    try:
        return _show(hub, run_plan, launched_s, processes, children)
    except KeyboardInterrupt:
        return 0
    finally:
        _stop(processes, children)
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
        "--viz",
        action="store_true",
        help="also serve the bus to Foxglove on ws://localhost:8765 (config/viz.yaml)",
    )
    parser.add_argument(
        "--force-decimation",
        type=_positive_int,
        default=1,
        metavar="N",
        help="publish the mean of every N force frames (12: 100 Hz); default every frame",
    )
    parser.add_argument(
        "--sched-fifo",
        type=_fifo_priority,
        default=0,
        metavar="PRIO",
        help="run the force's path (leader_sensor, motion, gateway) and the simulated devices"
        " under SCHED_FIFO at PRIO (1..99; needs CAP_SYS_NICE or an rtprio limit)",
    )
    _add_endpoint_arguments(parser)
    parser.set_defaults(func=run)


def _add_endpoint_arguments(parser: argparse.ArgumentParser) -> None:
    ends = DEFAULT_ENDPOINTS
    parser.add_argument(
        "--zenoh-endpoint",
        default=ends.zenoh,
        metavar="ENDPOINT",
        help=f"the launcher listens here and every service connects to it (default {ends.zenoh})",
    )
    for option, default, what in (
        ("--leptrino-port", ends.leptrino, "sim_leptrino's force frames"),
        ("--leptrino-control-port", ends.leptrino_control, "sim_leptrino's fault control"),
        ("--follower-port", ends.follower, "sim_follower's serial link"),
    ):
        parser.add_argument(
            option,
            type=_tcp_port,
            default=default,
            metavar="PORT",
            help=f"loopback TCP port of {what} (default {default})",
        )


def _tcp_port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a TCP port is 1..65535, got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a TCP port is 1..65535, got {value}")
    return value


def _fifo_priority(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 99:
        raise argparse.ArgumentTypeError(f"a SCHED_FIFO priority is 1..99, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value
