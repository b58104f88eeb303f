"""viz: the robot live in Foxglove, over the Foxglove WebSocket protocol (foxglove-sdk).

Subscribes: ``lfr/<robot_id>/**`` (``keys`` setting), raw, like the recorder. Serves, on
``ws://<host>:<port>`` (127.0.0.1:8765 unless configured), JSON channels with JSON Schemas:
- every key as it arrives, as a channel of that name whose schema is its wire model's with
  each ``<name>_ns`` stamp as Foxglove's ``<name>: {sec, nsec}`` (services/viz/wire.py);
- ``/viz/transform`` (foxglove.FrameTransform world → follower) and ``/viz/scene``
  (foxglove.SceneUpdate: obstacles, footprint, sensor cones, ranges) from ``sim/truth`` and
  ``follower/ranges``, and ``/viz/behavior_map`` (M', A', R' and the behavior, flat) from
  ``intention/estimate`` (services/viz/scene.py).
A message's time on the WebSocket is its header stamp. Publishes nothing on the bus. A sample
whose encoding names no wire model, or which does not validate, is counted and not served.
Config: config/viz.yaml. Layout: docs/foxglove/lfr-layout.json.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter

import foxglove
from foxglove.websocket import WebSocketServer
from pydantic import Field, ValidationError

from services.common.bus import Bus, RateLimitedLog, RawSample
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ServiceSettings
from services.viz.scene import DERIVED_MODELS, Geometry, Output, outputs, topics_fed
from services.viz.wire import decode

NAME = "viz"
SUBSCRIBES = ("lfr/<robot_id>/**",)
PUBLISHES = ()
POLL_PERIOD_S = 0.05

log = logging.getLogger(NAME)


class VizSettings(ServiceSettings):
    host: str = Field(default="127.0.0.1", description="Address the WebSocket server binds")
    port: int = Field(default=8765, ge=0, le=65535, description="Its port (0: any free one)")
    keys: str = Field(default="**", description="Key expression under lfr/<robot_id>/ to serve")
    inbox_capacity: int = Field(default=65536, gt=0, description="Samples buffered between polls")
    geometry: Geometry = Field(default_factory=Geometry, description="The follower as drawn")


class Channels:
    """Served channels by topic: the derived ones from the start, a key's at its first sample."""

    def __init__(self, context: foxglove.Context) -> None:
        self._context = context
        self._by_topic = {
            topic: foxglove.Channel(topic, schema=model.model_json_schema(), context=context)
            for topic, model in DERIVED_MODELS.items()
        }
        self.counts: Counter[str] = Counter()
        self._bad_log = RateLimitedLog(log)

    def _log(self, out: Output) -> None:
        if out.topic not in self._by_topic:
            channel = foxglove.Channel(out.topic, schema=out.schema(), context=self._context)
            self._by_topic[out.topic] = channel
        self._by_topic[out.topic].log(out.json, log_time=out.time_ns)

    def _unwatched(self, raw: RawSample) -> bool:
        # Decoding costs ~0.1 ms a sample (1.6 ms a sim/truth): with no client subscribed to
        # any channel the sample feeds, skip it. A key's first sample still advertises it.
        if raw.key not in self._by_topic:
            return False
        return not any(self._by_topic[t].has_sinks() for t in topics_fed(raw.key, raw.encoding))

    def forward(self, raw: RawSample, geometry: Geometry) -> None:
        """Serve one sample on its key's channel and what it derives on theirs."""
        if self._unwatched(raw):
            return
        try:
            message = decode(raw.encoding, raw.payload)
        except ValidationError as exc:
            self.counts["invalid"] += 1
            self._bad_log.warning(f"not served, invalid {raw.encoding} on {raw.key}: {exc}")
            return
        if message is None:
            self.counts["unknown_schema"] += 1
            return
        for out in outputs(raw.key, message, geometry):
            self._log(out)
        self.counts["served"] += 1


def _start_server(settings: VizSettings, context: foxglove.Context) -> WebSocketServer:
    try:
        return foxglove.start_server(
            name=f"lfr {settings.robot_id}",
            host=settings.host,
            port=settings.port,
            context=context,
        )
    except RuntimeError as exc:  # what the SDK raises when it cannot bind ("FoxgloveError: ...")
        raise DeviceUnavailable(f"ws://{settings.host}:{settings.port}: {exc}") from exc


def serve(settings: VizSettings, bus: Bus, stop: threading.Event) -> None:
    context = foxglove.Context()
    channels = Channels(context)
    server = _start_server(settings, context)
    log.info("Foxglove WebSocket server on ws://%s:%d", settings.host, server.port)
    inbox = bus.subscribe_raw(
        f"lfr/{settings.robot_id}/{settings.keys}", capacity=settings.inbox_capacity
    )
    try:
        while not stop.is_set():
            bus.wait(POLL_PERIOD_S)
            for raw in inbox.poll():
                channels.forward(raw, settings.geometry)
    finally:
        bus.unsubscribe(inbox)
        server.stop()
        log.info(
            "served %d messages (received %d, dropped %d, invalid %d, without a schema %d)",
            channels.counts["served"],
            inbox.received,
            inbox.dropped,
            channels.counts["invalid"],
            channels.counts["unknown_schema"],
        )


main = main_for(NAME, VizSettings, serve)

if __name__ == "__main__":
    main()
