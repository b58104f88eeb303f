"""The simulated follower's 2-D world: obstacles, VL53L0X ray casts and collision checks.

Geometry (metres, radians; world frame x/y, heading 0 along +x, counter-clockwise positive)
    The world comes from a scenario's :class:`services.scenario.World`: line-segment walls,
    axis-aligned boxes (four edges each) and movers, discs that walk a straight line at constant
    velocity from ``start_s`` on (position at t: p0 + v * max(0, t - start_s)). Bodies do not
    push each other: the robot may pass through an obstacle, and every *new* contact (the
    footprint rectangle starts to overlap an obstacle it did not overlap at the previous
    check) is counted as one collision.

Distance sensors (docs/sources.md §2, ST datasheet DocID029104)
    Four VL53L0X, one at the middle of each side of the footprint (front, back, left,
    right), looking outward. Each is a 25° cone with a 2 m range, modelled as ``rays_per_cone``
    rays spread evenly across the cone; the nearest hit wins (the sensor reports the nearest
    target that fills enough of its field of view). The reading is
    ``round(1000 * (d + N(0, (noise_fraction * d)^2)))`` mm with status 0; the datasheet gives a
    4 % (white, 120 cm) to 7 % (grey, 70 cm) standard deviation indoors at a 33 ms budget, and
    we default to 5 %. Nothing within range gives 8190 mm with range status 2 (signal fail),
    as the raw register read does on the real part.

This module is pure: time is an argument, randomness comes from a caller's numpy Generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from services.scenario import Mover, World

SensorPosition = Literal["front", "back", "left", "right"]
SENSOR_ORDER: tuple[SensorPosition, ...] = ("front", "back", "left", "right")
OUT_OF_RANGE_MM = 8190
STATUS_VALID = 0
STATUS_SIGNAL_FAIL = 2
_EPS = 1e-12

Point = tuple[float, float]


class WorldError(ValueError):
    """Base class of this module's errors."""


class GeometryError(WorldError):
    """A shape that cannot be used (degenerate footprint, zero-length ray)."""


class SensorParams(BaseModel):
    """VL53L0X model parameters."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    fov_deg: float = Field(default=25.0, gt=0, lt=180, description="Cone full angle [deg]")
    range_m: float = Field(default=2.0, gt=0, description="Maximum range [m]")
    rays_per_cone: int = Field(default=5, ge=1, le=64, description="Rays cast across the cone")
    noise_fraction: float = Field(
        default=0.05, ge=0, description="Range noise std as a fraction of the distance"
    )


@dataclass(frozen=True, slots=True)
class Segment:
    """A line segment obstacle edge, tagged with the obstacle it belongs to."""

    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float
    obstacle_id: str


@dataclass(frozen=True, slots=True)
class Disc:
    """A round obstacle at one instant."""

    x_m: float
    y_m: float
    radius_m: float
    obstacle_id: str


@dataclass(frozen=True, slots=True)
class Pose2D:
    """Robot pose in the world frame."""

    x_m: float
    y_m: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class RangeReading:
    """One sensor reading as the firmware would send it."""

    position: SensorPosition
    range_mm: int
    status: int
    true_distance_m: float | None


@dataclass(frozen=True, slots=True)
class Footprint:
    """The robot's rectangle: ``depth_m`` along its heading, ``width_m`` across it."""

    width_m: float = 0.200
    depth_m: float = 0.250


def static_segments(world: World) -> tuple[Segment, ...]:
    """Walls and the four edges of every box."""
    segs = [Segment(w.x0_m, w.y0_m, w.x1_m, w.y1_m, f"wall:{i}") for i, w in enumerate(world.walls)]
    for i, b in enumerate(world.boxes):
        hx, hy = b.width_m / 2.0, b.depth_m / 2.0
        c = [
            (b.x_m - hx, b.y_m - hy),
            (b.x_m + hx, b.y_m - hy),
            (b.x_m + hx, b.y_m + hy),
            (b.x_m - hx, b.y_m + hy),
        ]
        for k in range(4):
            (ax, ay), (bx, by) = c[k], c[(k + 1) % 4]
            segs.append(Segment(ax, ay, bx, by, f"box:{i}"))
    return tuple(segs)


def mover_at(mover: Mover, index: int, t_s: float) -> Disc:
    """Where a mover is at ``t_s`` [s] since the scenario start."""
    walked_s = max(0.0, t_s - mover.start_s)
    return Disc(
        mover.x_m + mover.vx_mps * walked_s,
        mover.y_m + mover.vy_mps * walked_s,
        mover.radius_m,
        f"mover:{index}",
    )


def discs_at(world: World, t_s: float) -> tuple[Disc, ...]:
    """Every mover's disc at ``t_s``."""
    return tuple(mover_at(m, i, t_s) for i, m in enumerate(world.movers))


