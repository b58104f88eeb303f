"""One place for each key: the topic registry.

A :class:`Topic` binds a key (relative to the robot prefix ``lfr/<robot_id>/``) to its message
model and to the one service allowed to publish it. Publishers and subscribers take a Topic,
so a key and its type cannot drift apart. Keys are lowercase chunks without wildcards; the
first chunk names the publishing side (DESIGN.md §3).

Each topic also carries its :class:`Qos`: Zenoh priority, congestion control and express. This
is the one place they are chosen (the bus declares every publisher from it); the reasons per
key are the "QoS per key" table of docs/reliability.md, which a contract test keeps equal to
this registry.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Generic, TypeVar

from schemas.messages import (
    DeviceStatus,
    FollowerState,
    ForceSample,
    IntentionEstimate,
    Message,
    MisoperationEpisode,
    MotionCommand,
    ObstacleState,
    RangeReadings,
    SimTruth,
    StepLength,
    ZeroRequest,
)

M = TypeVar("M", bound=Message)

ROOT = "lfr"
DEFAULT_ROBOT_ID = "r1"
_CHUNK = re.compile(r"^[a-z0-9_]+$")


def robot_prefix(robot_id: str) -> str:
    """``lfr/<robot_id>``, validating the id as one key chunk."""
    if not _CHUNK.match(robot_id):
        raise ValueError(f"robot_id must match {_CHUNK.pattern}: {robot_id!r}")
    return f"{ROOT}/{robot_id}"


class Priority(IntEnum):
    """Zenoh's message priorities, 1 the highest; the numbers and names are zenoh's own.

    On a link with QoS (zenoh's default) each priority has its own transmission queue and the
    higher ones go first, so a full queue of forces never holds back a command.
    """

    REAL_TIME = 1
    INTERACTIVE_HIGH = 2
    INTERACTIVE_LOW = 3
    DATA_HIGH = 4
    DATA = 5
    DATA_LOW = 6
    BACKGROUND = 7


@dataclass(frozen=True, slots=True)
class Qos:
    """How a key's messages travel.

    ``block``: congestion control BLOCK (a put waits for room in the queue, never drops; zenoh
    bounds the wait, see services/common/bus.py) rather than DROP (a message that finds the
    queue full is dropped, silently). ``express``: sent at once, not batched with others.
    """

    priority: Priority
    block: bool
    express: bool = False

    def blocking(self) -> Qos:
        """The same with BLOCK: for replay and soaks, where every message counts."""
        return replace(self, block=True)


@dataclass(frozen=True, slots=True)
class Topic(Generic[M]):
    """A key suffix, its message model, its single publishing service and its QoS."""

    suffix: str
    model: type[M]
    publisher: str
    qos: Qos

    def key(self, robot_id: str = DEFAULT_ROBOT_ID) -> str:
        return f"{robot_prefix(robot_id)}/{self.suffix}"

    @property
    def schema_name(self) -> str:
        """Carried in the Zenoh encoding as ``application/json;<schema_name>``."""
        return self.model.__name__


# Rare and must arrive: operator requests, device statuses, episodes.
_EVENT = Qos(Priority.INTERACTIVE_HIGH, block=True, express=True)

FORCE = Topic("leader/force", ForceSample, "leader_sensor", Qos(Priority.DATA, block=False))
FORCE_STATUS = Topic("leader/force_status", DeviceStatus, "leader_sensor", _EVENT)
STEP_LENGTH = Topic("leader/step_length", StepLength, "vision", Qos(Priority.DATA_HIGH, block=True))
CAMERA_STATUS = Topic("leader/camera_status", DeviceStatus, "vision", _EVENT)
ZERO_FORCE = Topic("operator/zero_force", ZeroRequest, "operator", _EVENT)
RANGES = Topic("follower/ranges", RangeReadings, "gateway", Qos(Priority.DATA, block=True))
OBSTACLE = Topic(
    "follower/obstacle", ObstacleState, "gateway", Qos(Priority.INTERACTIVE_HIGH, block=True)
)
FOLLOWER_STATE = Topic(
    "follower/state", FollowerState, "gateway", Qos(Priority.DATA_HIGH, block=True)
)
FOLLOWER_LINK = Topic("follower/link", DeviceStatus, "gateway", _EVENT)
ESTIMATE = Topic(
    "intention/estimate",
    IntentionEstimate,
    "intention",
    Qos(Priority.INTERACTIVE_LOW, block=True, express=True),
)
MISOPERATION = Topic("intention/misoperation", MisoperationEpisode, "intention", _EVENT)
MOTION_COMMAND = Topic(
    "motion/command", MotionCommand, "motion", Qos(Priority.REAL_TIME, block=True, express=True)
)
SIM_TRUTH = Topic("sim/truth", SimTruth, "sim_follower", Qos(Priority.DATA_LOW, block=False))

TOPICS: tuple[Topic[Message], ...] = (
    FORCE,
    FORCE_STATUS,
    STEP_LENGTH,
    CAMERA_STATUS,
    ZERO_FORCE,
    RANGES,
    OBSTACLE,
    FOLLOWER_STATE,
    FOLLOWER_LINK,
    ESTIMATE,
    MISOPERATION,
    MOTION_COMMAND,
    SIM_TRUTH,
)  # type: ignore[assignment]

ALIVE_PREFIX = "alive"


def alive_key(service: str, robot_id: str = DEFAULT_ROBOT_ID) -> str:
    """Liveliness token key of a service: ``lfr/<robot>/alive/<service>``."""
    return f"{robot_prefix(robot_id)}/{ALIVE_PREFIX}/{service}"


def topic_by_suffix(suffix: str) -> Topic[Message]:
    """Look a topic up by its key suffix, e.g. ``intention/estimate``."""
    for topic in TOPICS:
        if topic.suffix == suffix:
            return topic
    raise KeyError(suffix)


def topic_by_schema(schema_name: str) -> Topic[Message] | None:
    """The first topic carrying a model of that name (used to decode raw recordings)."""
    return next((t for t in TOPICS if t.schema_name == schema_name), None)
