"""replay: republish a recording's payloads on their keys with the recorded timing.

Subscribes: nothing. Publishes: every selected recorded key (re-keyed to
``lfr/<target_robot_id>/…`` when set), payload bytes unchanged, encoding
``application/json;<SchemaName>`` from the channel's schema. Reads: one MCAP file (indexed; recover
a crashed one first). Config: config/replay.yaml; ``lfr replay`` fills the same settings from its
command line. Pacing comes from :mod:`services.replay.source`, restamping from
:mod:`mcapkit.restamp`; this shell only sleeps and puts.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from pydantic import Field

from mcapkit.check import why_unreadable
from mcapkit.reader import ReaderError
from mcapkit.restamp import restamp
from services.common.bus import Bus
from services.common.clock import now_ns
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ServiceSettings
from services.replay.source import (
    Pacing,
    Progress,
    ProgressCallback,
    Selection,
    SourceError,
    encoding_of,
    opener,
    schedule,
    span_of,
    stamp_shift_ns,
)

NAME = "replay"
SUBSCRIBES = ()
PUBLISHES = ("<recorded keys>",)
# Below this, sleeping costs more than it gains: publish now, the schedule catches up.
MIN_SLEEP_S = 0.0005
PROGRESS_PERIOD_S = 0.2

log = logging.getLogger(NAME)


class ReplaySettings(ServiceSettings):
    file: Path | None = Field(default=None, description="MCAP recording to replay")
    rate: float | None = Field(
        default=1.0, gt=0, description="× real time; null: as fast as possible"
    )
    loop: bool = Field(default=False, description="Start over at the end")
    start_s: float = Field(default=0.0, ge=0, description="Skip this much of the recording [s]")
    duration_s: float | None = Field(default=None, gt=0, description="Replay at most this long [s]")
    keys: tuple[str, ...] = Field(default=(), description="Key patterns (* and **); empty: all")
    target_robot_id: str | None = Field(
        default=None, pattern=r"^[a-z0-9_]+$", description="Publish under lfr/<this>/ instead"
    )
    restamp: bool = Field(
        default=True,
        description="Move the payloads' time stamps by one offset per run (the replay's start "
        "minus the first replayed log time), so live services take them as fresh and their "
        "spacing is as recorded at any rate (false: publish the recorded bytes as they are)",
    )


def selection_of(settings: ReplaySettings) -> Selection:
    return Selection(
        patterns=settings.keys,
        start_offset_ns=round(settings.start_s * 1e9),
        duration_ns=None if settings.duration_s is None else round(settings.duration_s * 1e9),
        robot_id=settings.target_robot_id,
    )


def play(
    settings: ReplaySettings,
    bus: Bus,
    stop: threading.Event,
    progress: ProgressCallback | None = None,
) -> int:
    """Publish the selection until it ends (or ``stop``); returns the messages sent."""
    if settings.file is None:
        raise ValueError("replay needs a file")
    selection = selection_of(settings)
    span = span_of(settings.file, selection)
    pacing = Pacing(rate=settings.rate, loop=settings.loop)
    start_s, last_report_s, sent = time.monotonic(), 0.0, 0
    run_shift_ns = now_ns() - span.start_ns  # the replay's start minus the first log time
    for item in schedule(opener(settings.file, selection), pacing, span.period_ns):
        wait_s = start_s + item.due_ns / 1e9 - time.monotonic()
        if wait_s > MIN_SLEEP_S and stop.wait(wait_s):
            break
        if stop.is_set():
            break
        payload = item.message.payload
        if settings.restamp:
            shift_ns = stamp_shift_ns(run_shift_ns, item.iteration, span.period_ns)
            payload = restamp(payload, shift_ns)
        bus.put_raw(item.message.key, payload, encoding_of(item.message), block=True)
        sent += 1
        now_s = time.monotonic()
        if progress is not None and now_s - last_report_s >= PROGRESS_PERIOD_S:
            last_report_s = now_s
            progress(Progress(sent, item.message.offset_ns, span.period_ns, item.iteration))
    if progress is not None:
        progress(Progress(sent, span.period_ns, span.period_ns, 0))
    return sent


def serve(settings: ReplaySettings, bus: Bus, stop: threading.Event) -> None:
    if settings.file is None or not settings.file.is_file():
        raise DeviceUnavailable(f"no recording to replay at {settings.file}")
    try:
        sent = play(settings, bus, stop)
    except ReaderError as error:
        raise DeviceUnavailable(why_unreadable(settings.file)) from error
    except SourceError as error:
        raise DeviceUnavailable(f"{settings.file}: {error}") from error
    log.info("replayed %d messages from %s", sent, settings.file)


main = main_for(NAME, ReplaySettings, serve)

if __name__ == "__main__":
    main()
