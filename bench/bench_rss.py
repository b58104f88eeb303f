"""Resident memory of every service, each running as its own process doing its normal work.

Phase 1 runs the whole simulated pipeline (tools.sim.SIM_PIPELINE: both
simulators, leader_sensor, vision, gateway, intention, motion) plus the recorder, each as
``python -m <module>`` on loopback with a hub peer in this process, on free ports so it never
collides with a running ``lfr sim``. Phase 2 replays the recording phase 1 made (looped, under
another robot id). Each phase runs ``--seconds`` (default 10); VmRSS is sampled every 0.5 s
from /proc/PID/status and VmHWM (the kernel's peak RSS) is read at the end of the phase.

Baseline in the same run: ``kit_floor``, a process that imports the service kit
(services.common.bus, pydantic, zenoh), opens a Bus on the same hub and idles: the RSS every
service pays before its own code. Target (docs/benchmarks.md): VmHWM < 150 MB per service.

For each service the heavy top-level packages it imports (numpy, cv2, matplotlib, simpful,
mcap, zstandard, lz4, scipy, PIL) are listed from ``python -X importtime``, with the import
chain that pulls matplotlib in if one does.

    .venv/bin/python bench/bench_rss.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from schemas.topics import ESTIMATE
from services.common.bus import Bus
from services.common.settings import ZenohSettings
from services.registry import BY_NAME
from tests.helpers import free_tcp_port
from tools.sim import SIM_PIPELINE

ROOT = Path(__file__).resolve().parent.parent
TARGET_MB = 150.0
HEAVY = ("numpy", "cv2", "matplotlib", "simpful", "mcap", "zstandard", "lz4", "scipy", "PIL")
KIT_FLOOR = (
    "import sys, time\n"
    "from services.common.bus import Bus\n"
    "from services.common.settings import ZenohSettings\n"
    "bus = Bus.open(ZenohSettings(mode='peer', connect=(sys.argv[1],), listen=()), 'rss', 'x')\n"
    "time.sleep(1e6)\n"
)


@dataclass
class Child:
    name: str
    module: str
    proc: subprocess.Popen[bytes]
    log: Path
    rss_kb_max: int = 0


def status_kb(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM [kB] of ``pid`` (empty when it has exited)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return {}
    return {m[1]: int(m[2]) for m in re.finditer(r"^(VmRSS|VmHWM):\s+(\d+) kB", text, re.M)}


def start(name: str, argv: list[str], env: dict[str, str], logs: Path) -> Child:
    log = logs / f"{name}.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, *argv], env=env, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT
        )
    return Child(name, argv[-1] if argv[0] == "-m" else "(kit floor)", proc, log)


def watch(children: list[Child], seconds: float) -> dict[str, dict[str, int]]:
    """Sample VmRSS for ``seconds``; then the last VmRSS and VmHWM of each child."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.5)
        for c in children:
            c.rss_kb_max = max(c.rss_kb_max, status_kb(c.proc.pid).get("VmRSS", 0))
    return {c.name: status_kb(c.proc.pid) for c in children}


def stop(children: list[Child]) -> None:
    for c in children:
        if c.proc.poll() is None:
            c.proc.terminate()
    for c in children:
        try:
            c.proc.wait(5)
        except subprocess.TimeoutExpired:
            c.proc.kill()


def heavy_imports(module: str) -> tuple[list[str], str]:
    """Heavy top-level packages ``module`` imports, and the chain that imports matplotlib."""
    if not module.startswith("services"):
        return [], ""
    run = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", f"import {module}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    lines = [ln.split("|")[-1] for ln in run.stderr.splitlines() if ln.startswith("import time:")]
    names = [ln.strip() for ln in lines]
    found = sorted({n.split(".")[0] for n in names if n.split(".")[0] in HEAVY})
    return found, _chain(lines, "matplotlib")


def _chain(lines: list[str], package: str) -> str:
    """importtime prints a module after what it imports, indented one level deeper per
    nesting; so the importer of line i is the next line below it with less indentation."""
    for i, ln in enumerate(lines):
        if ln.strip() == package:
            chain, depth = [package], len(ln) - len(ln.lstrip())
            for later in lines[i + 1 :]:
                d = len(later) - len(later.lstrip())
                if d < depth:
                    chain.append(later.strip())
                    depth = d
            return " <- ".join(chain)
    return ""


