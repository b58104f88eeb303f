"""The shared service runner: settings, logging, signals, the bus, liveliness, exit codes.

Exit codes (DESIGN.md §3): 0 after SIGTERM/SIGINT, 1 on a crash, 2 on bad configuration
(the message names the field), 3 when a device or the bus will not open.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from types import FrameType
from typing import TypeVar

from services.common.bus import Bus, BusError
from services.common.settings import ConfigError, ServiceSettings, load_settings

S = TypeVar("S", bound=ServiceSettings)
Serve = Callable[[S, Bus, threading.Event], None]

EXIT_OK, EXIT_CRASH, EXIT_CONFIG, EXIT_DEVICE = 0, 1, 2, 3
HEALTH_FILE_ENV = "LFR_HEALTH_FILE"
HEALTH_PERIOD_S = 2.0

log = logging.getLogger("lfr.runner")


class DeviceUnavailable(Exception):
    """A device the service needs could not be opened; the runner exits with code 3."""


def _parse_args(name: str, argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=f"lfr run {name}", description=f"Run the {name} service")
    parser.add_argument("--config", help="settings YAML (default: $LFR_CONFIG_DIR/<name>.yaml)")
    return parser.parse_args(argv)


def _install_signals(stop: threading.Event) -> dict[int, object]:
    def handler(signum: int, _frame: FrameType | None) -> None:
        log.info("signal %s: stopping", signal.Signals(signum).name)
        stop.set()

    previous: dict[int, object] = {}
    for signum in (signal.SIGTERM, signal.SIGINT):
        previous[signum] = signal.signal(signum, handler)
    return previous


def _restore_signals(previous: dict[int, object]) -> None:
    for signum, old in previous.items():
        signal.signal(signum, old)  # type: ignore[arg-type]


def configure_logging(level: str) -> None:
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


def run_service(
    name: str,
    settings_model: type[S],
    serve: Serve[S],
    argv: Sequence[str] | None = None,
) -> int:
    """Load settings, open the bus, declare ``alive/<name>``, call ``serve`` until stopped.

    ``serve`` may raise ConfigError for a setting it can only check at start (a referenced
    file), DeviceUnavailable when its device will not open.
    """
    args = _parse_args(name, argv)
    try:
        settings = load_settings(settings_model, name, args.config)
    except ConfigError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    configure_logging(settings.log_level)
    log.info("%s settings: %s", name, settings.model_dump_json())
    try:
        apply_sched_fifo(settings.sched_fifo_priority)
    except ConfigError as exc:
        log.error("%s", exc)
        return EXIT_CONFIG
    stop = threading.Event()
    previous = _install_signals(stop)
    try:
        return _serve_on_bus(name, settings, serve, stop)
    finally:
        _restore_signals(previous)


def apply_sched_fifo(priority: int) -> None:
    """Put this thread under SCHED_FIFO at ``priority`` (0: leave it as it is).

    Called before the bus opens, so zenoh's threads, created by the session, inherit it:
    a force sample then waits for no best-effort process on its way to the wire (see
    docs/benchmarks.md for what it buys on a loaded host).
    """
    if priority == 0:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as exc:
        raise ConfigError(
            f"sched_fifo_priority: {priority} refused by the OS ({exc.strerror}); the process"
            f" needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority}"
        ) from exc
    log.info("running under SCHED_FIFO, priority %d", priority)


def _serve_on_bus(name: str, settings: S, serve: Serve[S], stop: threading.Event) -> int:
    try:
        bus = Bus.open(settings.zenoh, settings.robot_id, source=name)
    except BusError as exc:
        log.error("%s", exc)
        return EXIT_DEVICE
    health = os.environ.get(HEALTH_FILE_ENV)
    if health:
        _start_health_file(health, bus, stop)
    try:
        bus.declare_alive(name)
        serve(settings, bus, stop)
    except ConfigError as exc:
        log.error("%s", exc)
        return EXIT_CONFIG
    except DeviceUnavailable as exc:
        log.error("device unavailable: %s", exc)
        return EXIT_DEVICE
    except Exception:
        log.exception("%s crashed", name)
        return EXIT_CRASH
    finally:
        bus.close()
    log.info("%s stopped cleanly", name)
    return EXIT_OK


def _start_health_file(path: str, bus: Bus, stop: threading.Event) -> None:
    """Touch ``path`` every couple of seconds while the bus is connected.

    A container health check only has to compare the file's age with the clock, which costs
    a few milliseconds instead of a Zenoh session of its own.
    """
    main_thread = threading.current_thread()

    def beat() -> None:
        while not stop.wait(HEALTH_PERIOD_S) and main_thread.is_alive():
            if bus.connected():
                with open(path, "a", encoding="utf-8"):
                    os.utime(path)

    threading.Thread(target=beat, name="health", daemon=True).start()


def main_for(name: str, settings_model: type[S], serve: Serve[S]) -> Callable[..., None]:
    """A ``main(argv=None)`` for a service module: ``main = main_for(NAME, Settings, serve)``."""

    def main(argv: Sequence[str] | None = None) -> None:
        sys.exit(run_service(name, settings_model, serve, argv))

    main.settings_model = settings_model  # type: ignore[attr-defined]  # for contract tests
    main.service_name = name  # type: ignore[attr-defined]
    return main
