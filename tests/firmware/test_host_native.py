"""The follower firmware: host-native tests of its portable core, and the AVR build itself.

``make -C firmware host-test`` builds the codec, command state machine and conversions with
the host gcc and runs them against firmware/vectors.json; ``make firmware`` builds the ELF
with avr-gcc (installing the toolchain through scripts/install-firmware-deps.sh when missing)
and reports its size. Skips, with the reason, only when avr-gcc cannot be installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RAM_BYTES = 8192  # ATmega2560 SRAM
RAM_BUDGET = 4096  # data + bss: half the SRAM, the rest for the stack


def _run(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _toolchain() -> None:
    if shutil.which("avr-gcc") and shutil.which("avr-size"):
        return
    r = _run("scripts/install-firmware-deps.sh", timeout=900.0)
    if r.returncode != 0 or not shutil.which("avr-gcc"):
        pytest.skip(f"avr-gcc not installable here: {(r.stdout + r.stderr)[-400:]}")


def test_host_native_suite_passes() -> None:
    if not shutil.which("gcc"):
        pytest.skip("no host gcc")
    r = _run("make", "-C", "firmware", "host-test")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    m = re.search(r"host-native tests: (\d+) checks, (\d+) failures", r.stdout)
    assert m, r.stdout[-2000:]
    assert int(m.group(2)) == 0
    assert int(m.group(1)) > 10_000  # the exhaustive corruption loop ran


def test_make_firmware_builds_elf_and_hex_within_ram_budget() -> None:
    _toolchain()
    r = _run("make", "firmware")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    elf = ROOT / "firmware" / "build" / "lfr-follower.elf"
    hexfile = ROOT / "firmware" / "build" / "lfr-follower.hex"
    assert elf.stat().st_size > 0
    assert hexfile.read_text().rstrip().endswith(":00000001FF")  # Intel HEX end record
    size = _run("avr-size", "-A", str(elf))
    sections = {
        m.group(1): int(m.group(2))
        for m in re.finditer(r"^\.(\w+)\s+(\d+)\s", size.stdout, re.MULTILINE)
    }
    ram = sections.get("data", 0) + sections.get("bss", 0) + sections.get("noinit", 0)
    print(f"avr-size: text {sections.get('text')} B, data+bss+noinit {ram} B of {RAM_BYTES}")
    assert 0 < sections["text"] < 248 * 1024  # flash minus the 8 KB bootloader
    assert ram <= RAM_BUDGET
