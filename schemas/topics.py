"""One place for each key: the topic registry.

A :class:`Topic` binds a key (relative to the robot prefix ``lfr/<robot_id>/``) to its message
model and to the one service allowed to publish it. Publishers and subscribers take a Topic,
so a key and its type cannot drift apart. Keys are lowercase chunks without wildcards; the
first chunk names the publishing side (DESIGN.md §3).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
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


@dataclass(frozen=True, slots=True)
class Topic(Generic[M]):
    """A key suffix, its message model and its single publishing service."""

    suffix: str
    model: type[M]
    publisher: str

    def key(self, robot_id: str = DEFAULT_ROBOT_ID) -> str:
        return f"{robot_prefix(robot_id)}/{self.suffix}"

    @property
    def schema_name(self) -> str:
        """Carried in the Zenoh encoding as ``application/json;<schema_name>``."""
        return self.model.__name__


FORCE = Topic("leader/force", ForceSample, "leader_sensor")
FORCE_STATUS = Topic("leader/force_status", DeviceStatus, "leader_sensor")
STEP_LENGTH = Topic("leader/step_length", StepLength, "vision")
CAMERA_STATUS = Topic("leader/camera_status", DeviceStatus, "vision")
ZERO_FORCE = Topic("operator/zero_force", ZeroRequest, "operator")
RANGES = Topic("follower/ranges", RangeReadings, "gateway")
OBSTACLE = Topic("follower/obstacle", ObstacleState, "gateway")
FOLLOWER_STATE = Topic("follower/state", FollowerState, "gateway")
FOLLOWER_LINK = Topic("follower/link", DeviceStatus, "gateway")
ESTIMATE = Topic("intention/estimate", IntentionEstimate, "intention")
MISOPERATION = Topic("intention/misoperation", MisoperationEpisode, "intention")
MOTION_COMMAND = Topic("motion/command", MotionCommand, "motion")
SIM_TRUTH = Topic("sim/truth", SimTruth, "sim_follower")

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
