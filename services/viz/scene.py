"""What the viewer draws, from bus messages: the follower in its world and the behavior map.

Frames: ``world`` (the simulated world's, metres, z up) and ``follower`` (the robot's centre,
x along its heading). ``sim/truth`` gives the follower's pose, so a :class:`FrameTransform`
``world`` → ``follower``, and one :class:`SceneUpdate` with the obstacles (in ``world``) and
the follower's body (in ``follower``): its footprint, and the cone of each of its four
distance sensors at the middle of a footprint side, where the simulator mounts them
(:func:`services.sim_follower.world.sensor_mount`). ``follower/ranges`` gives a second
SceneUpdate: each valid range as a ray along its sensor's axis and an arc across the cone at
that distance. On hardware there is no truth: the ranges still draw in ``follower``.

``intention/estimate`` gives the behavior map as flat fields a Plot panel takes directly (the
raw and corrected degrees, nulls when stale) and the behaviors, by name for a State
Transitions panel and by code (their order in :class:`schemas.messages.Behavior`) for a plot.

Each function maps one message to what goes on one derived channel; each entity replaces its
namesake from the previous message (lifetime zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from mcapkit.wire import schema_name
from schemas.messages import (
    Behavior,
    IntentionEstimate,
    Message,
    RangeReadings,
    SensorPosition,
    SimTruth,
)
from services.sim_follower.world import Footprint, Pose2D, sensor_mount
from services.viz.foxglove_json import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    LinePrimitive,
    LineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Time,
    Vector3,
    time_json,
    to_json,
)
from services.viz.wire import channel_schema, stamp_ns, to_foxglove

WORLD_FRAME = "world"
FOLLOWER_FRAME = "follower"
SENSORS: tuple[SensorPosition, ...] = ("front", "back", "left", "right")
BEHAVIOR_CODES: dict[Behavior, int] = {b: i for i, b in enumerate(Behavior)}
_ARC_POINTS = 9  # points across a cone's arc: smooth enough at 2 m
_LINE_M = 0.01

_BODY = Color(r=0.2, g=0.45, b=0.9, a=0.8)
_BODY_COLLIDING = Color(r=0.9, g=0.2, b=0.2, a=0.9)
_CONE = Color(r=1.0, g=0.8, b=0.1, a=0.5)
_RANGE = Color(r=0.1, g=0.9, b=0.3, a=1.0)
_OBSTACLE = {
    "wall": Color(r=0.6, g=0.6, b=0.6, a=0.9),
    "box": Color(r=0.7, g=0.5, b=0.3, a=0.9),
    "mover": Color(r=0.9, g=0.4, b=0.8, a=0.9),
}


class Geometry(BaseModel):
    """The follower as drawn; defaults are Table 1's robot and the VL53L0X (as the simulator)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width_m: float = Field(default=0.200, gt=0, description="Footprint across the heading [m]")
    depth_m: float = Field(default=0.250, gt=0, description="Footprint along the heading [m]")
    height_m: float = Field(default=0.150, gt=0, description="Body height as drawn [m]")
    sensor_fov_deg: float = Field(default=25.0, gt=0, lt=180, description="Cone full angle")
    sensor_range_m: float = Field(default=2.0, gt=0, description="Cone length [m]")
    obstacle_height_m: float = Field(default=0.5, gt=0, description="Obstacles as drawn [m]")

    @property
    def footprint(self) -> Footprint:
        return Footprint(width_m=self.width_m, depth_m=self.depth_m)


class BehaviorMapPoint(BaseModel):
    """One estimate as flat plot fields (the derived ``behavior_map`` channel)."""

    model_config = ConfigDict(frozen=True, extra="forbid", title="lfr.viz.BehaviorMap")

    timestamp: Time = Field(description="The estimate's header stamp")
    movement: float | None = Field(description="Raw d_M; null if stale")
    arm: float | None = Field(description="Raw d_A; null if stale")
    risk: float | None = Field(description="Raw d_R; null if stale")
    movement_corrected: float | None = Field(description="M' (d'_M); null if stale")
    arm_corrected: float | None = Field(description="A' (d'_A); null if stale")
    risk_corrected: float | None = Field(description="R' (risk on the map); null if stale")
    behavior: Behavior = Field(description="Behavior from the corrected point")
    behavior_code: int = Field(ge=0, description="Its index in the behavior order")
    raw_behavior: Behavior = Field(description="Behavior from the raw point alone")
    raw_behavior_code: int = Field(ge=0, description="Its index in the behavior order")
    stale: bool = Field(description="An input was too old or invalid")


