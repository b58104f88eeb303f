"""The simavr harness as a child process: spawn, send records, collect what it reports.

Thin shell around firmware/sim/build/lfr-simavr; the protocol itself is
services/sim_follower/simavr_link.py. A reader thread drains the harness's stdout into a
queue (so a slow consumer never stalls the simulated MCU on a full pipe); stderr goes to our
log. Closing stdin ends the harness (it treats EOF as quit).
"""

from __future__ import annotations

import logging
import queue
import subprocess
import threading
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from services.sim_follower import simavr_link as link

log = logging.getLogger("lfr.sim_follower.simavr")

REPO = Path(__file__).resolve().parents[2]
# Where `make firmware-sim` / `make firmware` put them, then where the image installs them.
HARNESS_CANDIDATES = (REPO / "firmware/sim/build/lfr-simavr", Path("/usr/local/bin/lfr-simavr"))
ELF_CANDIDATES = (
    REPO / "firmware/build/lfr-follower.elf",
    Path("/usr/local/share/lfr/lfr-follower.elf"),
)


class SimavrSettings(BaseModel):
    """Where the simavr harness and the firmware ELF are, and how the harness reports."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    harness: str | None = Field(
        default=None,
        description="lfr-simavr binary; None: firmware/sim/build/, then /usr/local/bin",
    )
    elf: str | None = Field(
        default=None,
        description="Firmware ELF; None: firmware/build/lfr-follower.elf, /usr/local/share/lfr",
    )
    report_us: int = Field(
        default=2000, ge=100, le=100_000, description="Driver report period [simulated us]"
    )
    speed: float = Field(
        default=1.0, ge=0, description="Simulated seconds per wall second (0: unpaced)"
    )
    boot_hold_ms: int = Field(
        default=200,
        ge=0,
        le=5000,
        description="MCU held in reset after a connection (the bootloader's time) [ms]",
    )


class HarnessError(RuntimeError):
    """The harness is missing, or died."""


def find(path: str | None, candidates: tuple[Path, ...], what: str) -> Path:
    """An explicit path, or the first candidate that exists."""
    options = (Path(path),) if path else candidates
    for p in options:
        if p.is_file():
            return p
    hint = "make firmware-sim" if "harness" in what else "make firmware"
    raise HarnessError(f"no {what} at {', '.join(map(str, options))} (build it: {hint})")


class Harness:
    """One running lfr-simavr with one ELF."""

    def __init__(
        self,
        elf: Path,
        harness: Path,
        speed: float = 1.0,
        report_us: int = 2000,
        extra_args: tuple[str, ...] = (),
    ) -> None:
        args = [str(harness), "--speed", str(speed), "--report-us", str(report_us)]
        self.proc = subprocess.Popen(
            [*args, *extra_args, str(elf)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            bufsize=0,
        )
        self.decoder = link.RecordDecoder()
        self.records: queue.Queue[link.Record | None] = queue.Queue()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, name="simavr-out", daemon=True)
        self._errs = threading.Thread(target=self._stderr, name="simavr-err", daemon=True)
        self._reader.start()
        self._errs.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        while True:
            data = self.proc.stdout.read(65536)
            if not data:
                break
            for rec in self.decoder.feed(data):
                self.records.put(rec)
        self.records.put(None)  # end of stream

    def _stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            text = line.decode("utf-8", "replace").rstrip()
            # simavr reports the ELF it loaded on stderr too: only its complaints are warnings.
            bad = any(w in text.lower() for w in ("error", "crash", "overrun", "unknown"))
            log.log(logging.WARNING if bad else logging.INFO, "simavr: %s", text)

    def send(self, data: bytes) -> None:
        """Write records; a dead harness raises HarnessError."""
        if not data:
            return
        assert self.proc.stdin is not None
        with self._lock:
            try:
                self.proc.stdin.write(data)
            except (BrokenPipeError, ValueError) as exc:
                raise HarnessError(f"harness gone (exit {self.proc.poll()})") from exc

    def poll(self, timeout_s: float = 0.0) -> list[link.Record]:
        """Every record reported so far (waiting up to ``timeout_s`` for the first)."""
        out: list[link.Record] = []
        try:
            rec = (
                self.records.get(timeout=timeout_s) if timeout_s > 0 else self.records.get_nowait()
            )
            while True:
                if rec is None:
                    self.records.put(None)  # stay at end of stream for the next caller
                    if not out:
                        raise HarnessError(f"harness exited ({self.proc.poll()})")
                    return out
                out.append(rec)
                rec = self.records.get_nowait()
        except queue.Empty:
            return out

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self, timeout_s: float = 2.0) -> None:
        if self.proc.poll() is None:
            try:
                self.send(link.quit_())
                assert self.proc.stdin is not None
                self.proc.stdin.close()
            except (HarnessError, OSError):
                pass
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(1.0)
        self._errs.join(1.0)
        # The process is gone, so the readers have seen EOF: close the pipes (a second close
        # is a no-op), or every harness leaves three file objects to the garbage collector.
        for pipe in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if pipe is not None:
                pipe.close()

    def __enter__(self) -> Harness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
