"""Soak: the whole sim pipeline at full rates for a while, memory and end-to-end counts.

Starts the processes of ``lfr sim`` (tools/sim.py: sim_leptrino, sim_follower,
leader_sensor, vision, gateway, intention, motion) natively on loopback, each as
``python -m <module>``, around a hub peer in this process on a free port, with free ports
for the simulated devices and a fresh robot id, so it runs beside a user's ``lfr sim``.
Rates are the sim profile's: 1.2 kHz force, 30 fps vision, 30 Hz ranges/obstacle/state,
5 Hz estimates, 50 Hz commands.

After ``--warmup`` seconds it samples every child's resident memory (VmRSS from
/proc/<pid>/status), then counts every message on every key for ``--duration`` seconds:
each publisher numbers its messages (header.seq, +1 per message), so the messages lost on
a key are the gaps between the first and last sequence number this subscriber saw.
At the end it samples RSS again and prints, per service, RSS at start and end and the
growth, and per key, received and lost. Exit status 1 when a target is missed (RSS growth
of 5 % or more, any message lost on a key whose QoS blocks rather than drops, more than
``--max-drop-share`` lost on a key that may drop (leader/force), a child that exited), else 0.

    python -m bench.soak                  # 60 s, the CI figure
    python -m bench.soak --duration 3600  # an hour
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import uuid
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas.topics import (
    ESTIMATE,
    FOLLOWER_STATE,
    FORCE,
    MOTION_COMMAND,
    OBSTACLE,
    RANGES,
    STEP_LENGTH,
    Topic,
    topic_by_suffix,
)
from services.common.bus import Bus, Inbox
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port
from tools.sim import Endpoints, available, pipeline, stop_all

KEYS: tuple[Topic[Any], ...] = (
    FORCE,
    STEP_LENGTH,
    RANGES,
    OBSTACLE,
    FOLLOWER_STATE,
    ESTIMATE,
    MOTION_COMMAND,
)
RSS_GROWTH_LIMIT = 0.05


def rss_kib(pid: int) -> int:
    """Resident set size of a process [KiB] (Linux /proc)."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for pid {pid}")


@dataclass
class KeyCount:
    """Sequence bookkeeping of one key: received, first and last seq, gaps."""

    received: int = 0
    first: int | None = None
    last: int | None = None
    lost: int = 0
    out_of_order: int = 0
    seqs_by_source: dict[str, int] = field(default_factory=dict)

    def add(self, source: str, seq: int) -> None:
        self.received += 1
        previous = self.seqs_by_source.get(source)
        if previous is not None:
            if seq <= previous:
                self.out_of_order += 1
                return
            self.lost += seq - previous - 1
        self.seqs_by_source[source] = seq


def child_env(endpoint: str, robot_id: str) -> dict[str, str]:
    """What every child shares: the robot id and the soak's own zenoh endpoint."""
    env = dict(os.environ)
    env.update(
        LFR_ROBOT_ID=robot_id,
        LFR_ZENOH__MODE="peer",
        LFR_ZENOH__CONNECT=f'["{endpoint}"]',
        LFR_LOG_LEVEL="WARNING",
    )
    return env


def start(
    env: dict[str, str],
    ports: dict[str, int],
    logs: Path | None = None,
    files: ExitStack | None = None,
) -> dict[str, subprocess.Popen[bytes]]:
    """Start the pipeline on the simulators' ``ports`` (as ``lfr sim`` builds it); with
    ``logs``, each child's stderr goes to ``logs/<name>.log`` (``files`` owns the files)."""
    endpoints = Endpoints(
        leptrino=ports["leptrino"], leptrino_control=ports["control"], follower=ports["follower"]
    )
    children = {}
    for proc in available(pipeline(endpoints)):
        stderr = None
        if logs is not None and files is not None:
            stderr = files.enter_context((logs / f"{proc.name}.log").open("wb"))
        children[proc.name] = subprocess.Popen(
            [sys.executable, "-m", proc.module], env=env | dict(proc.env), stderr=stderr
        )
        time.sleep(0.3)  # device servers bind before their drivers dial
    return children


