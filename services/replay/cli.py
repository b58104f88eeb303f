"""``lfr replay FILE.mcap [--rate R|max] [--loop] [--start S] [--duration D] [--keys PATTERN...]
[--robot ID] [--keep-stamps] [--config FILE]``: republish a recording, with a progress bar on
stderr.

Settings come from config/replay.yaml (bus connection) with the command line on top. Exit codes:
0 when the replay ends or is interrupted (Ctrl-C), 2 on a bad file or bad arguments (one line on
stderr naming the file or the option), 3 when the Zenoh session will not open.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Any

from pydantic import ValidationError
from pydantic_core import ErrorDetails
from rich.console import Console
from rich.progress import BarColumn, TaskProgressColumn, TextColumn
from rich.progress import Progress as RichProgress

from mcapkit.check import why_unreadable
from mcapkit.reader import ReaderError
from services.common.bus import Bus, BusError
from services.common.settings import ConfigError, load_settings
from services.replay.service import NAME, ReplaySettings, play, selection_of
from services.replay.source import (
    BadPatternError,
    Progress,
    Selection,
    SourceError,
    StartPastEndError,
    recorded_keys,
    window,
)

EXIT_OK, EXIT_BAD_INPUT, EXIT_BUS = 0, 2, 3
BAR_WIDTH = 30
# Settings field -> (its option, what the option takes), for one-line errors.
OPTIONS: dict[str, tuple[str, str]] = {
    "file": ("FILE", "an MCAP recording"),
    "rate": ("--rate", "a number > 0, or max"),
    "start_s": ("--start", "seconds into the recording, >= 0"),
    "duration_s": ("--duration", "seconds of recording, > 0"),
    "keys": ("--keys", "key patterns"),
    "target_robot_id": ("--robot", "a robot id: lowercase letters, digits and _"),
}


def progress_text(progress: Progress) -> str:
    """``12.3/24.6 s  1234 msgs`` (and ``loop N`` from the second pass): beside the bar."""
    loop = f"  loop {progress.iteration + 1}" if progress.iteration else ""
    return (
        f"{progress.offset_ns / 1e9:.1f}/{progress.period_ns / 1e9:.1f} s  "
        f"{progress.sent} msgs{loop}"
    )


class ProgressView:
    """The replay's progress bar (rich): redrawn in place on a terminal; on anything else (a
    pipe, a log file) rich draws it once, at the end, instead of a stream of redraws."""

    def __init__(self, console: Console) -> None:
        self._bar = RichProgress(
            BarColumn(bar_width=BAR_WIDTH),
            TaskProgressColumn(),
            TextColumn("{task.description}"),
            console=console,
        )
        self._task = self._bar.add_task("", total=1)

    def __enter__(self) -> ProgressView:
        self._bar.start()
        return self

    def __exit__(
        self,
        _type: type[BaseException] | None,
        _error: BaseException | None,
        _trace: TracebackType | None,
    ) -> None:
        self._bar.stop()

    def update(self, progress: Progress) -> None:
        period_ns = max(progress.period_ns, 1)
        self._bar.update(
            self._task,
            total=period_ns,
            completed=min(progress.offset_ns, period_ns),
            description=progress_text(progress),
        )

    def refresh(self) -> None:
        self._bar.refresh()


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
    overrides: dict[str, Any] = {
        "file": Path(args.file),
        "rate": args.rate,
        "loop": args.loop,
        "start_s": args.start,
        "duration_s": args.duration,
    }
    if args.keys:
        overrides["keys"] = tuple(args.keys)
    if args.robot is not None:
        overrides["target_robot_id"] = args.robot
    if args.keep_stamps:
        overrides["restamp"] = False
    return ReplaySettings(**{**base.model_dump(), **overrides})


def _shown(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return " ".join(str(v) for v in value)
    return str(value)


def option_error(error: ErrorDetails) -> str:
    """One pydantic error as ``--option VALUE: not allowed, <what it takes>``."""
    field = str(error["loc"][0]) if error["loc"] else ""
    option, allowed = OPTIONS.get(field, (field, error["msg"].lower()))
    return f"{option} {_shown(error['input'])}: not allowed, {allowed}"


def _check_selection(args: argparse.Namespace, selection: Selection) -> None:
    """Raises _BadInput when the window or the keys select nothing of the file."""
    with Path(args.file).open("rb") as stream:
        try:
            window(stream, selection)
        except StartPastEndError as error:
            raise _BadInput(
                f"--start {args.start:g}: past the end of the recording ({error.length_s:.1f} s)"
            ) from error
        keys = recorded_keys(stream)
    if selection.patterns and not any(selection.wants(key) for key in keys):
        raise _BadInput(
            f"--keys {' '.join(args.keys)}: no recorded key matches; the file has "
            + ", ".join(keys)
        )


def _validated(args: argparse.Namespace) -> ReplaySettings:
    """Settings whose file exists and is an indexed recording; raises _BadInput otherwise."""
    try:
        settings = settings_from_args(args)
        selection = selection_of(settings)
        _check_selection(args, selection)
    except ValidationError as error:
        raise _BadInput(option_error(error.errors()[0])) from error
    except BadPatternError as error:
        raise _BadInput(f"--keys {' '.join(args.keys or ())}: {error}") from error
    except (ConfigError, SourceError) as error:
        raise _BadInput(str(error)) from error
    except ReaderError as error:
        raise _BadInput(why_unreadable(Path(args.file))) from error
    except OSError as error:
        raise _BadInput(f"{args.file}: {error.strerror or error}") from error
    return settings


class _BadInput(Exception):
    """Something the user has to fix; the message says what."""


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
        with ProgressView(Console(stderr=True)) as view:
            sent = play(settings, bus, stop, progress=view.update)
    finally:
        signal.signal(signal.SIGINT, previous)
        bus.close()
    print(f"replayed {sent} messages{' (interrupted)' if stop.is_set() else ''}", file=sys.stderr)
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``replay`` to the ``lfr`` command line."""
    parser = subparsers.add_parser("replay", help="republish an MCAP recording on its keys")
    parser.add_argument("file", metavar="FILE.mcap", help="an indexed MCAP recording")
    parser.add_argument(
        "--rate",
        type=_rate,
        default=1.0,
        help="× real time (default 1), or 'max' for as fast as possible; paces publication "
        "only: restamped stamps keep their recorded spacing at any rate",
    )
    parser.add_argument("--loop", action="store_true", help="start over at the end")
    parser.add_argument(
        "--start",
        type=float,
        default=0.0,
        metavar="S",
        help="skip the first S seconds of the recording",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="D",
        help="replay at most D seconds of recording time",
    )
    parser.add_argument(
        "--keys",
        nargs="+",
        metavar="PATTERN",
        help="only keys matching these patterns (* one chunk, ** any); one not starting with "
        "lfr/ is under the recorded robot: leader/force is lfr/*/leader/force",
    )
    parser.add_argument("--robot", metavar="ID", help="publish under lfr/<ID>/ instead")
    parser.add_argument(
        "--keep-stamps",
        action="store_true",
        help="publish the recorded stamps (default: every stamp moved by one offset per run, "
        "the replay's start minus the first replayed log time, so live services take them as "
        "fresh and their spacing is as recorded)",
    )
    parser.add_argument("--config", help="settings YAML (default: $LFR_CONFIG_DIR/replay.yaml)")
    parser.set_defaults(func=_replay)