def pipeline_env(hub: str, robot: str, logs: Path) -> tuple[dict[str, str], dict[str, str]]:
    """The shared env (as lfr sim sets it) and per-service overrides on free ports."""
    follower, leptrino, control = free_tcp_port(), free_tcp_port(), free_tcp_port()
    env = dict(
        os.environ,
        LFR_CONFIG_DIR=str(ROOT / "config"),
        LFR_ROBOT_ID=robot,
        LFR_ZENOH__MODE="peer",
        LFR_ZENOH__CONNECT=f'["{hub}"]',
    )
    per = {
        "SIM_FOLLOWER_PORT": str(follower),
        "SIM_LEPTRINO_PORT": str(leptrino),
        "SIM_LEPTRINO_CONTROL_PORT": str(control),
        "LEADER_SENSOR_PORT": f"socket://127.0.0.1:{leptrino}",
        "VISION_SOURCE": "sim:",
        "GATEWAY_PORT_URL": f"socket://127.0.0.1:{follower}",
        "RECORDER_SINK__DIRECTORY": str(logs / "recordings"),
    }
    return env, per


def phase_live(hub: str, robot: str, logs: Path, seconds: float) -> tuple[list[Child], dict]:  # type: ignore[type-arg]
    env, per = pipeline_env(hub, robot, logs)
    env |= per  # each variable names its service, so one env serves all
    children = [start("kit_floor", ["-c", KIT_FLOOR, hub], env, logs)]
    for p in SIM_PIPELINE:
        children.append(start(p.name, ["-m", BY_NAME[p.name].main_module], env, logs))
        time.sleep(0.3)  # device servers bind before their drivers dial (as lfr sim does)
    children.append(start("recorder", ["-m", BY_NAME["recorder"].main_module], env, logs))
    try:
        return children, watch(children, seconds)
    finally:
        stop(children)


def phase_replay(hub: str, logs: Path, seconds: float) -> tuple[list[Child], dict]:  # type: ignore[type-arg]
    files = sorted((logs / "recordings").rglob("*.mcap"))
    if not files:
        return [], {}
    env, _ = pipeline_env(hub, "rssreplay", logs)
    env |= {
        "REPLAY_FILE": str(files[-1]),
        "REPLAY_LOOP": "true",
        "REPLAY_TARGET_ROBOT_ID": "rssreplay",
    }
    children = [start("replay", ["-m", BY_NAME["replay"].main_module], env, logs)]
    try:
        return children, watch(children, seconds)
    finally:
        stop(children)


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0, help="run time per phase")
    args = ap.parse_args()
    logs = Path(tempfile.mkdtemp(prefix="bench_rss_"))
    hub_ep, robot = f"tcp/127.0.0.1:{free_tcp_port()}", f"rss{os.getpid()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(hub_ep,)), robot, "bench")
    estimates = hub.subscribe(ESTIMATE)
    load0 = loadavg()
    live, live_kb = phase_live(hub_ep, robot, logs, args.seconds)
    n_estimates = len(estimates.poll())
    replay, replay_kb = phase_replay(hub_ep, logs, args.seconds)
    hub.close()
    print(
        f"RSS per service after {args.seconds:.0f} s of work (load {load0} -> {loadavg()}); "
        f"target VmHWM < {TARGET_MB:.0f} MB; logs in {logs}"
    )
    print(f"pipeline alive check: {n_estimates} intention estimates reached the hub")
    print(
        f"{'service':14s} {'VmRSS MB':>9s} {'max MB':>7s} {'VmHWM MB':>9s} {'vs floor':>9s} "
        f"{'target':>7s}  heavy imports"
    )
    floor = live_kb.get("kit_floor", {}).get("VmHWM", 0) / 1024
    chains = []
    for c in live + replay:
        kb = (live_kb | replay_kb).get(c.name, {})
        alive = c.proc.returncode in (None, 0, -15)
        if not kb or not alive:
            print(f"{c.name:14s} exited early (code {c.proc.returncode}); see {c.log}")
            continue
        rss, hwm, peak = kb["VmRSS"] / 1024, kb["VmHWM"] / 1024, c.rss_kb_max / 1024
        heavy, chain = heavy_imports(c.module)
        if chain:
            chains.append(f"{c.name}: {chain}")
        ratio = f"{hwm / floor:8.2f}x" if floor else "       -"
        verdict = "ok" if hwm < TARGET_MB else "OVER"
        print(
            f"{c.name:14s} {rss:9.1f} {peak:7.1f} {hwm:9.1f} {ratio:>9s} {verdict:>7s}  "
            f"{', '.join(heavy) or '-'}"
        )
    for chain in chains:
        print(f"matplotlib import chain, {chain}")


if __name__ == "__main__":
    main()
