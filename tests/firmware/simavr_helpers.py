"""Shared by the simavr tests: build the harness (and the firmware), run a harness, pump it."""

from __future__ import annotations

import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from services.sim_follower import simavr_link as link
from services.sim_follower.simavr_process import Harness

REPO = Path(__file__).resolve().parents[2]
HARNESS = REPO / "firmware/sim/build/lfr-simavr"
PROBE = REPO / "firmware/sim/build/probe.elf"
ELF = REPO / "firmware/build/lfr-follower.elf"
FREQ = 16_000_000


def _make(target: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "-s", target], cwd=REPO, capture_output=True, text=True, timeout=600
    )


def build_harness() -> None:
    """`make firmware-sim`; skip (with the reason) only when the toolchain cannot be had."""
    r = _make("firmware-sim")
    if r.returncode != 0:
        if shutil.which("apt-get") is None or "install" in (r.stdout + r.stderr).lower():
            pytest.skip(f"simavr toolchain unavailable: {r.stderr.strip()[-300:]}")
        pytest.fail(f"make firmware-sim failed:\n{r.stdout}\n{r.stderr}")


def build_firmware() -> Path:
    r = _make("firmware")
    if r.returncode != 0:
        if "No rule to make target" in r.stderr:
            pytest.skip("no `make firmware` target yet")
        if shutil.which("avr-gcc") is None:
            pytest.skip(f"AVR toolchain unavailable: {r.stderr.strip()[-300:]}")
        pytest.fail(f"make firmware failed:\n{r.stdout}\n{r.stderr}")
    return ELF


@dataclass
class Pump:
    """Collects what a harness reports."""

    h: Harness
    uart: bytearray = field(default_factory=bytearray)
    uart_cycles: list[tuple[int, int]] = field(default_factory=list)  # (cycle, offset)
    statuses: list[link.Status] = field(default_factory=list)
    events: list[link.Event] = field(default_factory=list)

    def once(self, timeout_s: float = 0.05) -> None:
        for rec in self.h.poll(timeout_s):
            if isinstance(rec, link.UartOut):
                self.uart_cycles.append((rec.cycle, len(self.uart)))
                self.uart += rec.data
            elif isinstance(rec, link.Status):
                self.statuses.append(rec)
            elif isinstance(rec, link.Event):
                self.events.append(rec)

    def run_for(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.once()

    def until(self, cond, timeout_s: float = 20.0) -> None:
        end = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > end:
                raise AssertionError("timed out")
            self.once()

    @property
    def last(self) -> link.Status:
        return self.statuses[-1]

    def sim_s(self) -> float:
        return self.last.cycle / FREQ if self.statuses else 0.0
