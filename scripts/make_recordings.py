#!/usr/bin/env python3
"""Regenerate the shipped recordings: the paper's three scenarios played by the sim pipeline.

For each scenario in config/scenarios/ this runs

    lfr sim --scenario config/scenarios/<name>.yaml --record <tmp> --force-decimation 12 \
            --start-delay <S>

(the whole simulated pipeline natively on loopback, the recorder writing every key), retries a
run whose devices were not all streaming by scenario time 0 (``lfr sim`` exits 1 then), checks
the file with ``lfr recordings check`` and moves it to recordings/<name>.mcap. The force sensor
is decimated 12:1 by the boxcar mean (1.2 kHz -> 100 Hz) to keep each file under 2 MB; every
other key runs at its sim rate.

Usage: scripts/make_recordings.py [--out DIR] [--start-delay S] [--attempts N] [NAME ...]
Needs: the lfr venv (run it with .venv/bin/python), nothing else on tcp/127.0.0.1:7447 and the
simulators' ports 5760/5761/5770 (no other ``lfr sim`` running).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("scenario1_foot_slip", "scenario2_legs_closed", "scenario3_obstacle")
FORCE_DECIMATION = 12  # 1200 Hz / 12 = 100 Hz
MAX_BYTES = 2 * 1024 * 1024


class RecordingFailed(Exception):
    """No complete recording after every attempt."""


def lfr(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )


def record_once(name: str, directory: Path, start_delay_s: float) -> Path | None:
    """One ``lfr sim`` run; the recorded file, or None when the run did not play it whole."""
    done = lfr(
        "sim",
        "--scenario",
        str(REPO / "config" / "scenarios" / f"{name}.yaml"),
        "--record",
        str(directory),
        "--force-decimation",
        str(FORCE_DECIMATION),
        "--start-delay",
        str(start_delay_s),
    )
    files = sorted(directory.glob(f"{name}_*.mcap"))
    if done.returncode != 0 or len(files) != 1:
        notes = [line for line in done.stderr.splitlines() if line.startswith("lfr sim")]
        print(f"  {name}: run exited {done.returncode}, {len(files)} files; {notes}")
        for path in files:
            path.unlink()
        return None
    print("  " + "\n  ".join(done.stdout.strip().splitlines()[-2:]))
    return files[0]


def record(name: str, out_dir: Path, start_delay_s: float, attempts: int) -> Path:
    for attempt in range(1, attempts + 1):
        print(f"{name}: attempt {attempt}, start delay {start_delay_s:g} s", flush=True)
        with tempfile.TemporaryDirectory(prefix="lfr-rec-") as tmp:
            path = record_once(name, Path(tmp), start_delay_s)
            if path is not None:
                target = out_dir / f"{name}.mcap"
                shutil.move(path, target)
                return target
        start_delay_s *= 1.5  # a loaded machine brings the services up late
    raise RecordingFailed(f"{name}: no complete recording in {attempts} attempts")


def verify(path: Path) -> None:
    checked = lfr("recordings", "check", str(path))
    if checked.returncode != 0:
        raise RecordingFailed(f"{path}: lfr recordings check exited {checked.returncode}")
    size = path.stat().st_size
    if size >= MAX_BYTES:
        raise RecordingFailed(f"{path}: {size} B, over the {MAX_BYTES} B budget")
    print(f"{path.relative_to(REPO) if path.is_relative_to(REPO) else path}: {size} B, complete")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(SCENARIOS), metavar="NAME")
    parser.add_argument("--out", type=Path, default=REPO / "recordings")
    parser.add_argument("--start-delay", type=float, default=8.0, metavar="S")
    parser.add_argument("--attempts", type=int, default=3)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        for name in args.names:
            verify(record(name, args.out, args.start_delay, args.attempts))
    except RecordingFailed as exc:
        print(f"make_recordings: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