def _stamp(header_stamp_ns: int) -> Time:
    return Time(**time_json(header_stamp_ns))


def _at(x: float, y: float, z: float = 0.0, heading_rad: float = 0.0) -> Pose:
    return Pose(position=Point3(x=x, y=y, z=z), orientation=Quaternion.about_z(heading_rad))


def follower_transform(truth: SimTruth) -> FrameTransform:
    """``world`` → ``follower`` at the truth's pose."""
    return FrameTransform(
        timestamp=_stamp(truth.header.stamp_ns),
        parent_frame_id=WORLD_FRAME,
        child_frame_id=FOLLOWER_FRAME,
        translation=Vector3(x=truth.x_m, y=truth.y_m, z=0.0),
        rotation=Quaternion.about_z(truth.heading_rad),
    )


def _mount(position: SensorPosition, geometry: Geometry) -> tuple[float, float, float]:
    """A sensor's origin and look angle in the follower frame."""
    (x, y), look = sensor_mount(position, Pose2D(0.0, 0.0, 0.0), geometry.footprint)
    return x, y, look


def _arc(x: float, y: float, look: float, half: float, distance_m: float) -> list[Point3]:
    steps = [look - half + 2.0 * half * i / (_ARC_POINTS - 1) for i in range(_ARC_POINTS)]
    return [Point3(x=x + distance_m * math.cos(a), y=y + distance_m * math.sin(a)) for a in steps]


def _cone(position: SensorPosition, geometry: Geometry) -> LinePrimitive:
    """The cone's outline, mount → one edge → arc at full range → other edge → mount."""
    x, y, look = _mount(position, geometry)
    half = math.radians(geometry.sensor_fov_deg) / 2.0
    origin = Point3(x=x, y=y)
    return LinePrimitive(
        type=LineType.LINE_STRIP,
        pose=_at(0.0, 0.0),
        thickness=_LINE_M / 2.0,
        points=(origin, *_arc(x, y, look, half, geometry.sensor_range_m), origin),
        color=_CONE,
    )


def _follower_entity(truth: SimTruth, geometry: Geometry) -> SceneEntity:
    body = CubePrimitive(
        pose=_at(0.0, 0.0, geometry.height_m / 2.0),
        size=Vector3(x=geometry.depth_m, y=geometry.width_m, z=geometry.height_m),
        color=_BODY_COLLIDING if truth.in_collision else _BODY,
    )
    return SceneEntity(
        timestamp=_stamp(truth.header.stamp_ns),
        frame_id=FOLLOWER_FRAME,
        id="follower",
        frame_locked=True,
        cubes=(body,),
        lines=tuple(_cone(p, geometry) for p in SENSORS),
    )


def _obstacles_entity(truth: SimTruth, geometry: Geometry) -> SceneEntity:
    h = geometry.obstacle_height_m
    discs = tuple(
        CylinderPrimitive(
            pose=_at(o.x_m, o.y_m, h / 2.0),
            size=Vector3(x=2.0 * o.radius_m, y=2.0 * o.radius_m, z=h),
            color=_OBSTACLE[o.kind],
        )
        for o in truth.obstacles
    )
    return SceneEntity(
        timestamp=_stamp(truth.header.stamp_ns),
        frame_id=WORLD_FRAME,
        id="obstacles",
        frame_locked=False,
        cylinders=discs,
    )


def truth_scene(truth: SimTruth, geometry: Geometry) -> SceneUpdate:
    """The obstacles where the simulator has them, and the follower's body and cones."""
    return SceneUpdate(
        entities=(_obstacles_entity(truth, geometry), _follower_entity(truth, geometry))
    )


def _range_lines(
    position: SensorPosition, distance_m: float, geometry: Geometry
) -> tuple[LinePrimitive, LinePrimitive]:
    """The ray to the hit, and the arc across the cone there."""
    x, y, look = _mount(position, geometry)
    half = math.radians(geometry.sensor_fov_deg) / 2.0
    hit = Point3(x=x + distance_m * math.cos(look), y=y + distance_m * math.sin(look))
    ray = LinePrimitive(
        type=LineType.LINE_LIST,
        pose=_at(0.0, 0.0),
        thickness=_LINE_M,
        points=(Point3(x=x, y=y), hit),
        color=_RANGE,
    )
    arc = ray.model_copy(
        update={"type": LineType.LINE_STRIP, "points": tuple(_arc(x, y, look, half, distance_m))}
    )
    return ray, arc


