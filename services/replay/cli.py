"""``lfr replay FILE.mcap [--rate R|max] [--loop] [--start S] [--duration D] [--keys PATTERN...]
[--robot ID] [--config FILE]``: republish a recording, with a progress bar on stderr.

Settings come from config/replay.yaml (bus connection) with the command line on top. Exit codes:
0 when the replay ends or is interrupted (Ctrl-C), 2 on a bad file or bad arguments (message on
stderr), 3 when the Zenoh session will not open.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from services.common.bus import Bus, BusError
from services.common.settings import ConfigError, load_settings
from services.replay.service import NAME, Progress, ReplaySettings, play, selection_of
from services.replay.source import SourceError, window

EXIT_OK, EXIT_BAD_INPUT, EXIT_BUS = 0, 2, 3
BAR_WIDTH = 30


def progress_bar(progress: Progress, width: int = BAR_WIDTH) -> str:
    """``[#####-----]  50.0%  12.3/24.6 s  1234 msgs`` for the recording time covered."""
    fraction = 1.0 if progress.period_ns <= 0 else min(1.0, progress.offset_ns / progress.period_ns)
    filled = round(fraction * width)
    loop = f"  loop {progress.iteration + 1}" if progress.iteration else ""
    return (
        f"[{'#' * filled}{'-' * (width - filled)}] {fraction * 100:5.1f}%  "
        f"{progress.offset_ns / 1e9:.1f}/{progress.period_ns / 1e9:.1f} s  "
        f"{progress.sent} msgs{loop}"
    )


def _rate(text: str) -> float | None:
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"rate must be a number or 'max': {text!r}") from error
    if not value > 0:
        raise argparse.ArgumentTypeError(f"rate must be > 0: {text!r}")
    return value


def settings_from_args(args: argparse.Namespace) -> ReplaySettings:
    """The replay settings: config file and environment, then the command line on top."""
    base = load_settings(ReplaySettings, NAME, args.config)
    overrides: dict[str, Any] = {"file": Path(args.file), "rate": args.rate, "loop": args.loop,
                                 "start_s": args.start, "duration_s": args.duration}
    if args.keys:
        overrides["keys"] = tuple(args.keys)
    if args.robot is not None:
        overrides["target_robot_id"] = args.robot
    if args.keep_stamps:
        overrides["restamp"] = False
    return ReplaySettings(**{**base.model_dump(), **overrides})


def _validated(args: argparse.Namespace) -> ReplaySettings:
    """Settings whose file exists and is an indexed recording; raises _BadInput otherwise."""
    try:
        settings = settings_from_args(args)
        selection = selection_of(settings)
        with Path(args.file).open("rb") as stream:
            window(stream, selection)
    except (ConfigError, ValidationError, SourceError) as error:
        raise _BadInput(str(error)) from error
    except OSError as error:
        raise _BadInput(f"{args.file}: {error.strerror or error}") from error
    return settings


class _BadInput(Exception):
    """Something the user has to fix; the message says what."""


def _on_progress(progress: Progress) -> None:
    print(f"\r{progress_bar(progress)}", end="", file=sys.stderr, flush=True)


def _replay(args: argparse.Namespace) -> int:
    try:
        settings = _validated(args)
    except _BadInput as error:
        print(f"lfr replay: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        bus = Bus.open(settings.zenoh, settings.robot_id, source=NAME)
    except BusError as error:
        print(f"lfr replay: {error}", file=sys.stderr)
        return EXIT_BUS
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda _s, _f: stop.set())
    try:
        sent = play(settings, bus, stop, progress=_on_progress)
    finally:
        signal.signal(signal.SIGINT, previous)
        bus.close()
    print(f"\nreplayed {sent} messages{' (interrupted)' if stop.is_set() else ''}",
          file=sys.stderr)
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``replay`` to the ``lfr`` command line."""
    parser = subparsers.add_parser("replay", help="republish an MCAP recording on its keys")
    parser.add_argument("file", metavar="FILE.mcap", help="an indexed MCAP recording")
    parser.add_argument("--rate", type=_rate, default=1.0,
                        help="× real time (default 1), or 'max' for as fast as possible")
    parser.add_argument("--loop", action="store_true", help="start over at the end")
    parser.add_argument("--start", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the recording")
    parser.add_argument("--duration", type=float, default=None, metavar="D",
                        help="replay at most D seconds of recording time")
    parser.add_argument("--keys", nargs="+", metavar="PATTERN",
                        help="only keys matching these patterns (* one chunk, ** any)")
    parser.add_argument("--robot", metavar="ID", help="publish under lfr/<ID>/ instead")
    parser.add_argument("--keep-stamps", action="store_true",
                        help="publish the recorded stamps (default: moved to the replay time)")
    parser.add_argument("--config", help="settings YAML (default: $LFR_CONFIG_DIR/replay.yaml)")
    parser.set_defaults(func=_replay)
