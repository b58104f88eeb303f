"""recorder: every sample under ``lfr/<robot_id>/<keys>`` into rotated MCAP files.

Subscribes: ``lfr/<robot_id>/**`` (``keys`` setting), raw — payload bytes, key, and the schema
name carried in the Zenoh encoding ``application/json;<SchemaName>``. Publishes: nothing.
Writes: MCAP files through :class:`~mcapkit.sink.McapSink` (channel per key, JSON
Schema from the registered pydantic model, log time = receive time, publish time and sequence
from the message header). Metadata: ``lfr`` (version, profile, robot id), ``config/recorder``
(its effective settings) and ``config/<name>`` for every YAML file in the config directory.
Config: config/recorder.yaml. SIGTERM closes the file with its summary and index.
"""

from __future__ import annotations

import json
import logging
import threading
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import yaml
from pydantic import Field

from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from mcapkit.wire import flatten, schema_name, stamp
from schemas.topics import topic_by_schema
from services.common.bus import Bus, RawSample
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ServiceSettings, default_config_path

NAME = "recorder"
SUBSCRIBES = ("lfr/<robot_id>/**",)
PUBLISHES = ()
POLL_PERIOD_S = 0.1

log = logging.getLogger(NAME)


class RecorderSettings(ServiceSettings):
    keys: str = Field(default="**", description="Key expression under lfr/<robot_id>/ to record")
    profile: str = Field(default="", description="Run profile written to the metadata (sim, …)")
    inbox_capacity: int = Field(default=65536, gt=0, description="Samples buffered between polls")
    sink: SinkParams = Field(
        default_factory=lambda: SinkParams(directory=Path("recordings/live")),
        description="Output directory, label, compression, chunking and rotation",
    )


def _package_version() -> str:
    try:
        return version("lfr")
    except PackageNotFoundError:
        return "unknown"


def _config_files_metadata() -> dict[str, dict[str, str]]:
    records: dict[str, dict[str, str]] = {}
    for path in sorted(default_config_path(NAME).parent.glob("*.yaml")):
        try:
            loaded = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as error:
            log.warning("config %s not recorded: %s", path, error)
            continue
        if isinstance(loaded, dict):
            records[f"config/{path.stem}"] = flatten(loaded)
    return records


def metadata(settings: RecorderSettings) -> dict[str, dict[str, str]]:
    """The metadata records every file starts with."""
    records = _config_files_metadata()
    records["config/recorder"] = flatten(settings.model_dump(mode="json"))
    records["lfr"] = {
        "version": _package_version(),
        "profile": settings.profile,
        "robot_id": settings.robot_id,
    }
    return records


class _Schemas:
    """JSON Schema text per schema name, from the topic registry, computed once."""

    def __init__(self) -> None:
        self._cache: dict[str, SchemaSpec | None] = {}

    def get(self, name: str | None) -> SchemaSpec | None:
        if name is None:
            return None
        if name not in self._cache:
            topic = topic_by_schema(name)
            text = None if topic is None else json.dumps(topic.model.model_json_schema())
            self._cache[name] = None if text is None else SchemaSpec(name, text)
        return self._cache[name]


def _record(sink: McapSink, schemas: _Schemas, raw: RawSample) -> bool:
    """Write one sample; True when its header gave publish time and sequence."""
    found = stamp(raw.payload, raw.recv_ns)
    sink.write(
        raw.key,
        raw.payload,
        log_time_ns=raw.recv_ns,
        publish_time_ns=found.publish_time_ns,
        sequence=found.sequence,
        schema=schemas.get(schema_name(raw.encoding)),
    )
    return found.from_header


def serve(settings: RecorderSettings, bus: Bus, stop: threading.Event) -> None:
    inbox = bus.subscribe_raw(
        f"lfr/{settings.robot_id}/{settings.keys}", capacity=settings.inbox_capacity
    )
    sink = McapSink(settings.sink, metadata(settings))
    schemas, unstamped = _Schemas(), 0
    try:
        while not stop.is_set():
            bus.wait(POLL_PERIOD_S)
            unstamped += sum(not _record(sink, schemas, raw) for raw in inbox.poll())
            sink.tick(now_ns())
        # Unsubscribe first: then the last poll takes everything received, and the tally adds up.
        bus.unsubscribe(inbox)
        unstamped += sum(not _record(sink, schemas, raw) for raw in inbox.poll())
    finally:
        sink.close()
        log.info(
            "recorded %d messages in %d files (received %d, dropped %d, without header %d)",
            sink.stats.messages,
            len(sink.stats.files),
            inbox.received,
            inbox.dropped,
            unstamped,
        )


main = main_for(NAME, RecorderSettings, serve)

if __name__ == "__main__":
    main()
