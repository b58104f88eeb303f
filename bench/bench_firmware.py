"""Follower firmware budgets, measured on the ELF that would be flashed, under simavr.

* flash and static RAM from ``avr-size`` (RAM budget: half of the ATmega2560's 8 KB);
* the worst main-loop pass in cycles, with all four VL53L0X ranging (continuous, every
  sensor with a target in range) and commands at 50 Hz: measured from outside, as the
  cycle count between successive ``wdr`` instructions (the firmware kicks its hardware
  watchdog once per pass; the harness spots the opcode before executing it);
* the UART bytes per second each way against 115200 bd 8N1 (11 520 B/s);
* simulated time against the wall clock, paced (1:1) and unpaced.

Run: .venv/bin/python -m bench.bench_firmware [--seconds 10]  (builds with make first)
"""

from __future__ import annotations

import argparse
import re
import subprocess
import time
from pathlib import Path

from services.gateway import protocol as pr
from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_process import Harness

REPO = Path(__file__).resolve().parents[1]
ELF = REPO / "firmware/build/lfr-follower.elf"
HARNESS = REPO / "firmware/sim/build/lfr-simavr"
FREQ = 16_000_000
RAM_BYTES = 8192
LINE_BYTES_S = 115_200 / 10


def build() -> None:
    for target in ("firmware", "firmware-sim"):
        subprocess.run(["make", "-s", target], cwd=REPO, check=True, capture_output=True)


def sizes() -> tuple[int, int]:
    """(flash, static RAM) bytes: text + data, data + bss."""
    out = subprocess.run(
        ["avr-size", "--format=berkeley", str(ELF)], check=True, capture_output=True, text=True
    ).stdout
    text, data, bss = (int(x) for x in re.findall(r"^\s*(\d+)\s+(\d+)\s+(\d+)", out, re.M)[0])
    return text + data, data + bss


def run(seconds: float, speed: float, commands: bool) -> dict[str, float]:
    h = Harness(ELF, HARNESS, speed=speed, report_us=1000)
    h.send(link.ranges([(400, 0), (900, 0), (1300, 0), (600, 0)]))  # all four in range
    h.send(link.switches(True, False))
    statuses: list[link.Status] = []
    dec = pr.Decoder()
    booted_at: int | None = None
    seq, next_cmd, t0 = 0, 0.0, time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            for rec in h.poll(0.005):
                if isinstance(rec, link.Status):
                    statuses.append(rec)
                elif isinstance(rec, link.UartOut):
                    for d in dec.feed(rec.data):
                        if isinstance(d.frame, pr.TelemetryFrame) and booted_at is None:
                            booted_at = rec.cycle  # setup done: loop passes from here on
            now = time.monotonic() - t0
            if commands and now >= next_cmd:
                h.send(link.uart(pr.encode(pr.MotionFrame(200.0, 150.0, 5.0, 3.0), seq)))
                seq, next_cmd = (seq + 1) % 65536, next_cmd + 0.02
        wall = time.monotonic() - t0
    finally:
        h.close()
    assert booted_at is not None, "the firmware never sent TELEMETRY"
    loop = [s for s in statuses if s.cycle > booted_at + FREQ // 100]
    first, last = loop[0], loop[-1]
    sim_s = (last.cycle - first.cycle) / FREQ
    passes = last.wdr_count - first.wdr_count
    return {
        "speed": statuses[-1].cycle / FREQ / wall,
        "worst_pass_cycles": max(s.wdr_max_gap_cycles for s in loop[1:]),
        "mean_pass_cycles": (last.cycle - first.cycle) / max(1, passes),
        "tx_bytes_s": (last.tx_total - first.tx_total) / sim_s,
        "rx_bytes_s": (last.rx_fed - first.rx_fed) / sim_s,
        "sensors_ranging": sum(t.continuous for t in last.tofs),
        "sim_s": sim_s,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall seconds per run")
    args = ap.parse_args()
    build()
    flash, ram = sizes()
    paced = run(args.seconds, 1.0, commands=True)
    unpaced = run(min(5.0, args.seconds), 0.0, commands=False)
    worst, mean = paced["worst_pass_cycles"], paced["mean_pass_cycles"]
    tx, rx = paced["tx_bytes_s"], paced["rx_bytes_s"]
    print(f"flash: {flash} B of 253952 (256 KB less the 8 KB bootloader)")
    print(
        f"static RAM (data + bss): {ram} B of {RAM_BYTES} (budget {RAM_BYTES // 2}): "
        f"{'OK' if ram <= RAM_BYTES // 2 else 'OVER'}"
    )
    print(
        f"main loop, {paced['sensors_ranging']:.0f} ToF ranging, commands at 50 Hz, "
        f"{paced['sim_s']:.1f} s simulated: worst pass {worst:.0f} cycles "
        f"({worst / FREQ * 1e6:.0f} us), mean {mean:.0f} cycles ({mean / FREQ * 1e6:.0f} us)"
        " [cycles between successive wdr]"
    )
    print(
        f"UART MCU->host {tx:.0f} B/s, host->MCU {rx:.0f} B/s of {LINE_BYTES_S:.0f} B/s each"
        f" way ({tx / LINE_BYTES_S:.0%}, {rx / LINE_BYTES_S:.0%})"
    )
    print(
        f"simulation speed: paced {paced['speed']:.2f} x real time, "
        f"unpaced {unpaced['speed']:.2f} x real time"
    )


if __name__ == "__main__":
    main()
