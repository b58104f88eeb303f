"""Design rates under compose: each key as the host sees it through the router; CPU per container.

Brings up ``--profile sim`` of compose.yaml under its own project name and router port (so it
runs beside a user's stack), waits ``--warmup`` seconds, then for ``--seconds`` subscribes to
``lfr/<robot>/**`` as a Zenoh client of the router's published port and reads every header.
Per key it prints:

* ``recv Hz``: messages received per second of the window;
* ``made Hz``: the rate the publisher made them at, from its own header stamps and sequence
  numbers ((last seq − first seq) / (last stamp − first stamp)): below the design rate the
  producer is slow; ``recv`` below ``made`` means messages were lost on the way;
* ``lost``: gaps in the sequence numbers (messages published and never received);
* ``gap p50/p99``: spacing of successive header stamps [ms].

CPU per container is read from its cgroup (cpuacct.usage on cgroup v1, cpu.stat on v2) at
the start and the end of the window, as a share of one core. Exit status 1 when a key misses
its design rate by more than ``--tolerance`` (made or received), else 0.

    python -m bench.bench_compose_rates [--seconds 20] [--warmup 15] [--scenario sim_circle]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time
import uuid
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.common.bus import Bus
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port

REPO = Path(__file__).resolve().parents[1]
COMPOSE = REPO / "scripts" / "compose.sh"
ROBOT = "r1"
# The sim profile's design rates [Hz] (docs/benchmarks.md, config/*.yaml).
DESIGN_HZ = {
    "leader/force": 1200.0,
    "leader/step_length": 30.0,
    "follower/ranges": 30.0,
    "follower/obstacle": 30.0,
    "follower/state": 30.0,
    "intention/estimate": 5.0,
    "motion/command": 50.0,
    "sim/truth": 100.0,
}


@dataclass
class KeyStats:
    """Header stamps and sequence numbers of one key, per source, in arrival order."""

    received: int = 0
    stamps_by_source: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    seqs_by_source: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))

    def add(self, header: dict[str, object]) -> None:
        self.received += 1
        source = str(header["source"])
        self.stamps_by_source[source].append(int(str(header["stamp_ns"])))
        self.seqs_by_source[source].append(int(str(header["seq"])))

    def _main(self) -> tuple[list[int], list[int]]:
        source = max(self.seqs_by_source, key=lambda s: len(self.seqs_by_source[s]))
        return self.stamps_by_source[source], self.seqs_by_source[source]

    def made_hz(self) -> float:
        stamps, seqs = self._main()
        span_s = (stamps[-1] - stamps[0]) / 1e9
        return (seqs[-1] - seqs[0]) / span_s if span_s > 0 else float("nan")

    def lost(self) -> int:
        _, seqs = self._main()
        return sum(max(0, b - a - 1) for a, b in itertools.pairwise(seqs))

    def gap_ms(self, q: float) -> float:
        stamps, _ = self._main()
        gaps = np.diff(np.sort(np.asarray(stamps, dtype=np.int64))) / 1e6
        return float(np.percentile(gaps, q)) if gaps.size else float("nan")


def compose(project: str, env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(COMPOSE), "-p", project, "--profile", "sim", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


LABELS = '{{.Id}} {{index .Config.Labels "com.docker.compose.service"}}'


def container_ids(project: str, env: dict[str, str]) -> dict[str, str]:
    """Service name -> full container id of every running container of the project."""
    out = {}
    for cid in compose(project, env, "ps", "-q").stdout.split():
        inspect = ["docker", "inspect", "-f", LABELS, cid]
        full, name = subprocess.run(
            inspect, capture_output=True, text=True, check=True
        ).stdout.split()
        out[name] = full
    return out


def cpu_ns(container_id: str) -> int | None:
    """Cumulative CPU time of a container [ns], from its cgroup; None if not found."""
    v1 = Path(f"/sys/fs/cgroup/cpuacct/docker/{container_id}/cpuacct.usage")
    if v1.exists():
        return int(v1.read_text())
    v2 = Path(f"/sys/fs/cgroup/system.slice/docker-{container_id}.scope/cpu.stat")
    if v2.exists():
        for line in v2.read_text().splitlines():
            if line.startswith("usage_usec"):
                return int(line.split()[1]) * 1000
    return None


def observe(port: int, seconds: float) -> dict[str, KeyStats]:
    """Every header on ``lfr/<robot>/**`` for ``seconds``, per key suffix."""
    settings = ZenohSettings(mode="client", connect=(f"tcp/127.0.0.1:{port}",))
    bus = Bus.open(settings, ROBOT, "bench-compose-rates")
    stats: dict[str, KeyStats] = defaultdict(KeyStats)
    try:
        inbox = bus.subscribe_raw(f"lfr/{ROBOT}/**", capacity=1_000_000)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            bus.wait(0.05)
            for sample in inbox.poll():
                suffix = sample.key.removeprefix(f"lfr/{ROBOT}/")
                try:
                    stats[suffix].add(json.loads(sample.payload)["header"])
                except (ValueError, KeyError, TypeError):
                    continue
    finally:
        bus.close()
    return stats


def report(stats: dict[str, KeyStats], seconds: float, tolerance: float) -> bool:
    ok = True
    print(
        f"{'key':<22}{'design':>8}{'recv Hz':>9}{'made Hz':>9}{'lost':>6}"
        f"{'gap p50':>9}{'gap p99':>9}  [ms]"
    )
    for key in sorted(stats):
        s = stats[key]
        design = DESIGN_HZ.get(key)
        recv_hz, made_hz = s.received / seconds, s.made_hz()
        if design is not None:
            ok &= min(recv_hz, made_hz) >= design * (1 - tolerance)
        print(
            f"{key:<22}{design if design else '-':>8}{recv_hz:>9.1f}{made_hz:>9.1f}{s.lost():>6}"
            f"{s.gap_ms(50):>9.1f}{s.gap_ms(99):>9.1f}"
        )
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="counted window [s]")
    parser.add_argument("--warmup", type=float, default=15.0, help="after up, before counting [s]")
    parser.add_argument("--scenario", default="sim_circle", help="config/scenarios/<name>.yaml")
    parser.add_argument("--tolerance", type=float, default=0.05, help="allowed rate shortfall")
    args = parser.parse_args(argv)
    if "LFR_IMAGE" not in os.environ:  # a given image (e.g. an older build) is used as is
        subprocess.run([str(REPO / "scripts" / "build-image.sh")], check=True)
    port, project = free_tcp_port(), "lfrrates" + uuid.uuid4().hex[:6]
    env = dict(os.environ, LFR_ROUTER_PORT=str(port), LFR_SIM_SCENARIO=args.scenario)
    up = compose(project, env, "up", "-d")
    if up.returncode != 0:
        print(up.stderr, file=sys.stderr)
        return 2
    try:
        time.sleep(args.warmup)
        ids = container_ids(project, env)
        cpu0, t0 = {n: cpu_ns(c) for n, c in ids.items()}, time.monotonic_ns()
        stats = observe(port, args.seconds)
        cpu1, t1 = {n: cpu_ns(c) for n, c in ids.items()}, time.monotonic_ns()
    finally:
        compose(project, env, "down", "-v", "--remove-orphans")
    ok = report(stats, args.seconds, args.tolerance)
    print(f"\n{'container':<16}{'CPU % of a core':>16}")
    for name in sorted(ids):
        a, b = cpu0[name], cpu1[name]
        share = "n/a" if a is None or b is None else f"{100 * (b - a) / (t1 - t0):.1f}"
        print(f"{name:<16}{share:>16}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
