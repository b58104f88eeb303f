"""The part of Foxglove's well-known message types the viz sends, as JSON models.

Foxglove recognises ``foxglove.SceneUpdate`` and ``foxglove.FrameTransform`` by their schema
name on a JSON channel too, and reads times there as ``{sec, nsec}`` objects. The SDK's typed
channels encode protobuf; these models let the viz send the same types as JSON, so every
channel it serves is one encoding with a JSON Schema a client can validate against. Only the
fields the viz fills are modelled (a Foxglove JSON message may leave the others out); field
names, units and enum values are Foxglove's.

Each model's JSON Schema is ``"type": "object"`` with internal ``#/$defs/...`` references only,
as the Foxglove WebSocket protocol requires of a ``jsonschema`` channel schema.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

NS_PER_S = 1_000_000_000


def time_json(stamp_ns: int) -> dict[str, int]:
    """Integer nanoseconds (near 1.8e18, beyond a double's 2**53) as ``{sec, nsec}``, exactly."""
    sec, nsec = divmod(stamp_ns, NS_PER_S)
    return {"sec": sec, "nsec": nsec}


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Time(_Model):
    """Foxglove's time: whole seconds and nanoseconds, each exact as a JavaScript number."""

    sec: int = Field(ge=0, description="Whole seconds of the Unix epoch")
    nsec: int = Field(ge=0, le=NS_PER_S - 1, description="Nanoseconds within the second")

    @classmethod
    def of_ns(cls, stamp_ns: int) -> Time:
        return cls(**time_json(stamp_ns))


class Duration(_Model):
    """A span; zero as an entity lifetime means "until replaced"."""

    sec: int = Field(default=0, description="Whole seconds")
    nsec: int = Field(default=0, ge=0, le=NS_PER_S - 1, description="Nanoseconds")


class Vector3(_Model):
    x: float = Field(description="x [m]")
    y: float = Field(description="y [m]")
    z: float = Field(description="z [m]")


class Point3(_Model):
    x: float = Field(description="x [m]")
    y: float = Field(description="y [m]")
    z: float = Field(default=0.0, description="z [m]")


class Quaternion(_Model):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @classmethod
    def about_z(cls, angle_rad: float) -> Quaternion:
        """The rotation by ``angle_rad`` about the z axis (a planar heading)."""
        return cls(z=math.sin(angle_rad / 2.0), w=math.cos(angle_rad / 2.0))


class Pose(_Model):
    position: Point3 = Field(description="Position [m]")
    orientation: Quaternion = Field(default_factory=Quaternion, description="Orientation")


class Color(_Model):
    r: float = Field(ge=0, le=1)
    g: float = Field(ge=0, le=1)
    b: float = Field(ge=0, le=1)
    a: float = Field(ge=0, le=1)


class LineType(IntEnum):
    """foxglove.LinePrimitive's type: how its points join."""

    LINE_STRIP = 0
    LINE_LOOP = 1
    LINE_LIST = 2


class CubePrimitive(_Model):
    pose: Pose = Field(description="Centre and orientation")
    size: Vector3 = Field(description="Edge lengths [m]")
    color: Color


class CylinderPrimitive(_Model):
    pose: Pose = Field(description="Centre and orientation")
    size: Vector3 = Field(description="Bounding box [m]: diameter, diameter, height")
    bottom_scale: float = Field(default=1.0, description="Bottom radius scale")
    top_scale: float = Field(default=1.0, description="Top radius scale")
    color: Color


class LinePrimitive(_Model):
    type: LineType = Field(description="0 strip, 1 loop, 2 list")
    pose: Pose = Field(description="Origin of the points")
    thickness: float = Field(ge=0, description="Line width [m]")
    scale_invariant: bool = Field(default=False, description="Thickness in pixels, not metres")
    points: tuple[Point3, ...] = Field(description="Points [m]")
    color: Color


class TextPrimitive(_Model):
    pose: Pose = Field(description="Centre of the label")
    billboard: bool = Field(default=True, description="Always faces the camera")
    font_size: float = Field(gt=0, description="Height [px] when scale invariant")
    scale_invariant: bool = Field(default=True, description="Size in pixels")
    color: Color
    text: str


class SceneEntity(_Model):
    """One drawable thing; a later entity with the same ``id`` replaces it."""

    timestamp: Time
    frame_id: str = Field(description="Frame the primitives' poses are in")
    id: str = Field(description="Replaces any earlier entity of this id")
    lifetime: Duration = Field(default_factory=Duration, description="Zero: until replaced")
    frame_locked: bool = Field(description="Moves with its frame after it was received")
    cubes: tuple[CubePrimitive, ...] = ()
    cylinders: tuple[CylinderPrimitive, ...] = ()
    lines: tuple[LinePrimitive, ...] = ()
    texts: tuple[TextPrimitive, ...] = ()


class SceneUpdate(_Model):
    model_config = ConfigDict(title="foxglove.SceneUpdate")

    entities: tuple[SceneEntity, ...] = Field(description="Entities to add or replace")


class FrameTransform(_Model):
    """Where ``child_frame_id`` is in ``parent_frame_id`` at ``timestamp``."""

    model_config = ConfigDict(title="foxglove.FrameTransform")

    timestamp: Time
    parent_frame_id: str
    child_frame_id: str
    translation: Vector3 = Field(description="Child origin in the parent frame [m]")
    rotation: Quaternion = Field(description="Child orientation in the parent frame")


def to_json(message: BaseModel) -> dict[str, Any]:
    """What goes on the wire: JSON types, enums as their values."""
    return message.model_dump(mode="json")