def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def ray_segment(origin: Point, direction: Point, seg: Segment) -> float | None:
    """Distance along a unit ``direction`` from ``origin`` to ``seg``, or None if missed."""
    ox, oy = origin
    dx, dy = direction
    ex, ey = seg.x1_m - seg.x0_m, seg.y1_m - seg.y0_m
    denom = _cross(dx, dy, ex, ey)
    if abs(denom) < _EPS:
        return None  # parallel: a grazing ray sees no surface
    wx, wy = seg.x0_m - ox, seg.y0_m - oy
    t = _cross(wx, wy, ex, ey) / denom
    u = _cross(wx, wy, dx, dy) / denom
    if t < 0.0 or u < 0.0 or u > 1.0:
        return None
    return t


def ray_disc(origin: Point, direction: Point, disc: Disc) -> float | None:
    """Distance along a unit ``direction`` to the first crossing of ``disc``'s circle."""
    ox, oy = origin[0] - disc.x_m, origin[1] - disc.y_m
    b = ox * direction[0] + oy * direction[1]
    c = ox * ox + oy * oy - disc.radius_m**2
    if c <= 0.0:
        return 0.0  # the sensor is inside the disc
    disc_b = b * b - c
    if disc_b < 0.0:
        return None
    t = -b - math.sqrt(disc_b)
    return t if t >= 0.0 else None


def cast_ray(
    origin: Point, angle_rad: float, segments: tuple[Segment, ...], discs: tuple[Disc, ...]
) -> float | None:
    """Nearest hit along the ray at ``angle_rad`` (world frame), or None."""
    direction = (math.cos(angle_rad), math.sin(angle_rad))
    hits = [ray_segment(origin, direction, s) for s in segments]
    hits += [ray_disc(origin, direction, d) for d in discs]
    found = [h for h in hits if h is not None]
    return min(found) if found else None


def sensor_mount(position: SensorPosition, pose: Pose2D, fp: Footprint) -> tuple[Point, float]:
    """World position and look direction of a sensor at the middle of a footprint side."""
    local = {
        "front": (fp.depth_m / 2.0, 0.0, 0.0),
        "back": (-fp.depth_m / 2.0, 0.0, math.pi),
        "left": (0.0, fp.width_m / 2.0, math.pi / 2.0),
        "right": (0.0, -fp.width_m / 2.0, -math.pi / 2.0),
    }[position]
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    x = pose.x_m + c * local[0] - s * local[1]
    y = pose.y_m + s * local[0] + c * local[1]
    return (x, y), pose.heading_rad + local[2]


def cone_distance(
    origin: Point,
    look_rad: float,
    segments: tuple[Segment, ...],
    discs: tuple[Disc, ...],
    params: SensorParams,
) -> float | None:
    """Nearest hit within the cone and range, or None when nothing is in range."""
    half = math.radians(params.fov_deg) / 2.0
    n = params.rays_per_cone
    offsets = [0.0] if n == 1 else [-half + 2.0 * half * k / (n - 1) for k in range(n)]
    hits = [cast_ray(origin, look_rad + off, segments, discs) for off in offsets]
    found = [h for h in hits if h is not None and h <= params.range_m]
    return min(found) if found else None


def to_reading(
    position: SensorPosition,
    distance_m: float | None,
    params: SensorParams,
    rng: np.random.Generator,
) -> RangeReading:
    """Noise and the out-of-range code: what the VL53L0X register would report."""
    if distance_m is None:
        return RangeReading(position, OUT_OF_RANGE_MM, STATUS_SIGNAL_FAIL, None)
    noisy = distance_m + float(rng.normal(0.0, params.noise_fraction * distance_m))
    range_mm = min(max(round(noisy * 1000.0), 0), OUT_OF_RANGE_MM - 1)
    return RangeReading(position, range_mm, STATUS_VALID, distance_m)


def read_sensors(
    pose: Pose2D,
    segments: tuple[Segment, ...],
    discs: tuple[Disc, ...],
    fp: Footprint,
    params: SensorParams,
    rng: np.random.Generator,
) -> tuple[RangeReading, ...]:
    """The four readings in :data:`SENSOR_ORDER`."""
    out = []
    for position in SENSOR_ORDER:
        origin, look = sensor_mount(position, pose, fp)
        out.append(
            to_reading(position, cone_distance(origin, look, segments, discs, params), params, rng)
        )
    return tuple(out)


def footprint_corners(pose: Pose2D, fp: Footprint) -> tuple[Point, Point, Point, Point]:
    """The footprint rectangle's corners in the world frame, counter-clockwise."""
    if fp.width_m <= 0 or fp.depth_m <= 0:
        raise GeometryError("footprint must have a positive width and depth")
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    hx, hy = fp.depth_m / 2.0, fp.width_m / 2.0
    local = ((hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))
    pts = [(pose.x_m + c * lx - s * ly, pose.y_m + s * lx + c * ly) for lx, ly in local]
    return pts[0], pts[1], pts[2], pts[3]


