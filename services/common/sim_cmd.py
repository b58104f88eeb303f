"""``lfr sim``: the whole simulated pipeline as native processes on loopback, no Docker.

The launcher holds a Zenoh peer listening on ``tcp/127.0.0.1:7447`` (the embedded default
every service connects to), starts each service of the pipeline as ``python -m
services.<module>``, shows the live estimate view, and stops everything on Ctrl-C or after
``--duration`` seconds. Services read their defaults from config/ (``--config-dir``).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import time
from dataclasses import dataclass

from schemas.topics import ESTIMATE, SIM_TRUTH
from services.common.bus import Bus, BusError
from services.common.clock import now_ns
from services.common.settings import ZenohSettings
from services.common.watch import HEADER, format_estimate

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


def _show(
    bus: Bus,
    duration_s: float | None,
    processes: list[Process],
    children: list[subprocess.Popen[bytes]],
) -> int:
    estimates = bus.subscribe(ESTIMATE)
    truth = bus.subscribe(SIM_TRUTH, capacity=4)
    print(HEADER, flush=True)
    end = None if duration_s is None else time.monotonic() + duration_s
    shown = 0
    while end is None or time.monotonic() < end:
        bus.wait(0.5)
        for received in estimates.poll():
            print(format_estimate(received.msg, now_ns()), flush=True)
            shown += 1
        truth.poll()
        for proc, child in zip(processes, children, strict=True):
            if child.poll() is not None:
                print(f"lfr sim: {proc.name} exited with {child.returncode}", file=sys.stderr)
                return 1
    last = truth.last
    if last is not None:
        t = last.msg
        print(f"follower at x={t.x_m:.2f} m y={t.y_m:.2f} m, collisions {t.collisions}")
    print(f"{shown} estimates received", flush=True)
    return 0 if shown else 1


def run(args: argparse.Namespace) -> int:
    processes = available(SIM_PIPELINE)
    if not processes:
        print("lfr sim: no pipeline services are installed", file=sys.stderr)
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
        return _show(hub, args.duration, processes, children)
    except KeyboardInterrupt:
        return 0
    finally:
        stop_all(children)
        hub.close()


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser("sim", help="run the simulated pipeline natively on loopback")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--config-dir", default="config", help="directory of service configs")
    parser.add_argument("--robot", default="r1", help="robot id")
    parser.set_defaults(func=run)