def count(
    inboxes: dict[str, Inbox[Any]],
    counts: dict[str, KeyCount],
    seconds: float,
    children: dict[str, subprocess.Popen[bytes]],
    bus: Bus,
) -> str | None:
    """Count until ``seconds`` pass; the name of a child that exited, if any did."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.wait(0.05)
        for key, inbox in inboxes.items():
            for r in inbox.poll():
                counts[key].add(r.msg.header.source, r.msg.header.seq)
        dead = next((n for n, c in children.items() if c.poll() is not None), None)
        if dead:
            return dead
    return None


def report(
    rss0: dict[str, int],
    rss1: dict[str, int],
    counts: dict[str, KeyCount],
    dropped: int,
    seconds: float,
    max_drop_share: float,
) -> bool:
    ok = True
    print(f"{'service':<14}{'RSS start':>12}{'RSS end':>12}{'growth':>9}")
    for name in rss0:
        growth = (rss1[name] - rss0[name]) / rss0[name]
        ok &= growth < RSS_GROWTH_LIMIT
        print(f"{name:<14}{rss0[name]:>9} KiB{rss1[name]:>9} KiB{growth:>8.2%}")
    print(f"\n{'key':<22}{'QoS':>6}{'received':>10}{'rate Hz':>9}{'lost':>7}{'reordered':>11}")
    for key, c in counts.items():
        # A key that may drop (its QoS says DROP) may lose a small share; the others nothing.
        block = topic_by_suffix(key).qos.block
        allowed = 0 if block else max_drop_share * (c.received + c.lost)
        ok &= c.lost <= allowed and c.out_of_order == 0 and c.received > 0
        print(
            f"{key:<22}{'BLOCK' if block else 'DROP':>6}{c.received:>10}"
            f"{c.received / seconds:>9.1f}{c.lost:>7}{c.out_of_order:>11}"
        )
    print(f"\nsubscriber inbox overflows: {dropped}")
    return ok and dropped == 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="counted time [s]")
    parser.add_argument("--warmup", type=float, default=10.0, help="before counting [s]")
    parser.add_argument(
        "--max-drop-share",
        type=float,
        default=0.001,
        help="loss allowed on keys whose QoS drops [fraction]",
    )
    args = parser.parse_args(argv)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    robot_id = "soak" + uuid.uuid4().hex[:6]
    ports = {"leptrino": free_tcp_port(), "control": free_tcp_port(), "follower": free_tcp_port()}
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), robot_id, "soak")
    children = start(child_env(endpoint, robot_id), ports)
    try:
        inboxes = {t.suffix: hub.subscribe(t, capacity=1_000_000) for t in KEYS}
        dead = count(inboxes, {k: KeyCount() for k in inboxes}, args.warmup, children, hub)
        if dead:
            print(f"soak: {dead} exited during warm-up", file=sys.stderr)
            return 1
        rss0 = {n: rss_kib(c.pid) for n, c in children.items()}
        counts = {k: KeyCount() for k in inboxes}
        start_s = time.monotonic()
        dead = count(inboxes, counts, args.duration, children, hub)
        rss1 = {n: rss_kib(c.pid) for n, c in children.items() if c.poll() is None}
        if dead:
            print(f"soak: {dead} exited", file=sys.stderr)
            return 1
        dropped = sum(i.dropped for i in inboxes.values())
        ok = report(rss0, rss1, counts, dropped, time.monotonic() - start_s, args.max_drop_share)
    finally:
        stop_all(list(children.values()))
        hub.close()
    print(
        "soak: PASS"
        if ok
        else "soak: FAIL (targets: RSS growth < 5 %, nothing lost on BLOCK "
        f"keys, at most {args.max_drop_share:.2%} on DROP keys)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