def ranges_scene(ranges: RangeReadings, geometry: Geometry) -> SceneUpdate:
    """Each valid range in its cone, labelled; out-of-range sensors draw nothing."""
    hits = [(s.position, s.distance_m) for s in ranges.sensors if s.distance_m is not None]
    labels = tuple(
        TextPrimitive(
            pose=_label_pose(position, distance, geometry),
            font_size=12.0,
            color=_RANGE,
            text=f"{position} {distance:.2f} m",
        )
        for position, distance in hits
    )
    entity = SceneEntity(
        timestamp=_stamp(ranges.header.stamp_ns),
        frame_id=FOLLOWER_FRAME,
        id="ranges",
        frame_locked=True,
        lines=tuple(line for p, d in hits for line in _range_lines(p, d, geometry)),
        texts=labels,
    )
    return SceneUpdate(entities=(entity,))


def _label_pose(position: SensorPosition, distance_m: float, geometry: Geometry) -> Pose:
    x, y, look = _mount(position, geometry)
    return _at(x + distance_m * math.cos(look), y + distance_m * math.sin(look), 0.05)


def behavior_point(estimate: IntentionEstimate) -> BehaviorMapPoint:
    """The estimate's map point and behaviors, flat."""
    return BehaviorMapPoint(
        timestamp=_stamp(estimate.header.stamp_ns),
        movement=estimate.movement,
        arm=estimate.arm,
        risk=estimate.risk,
        movement_corrected=estimate.movement_corrected,
        arm_corrected=estimate.arm_corrected,
        risk_corrected=estimate.risk_corrected,
        behavior=estimate.behavior,
        behavior_code=BEHAVIOR_CODES[estimate.behavior],
        raw_behavior=estimate.raw_behavior,
        raw_behavior_code=BEHAVIOR_CODES[estimate.raw_behavior],
        stale=estimate.stale,
    )


# Derived channels: topic → the model its messages are (hence its schema).
SCENE_TOPIC = "/viz/scene"
TRANSFORM_TOPIC = "/viz/transform"
BEHAVIOR_MAP_TOPIC = "/viz/behavior_map"
DERIVED_MODELS: dict[str, type[BaseModel]] = {
    SCENE_TOPIC: SceneUpdate,
    TRANSFORM_TOPIC: FrameTransform,
    BEHAVIOR_MAP_TOPIC: BehaviorMapPoint,
}


# The derived channels each wire model feeds (what :func:`derived` makes of it), by schema name.
FEEDS: dict[str, tuple[str, ...]] = {
    SimTruth.__name__: (TRANSFORM_TOPIC, SCENE_TOPIC),
    RangeReadings.__name__: (SCENE_TOPIC,),
    IntentionEstimate.__name__: (BEHAVIOR_MAP_TOPIC,),
}


def topics_fed(key: str, encoding: str) -> tuple[str, ...]:
    """Every served channel a sample of ``key`` with ``encoding`` puts a message on."""
    name = schema_name(encoding)
    return (key, *FEEDS.get(name or "", ()))


def derived(message: BaseModel, geometry: Geometry) -> list[tuple[str, BaseModel]]:
    """The derived channels' messages one bus message gives: (topic, message) pairs."""
    if isinstance(message, SimTruth):
        return [
            (TRANSFORM_TOPIC, follower_transform(message)),
            (SCENE_TOPIC, truth_scene(message, geometry)),
        ]
    if isinstance(message, RangeReadings):
        return [(SCENE_TOPIC, ranges_scene(message, geometry))]
    if isinstance(message, IntentionEstimate):
        return [(BEHAVIOR_MAP_TOPIC, behavior_point(message))]
    return []


@dataclass(frozen=True, slots=True)
class Output:
    """One message for one served channel, at ``time_ns`` (its source's header stamp)."""

    topic: str
    model: type[BaseModel]
    time_ns: int
    json: dict[str, Any]
    from_bus: bool  # a key's own channel: its wire model, stamps in Foxglove's form

    def schema(self) -> dict[str, Any]:
        """The channel's JSON Schema (its ``title`` is the schema name)."""
        return channel_schema(self.model) if self.from_bus else self.model.model_json_schema()


def outputs(key: str, message: Message, geometry: Geometry) -> list[Output]:
    """Everything one validated bus message puts on the served channels."""
    time_ns = stamp_ns(message)
    own = Output(key, type(message), time_ns, to_foxglove(message), from_bus=True)
    return [own] + [
        Output(topic, type(out), time_ns, to_json(out), from_bus=False)
        for topic, out in derived(message, geometry)
    ]
