"""World geometry, VL53L0X model and collision checks of the simulated follower."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.scenario import Box, Mover, Wall, World
from services.sim_follower.world import (
    OUT_OF_RANGE_MM,
    STATUS_SIGNAL_FAIL,
    STATUS_VALID,
    Disc,
    Footprint,
    GeometryError,
    Pose2D,
    Segment,
    SensorParams,
    cast_ray,
    clearance,
    cone_distance,
    contacts,
    discs_at,
    footprint_corners,
    mover_at,
    new_collisions,
    ray_disc,
    ray_segment,
    read_sensors,
    sensor_mount,
    static_segments,
    touches_disc,
    touches_segment,
)

FP = Footprint()
NOISELESS = SensorParams(noise_fraction=0.0)


def wall_at_x(x: float) -> Segment:
    return Segment(x, -5.0, x, 5.0, "wall:0")


def test_ray_hits_perpendicular_wall_at_its_distance() -> None:
    assert ray_segment((0.0, 0.0), (1.0, 0.0), wall_at_x(1.5)) == pytest.approx(1.5)
    assert ray_segment((0.0, 0.0), (-1.0, 0.0), wall_at_x(1.5)) is None


def test_ray_misses_segment_beside_it_and_parallel() -> None:
    short = Segment(1.0, 1.0, 1.0, 2.0, "wall:0")
    assert ray_segment((0.0, 0.0), (1.0, 0.0), short) is None
    parallel = Segment(0.0, 0.5, 3.0, 0.5, "wall:0")
    assert ray_segment((0.0, 0.0), (1.0, 0.0), parallel) is None


def test_ray_disc_front_surface() -> None:
    assert ray_disc((0.0, 0.0), (1.0, 0.0), Disc(2.0, 0.0, 0.25, "m")) == pytest.approx(1.75)
    assert ray_disc((0.0, 0.0), (1.0, 0.0), Disc(2.0, 1.0, 0.25, "m")) is None
    assert ray_disc((0.0, 0.0), (1.0, 0.0), Disc(-2.0, 0.0, 0.25, "m")) is None


def test_cast_ray_takes_nearest() -> None:
    segs = (wall_at_x(1.5), wall_at_x(0.8))
    assert cast_ray((0.0, 0.0), 0.0, segs, (Disc(1.2, 0.0, 0.1, "m"),)) == pytest.approx(0.8)


def test_box_has_four_edges() -> None:
    segs = static_segments(World(boxes=(Box(x_m=2, y_m=0, width_m=1, depth_m=0.5),)))
    assert len(segs) == 4 and {s.obstacle_id for s in segs} == {"box:0"}
    assert cast_ray((0.0, 0.0), 0.0, segs, ()) == pytest.approx(1.5)


def test_sensor_mounts_sit_on_the_footprint_sides_and_look_out() -> None:
    pose = Pose2D(1.0, 2.0, math.pi / 2)
    (x, y), look = sensor_mount("front", pose, FP)
    assert (x, y) == pytest.approx((1.0, 2.125))
    assert look == pytest.approx(math.pi / 2)
    (x, y), look = sensor_mount("right", pose, FP)
    assert (x, y) == pytest.approx((1.1, 2.0))
    assert math.cos(look) == pytest.approx(1.0)


def test_cone_sees_an_obstacle_off_axis_inside_25_degrees() -> None:
    # A small disc 10 degrees off the axis at 1 m: inside the 12.5 degree half-angle.
    ang = math.radians(10)
    disc = Disc(math.cos(ang), math.sin(ang), 0.05, "m")
    params = SensorParams(rays_per_cone=11, noise_fraction=0.0)
    assert cone_distance((0.0, 0.0), 0.0, (), (disc,), params) == pytest.approx(0.95, abs=0.01)
    ang = math.radians(25)
    outside = Disc(math.cos(ang), math.sin(ang), 0.05, "m")
    assert cone_distance((0.0, 0.0), 0.0, (), (outside,), params) is None


def test_beyond_two_metres_is_out_of_range_code() -> None:
    world = World(walls=(Wall(x0_m=2.2, y0_m=-3, x1_m=2.2, y1_m=3),))
    rng = np.random.default_rng(0)
    readings = read_sensors(Pose2D(0, 0, 0), static_segments(world), (), FP, NOISELESS, rng)
    assert [r.position for r in readings] == ["front", "back", "left", "right"]
    front = readings[0]
    # The front sensor is at x = 0.125, so the wall is 2.075 m away: out of range.
    assert front.range_mm == OUT_OF_RANGE_MM and front.status == STATUS_SIGNAL_FAIL
    assert front.true_distance_m is None
    near = World(walls=(Wall(x0_m=1.125, y0_m=-3, x1_m=1.125, y1_m=3),))
    readings = read_sensors(Pose2D(0, 0, 0), static_segments(near), (), FP, NOISELESS, rng)
    assert readings[0].range_mm == 1000 and readings[0].status == STATUS_VALID
    assert all(r.range_mm == OUT_OF_RANGE_MM for r in readings[1:])


def test_noise_std_is_the_configured_fraction_of_distance() -> None:
    world = World(walls=(Wall(x0_m=1.125, y0_m=-3, x1_m=1.125, y1_m=3),))
    segs = static_segments(world)
    params = SensorParams(noise_fraction=0.05)
    rng = np.random.default_rng(42)
    values = np.array(
        [read_sensors(Pose2D(0, 0, 0), segs, (), FP, params, rng)[0].range_mm for _ in range(2000)]
    )
    assert values.mean() == pytest.approx(1000, abs=5)
    assert values.std() == pytest.approx(50, rel=0.1)
    assert values.max() < OUT_OF_RANGE_MM


def test_mover_walks_from_its_start_time() -> None:
    m = Mover(x_m=0, y_m=1, vx_mps=0.5, vy_mps=-1.0, start_s=2.0)
    assert (mover_at(m, 0, 1.0).x_m, mover_at(m, 0, 1.0).y_m) == (0.0, 1.0)
    d = mover_at(m, 0, 4.0)
    assert (d.x_m, d.y_m) == pytest.approx((1.0, -1.0))
    assert d.obstacle_id == "mover:0"


def test_sensor_sees_an_approaching_person() -> None:
    world = World(movers=(Mover(x_m=3.0, y_m=0.0, vx_mps=-1.0, radius_m=0.25),))
    rng = np.random.default_rng(0)
    far = read_sensors(Pose2D(0, 0, 0), (), discs_at(world, 0.0), FP, NOISELESS, rng)[0]
    near = read_sensors(Pose2D(0, 0, 0), (), discs_at(world, 1.5), FP, NOISELESS, rng)[0]
    assert far.range_mm == OUT_OF_RANGE_MM
    assert near.range_mm == 1125  # centre at 1.5, surface 1.25, sensor at 0.125


def test_footprint_corners_and_degenerate_footprint() -> None:
    corners = footprint_corners(Pose2D(0, 0, 0), FP)
    assert corners[0] == pytest.approx((0.125, -0.1))
    assert corners[2] == pytest.approx((-0.125, 0.1))
    with pytest.raises(GeometryError):
        footprint_corners(Pose2D(0, 0, 0), Footprint(width_m=0.0))


def test_touches_segment_edges_and_containment() -> None:
    pose = Pose2D(0, 0, 0)
    assert touches_segment(pose, FP, wall_at_x(0.12))
    assert not touches_segment(pose, FP, wall_at_x(0.13))
    inside = Segment(-0.01, 0.0, 0.01, 0.0, "wall:1")
    assert touches_segment(pose, FP, inside)
    # Rotated 90 degrees the depth lies along y: a wall at x = 0.11 is now clear.
    assert not touches_segment(Pose2D(0, 0, math.pi / 2), FP, wall_at_x(0.11))


def test_touches_disc_corner_case() -> None:
    pose = Pose2D(0, 0, 0)
    assert touches_disc(pose, FP, Disc(0.4, 0.0, 0.3, "m"))
    assert not touches_disc(pose, FP, Disc(0.4, 0.0, 0.27, "m"))
    # Near the corner (0.125, 0.1): distance from (0.3, 0.3) is about 0.266.
    assert touches_disc(pose, FP, Disc(0.3, 0.3, 0.27, "m"))
    assert not touches_disc(pose, FP, Disc(0.3, 0.3, 0.26, "m"))


def test_contacts_name_each_obstacle_and_count_new_ones() -> None:
    world = World(
        walls=(Wall(x0_m=0.1, y0_m=-1, x1_m=0.1, y1_m=1),),
        boxes=(Box(x_m=0.0, y_m=0.0, width_m=2.0, depth_m=2.0),),  # robot wholly inside
        movers=(Mover(x_m=0.0, y_m=0.3, radius_m=0.25),),
    )
    now = contacts(world, static_segments(world), Pose2D(0, 0, 0), FP, 0.0)
    assert now == frozenset({"wall:0", "box:0", "mover:0"})
    assert new_collisions(frozenset(), now) == 3
    assert new_collisions(now, now) == 0
    assert new_collisions(frozenset({"wall:0"}), now) == 2


@given(
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
    heading=st.floats(-math.pi, math.pi),
    wall_x=st.floats(-3, 3),
)
def test_segment_contact_matches_corner_extent(
    x: float, y: float, heading: float, wall_x: float
) -> None:
    """A long vertical wall touches the rectangle iff it lies within its corners' x span."""
    pose = Pose2D(x, y, heading)
    xs = [c[0] for c in footprint_corners(pose, FP)]
    margin = 1e-9
    if min(xs) + margin < wall_x < max(xs) - margin:
        assert touches_segment(pose, FP, Segment(wall_x, -10, wall_x, 10, "w"))
    elif wall_x < min(xs) - margin or wall_x > max(xs) + margin:
        assert not touches_segment(pose, FP, Segment(wall_x, -10, wall_x, 10, "w"))


def test_clearance_to_walls_and_discs() -> None:
    pose = Pose2D(0, 0, 0)
    assert clearance(pose, FP, (), ()) is None
    assert clearance(pose, FP, (wall_at_x(1.125),), ()) == pytest.approx(1.0)
    assert clearance(pose, FP, (wall_at_x(0.1),), ()) == 0.0
    assert clearance(pose, FP, (), (Disc(0.0, 1.1, 0.5, "m"),)) == pytest.approx(0.5)
    # A segment end nearest a corner: from (0.125, 0.1) to (0.425, 0.5) is 0.5 m.
    stub = Segment(0.425, 0.5, 3.0, 0.5 + 3.0, "wall:0")
    assert clearance(pose, FP, (stub,), ()) == pytest.approx(0.5)
