"""Ground truth on the wire: the simulated world's state as a SimTruth message.

One conversion for both firmware paths (the Python model and the real firmware under
simavr): they differ only in where the last command's age and the command count come from.
Pure: the header and the ages arrive as arguments.
"""

from __future__ import annotations

from schemas.messages import Header, ObstaclePose, SimTruth
from services.scenario import World
from services.sim_follower.simulator import Truth
from services.sim_follower.world import Footprint, Segment, clearance, discs_at

MAX_OBSTACLES = 64  # SimTruth.obstacles bound


def obstacle_poses(world: World, t_s: float) -> tuple[ObstaclePose, ...]:
    """Walls, boxes and movers at ``t_s`` as centre and enclosing radius."""
    out = [
        ObstaclePose(
            kind="wall",
            x_m=(w.x0_m + w.x1_m) / 2,
            y_m=(w.y0_m + w.y1_m) / 2,
            radius_m=((w.x1_m - w.x0_m) ** 2 + (w.y1_m - w.y0_m) ** 2) ** 0.5 / 2,
        )
        for w in world.walls
    ]
    out += [
        ObstaclePose(
            kind="box",
            x_m=b.x_m,
            y_m=b.y_m,
            radius_m=((b.width_m / 2) ** 2 + (b.depth_m / 2) ** 2) ** 0.5,
        )
        for b in world.boxes
    ]
    out += [
        ObstaclePose(kind="mover", x_m=d.x_m, y_m=d.y_m, radius_m=d.radius_m)
        for d in discs_at(world, t_s)
    ]
    return tuple(out[:MAX_OBSTACLES])


def truth_message(
    truth: Truth,
    header: Header,
    *,
    world: World,
    segments: tuple[Segment, ...],
    footprint: Footprint,
    last_command_age_s: float | None,
    commands_received: int,
) -> SimTruth:
    """``truth`` as the wire message; ``last_command_age_s`` None before any command."""
    r = truth.robot
    gap = clearance(r.pose, footprint, segments, discs_at(world, truth.world_t_s))
    return SimTruth(
        header=header,
        x_m=r.pose.x_m,
        y_m=r.pose.y_m,
        heading_rad=r.pose.heading_rad,
        left_wheel_mps=r.left_mps,
        right_wheel_mps=r.right_mps,
        lift_position_m=r.lift_m,
        arm_position_m=r.arm_m,
        outriggers_deployed=r.outrigger == "deployed",
        watchdog_tripped=truth.watchdog_tripped,
        collisions=truth.collision_count,
        in_collision=bool(truth.contacts),
        nearest_obstacle_m=gap,
        last_command_age_s=last_command_age_s,
        commands_received=commands_received,
        obstacles=obstacle_poses(world, truth.world_t_s),
    )