def _to_local(pose: Pose2D, x: float, y: float) -> Point:
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    dx, dy = x - pose.x_m, y - pose.y_m
    return c * dx + s * dy, -s * dx + c * dy


def _segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool:
    def orient(p: Point, q: Point, r: Point) -> float:
        return _cross(q[0] - p[0], q[1] - p[1], r[0] - p[0], r[1] - p[1])

    d1, d2 = orient(c, d, a), orient(c, d, b)
    d3, d4 = orient(a, b, c), orient(a, b, d)
    return d1 * d2 <= 0.0 and d3 * d4 <= 0.0 and (d1, d2, d3, d4) != (0.0, 0.0, 0.0, 0.0)


def _inside_footprint(pose: Pose2D, fp: Footprint, x: float, y: float) -> bool:
    lx, ly = _to_local(pose, x, y)
    return abs(lx) <= fp.depth_m / 2.0 and abs(ly) <= fp.width_m / 2.0


def touches_segment(pose: Pose2D, fp: Footprint, seg: Segment) -> bool:
    """Whether the footprint rectangle overlaps ``seg`` (crossing or containing it)."""
    a, b = (seg.x0_m, seg.y0_m), (seg.x1_m, seg.y1_m)
    if _inside_footprint(pose, fp, *a) or _inside_footprint(pose, fp, *b):
        return True
    corners = footprint_corners(pose, fp)
    return any(_segments_cross(a, b, corners[k], corners[(k + 1) % 4]) for k in range(4))


def touches_disc(pose: Pose2D, fp: Footprint, disc: Disc) -> bool:
    """Whether the footprint rectangle overlaps ``disc``."""
    lx, ly = _to_local(pose, disc.x_m, disc.y_m)
    nx = min(max(lx, -fp.depth_m / 2.0), fp.depth_m / 2.0)
    ny = min(max(ly, -fp.width_m / 2.0), fp.width_m / 2.0)
    return (lx - nx) ** 2 + (ly - ny) ** 2 <= disc.radius_m**2


def _inside_box(world: World, box_index: int, pose: Pose2D) -> bool:
    b = world.boxes[box_index]
    return abs(pose.x_m - b.x_m) <= b.width_m / 2 and abs(pose.y_m - b.y_m) <= b.depth_m / 2


def contacts(
    world: World,
    segments: tuple[Segment, ...],
    pose: Pose2D,
    fp: Footprint,
    t_s: float,
) -> frozenset[str]:
    """Ids of every obstacle the footprint overlaps at ``t_s``."""
    hit = {s.obstacle_id for s in segments if touches_segment(pose, fp, s)}
    hit |= {d.obstacle_id for d in discs_at(world, t_s) if touches_disc(pose, fp, d)}
    # A robot wholly inside a box crosses none of its edges but still overlaps it.
    hit |= {f"box:{i}" for i in range(len(world.boxes)) if _inside_box(world, i, pose)}
    return frozenset(hit)


def new_collisions(previous: frozenset[str], current: frozenset[str]) -> int:
    """How many contacts began since the previous check (one per obstacle)."""
    return len(current - previous)


def _point_footprint_distance(pose: Pose2D, fp: Footprint, x: float, y: float) -> float:
    lx, ly = _to_local(pose, x, y)
    dx = max(abs(lx) - fp.depth_m / 2.0, 0.0)
    dy = max(abs(ly) - fp.width_m / 2.0, 0.0)
    return math.hypot(dx, dy)


def _point_segment_distance(p: Point, seg: Segment) -> float:
    ex, ey = seg.x1_m - seg.x0_m, seg.y1_m - seg.y0_m
    length2 = ex * ex + ey * ey
    u = 0.0 if length2 < _EPS else ((p[0] - seg.x0_m) * ex + (p[1] - seg.y0_m) * ey) / length2
    u = min(max(u, 0.0), 1.0)
    return math.hypot(p[0] - (seg.x0_m + u * ex), p[1] - (seg.y0_m + u * ey))


def segment_clearance(pose: Pose2D, fp: Footprint, seg: Segment) -> float:
    """Shortest distance [m] between the footprint rectangle and ``seg`` (0 when touching)."""
    if touches_segment(pose, fp, seg):
        return 0.0
    ends = (
        _point_footprint_distance(pose, fp, seg.x0_m, seg.y0_m),
        _point_footprint_distance(pose, fp, seg.x1_m, seg.y1_m),
    )
    corners = tuple(_point_segment_distance(c, seg) for c in footprint_corners(pose, fp))
    return min(*ends, *corners)


def clearance(
    pose: Pose2D, fp: Footprint, segments: tuple[Segment, ...], discs: tuple[Disc, ...]
) -> float | None:
    """Distance [m] from the footprint to the nearest obstacle, None in an empty world."""
    gaps = [segment_clearance(pose, fp, s) for s in segments]
    gaps += [
        max(0.0, _point_footprint_distance(pose, fp, d.x_m, d.y_m) - d.radius_m) for d in discs
    ]
    return min(gaps) if gaps else None
