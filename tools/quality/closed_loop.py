"""Campaign sessions through the simulated follower, offline in simulated time (``--sim``).

The loop, per session, with the production core code at every stage:

    session inputs (force, step length; 0.2 s samples, held in between)
      -> LiveEstimator at 5 Hz (the obstacle inputs: the gateway filter's latest estimates)
      -> motion generator at ``world_hz`` (behavior, corrected risk, held force, obstacles)
      -> MOTION bytes (gateway protocol codec) -> Simulator (firmware, body, world)
      -> TELEMETRY bytes -> decoder -> gateway obstacle filter -> estimator and generator.

The world is stepped at 50 Hz (not the firmware's 100 Hz): a 20 ms step is what keeps a
40-session campaign within minutes on one core; the generator runs at the same rate and
TELEMETRY (30 Hz in the firmware) goes out at every step on which it is due (25 Hz here).

The world (an open floor; one obstacle at a time)
    A campaign obstacle run [start, end) becomes a body in the world at its start sample,
    placed relative to the follower as it is then, and removed at its end sample:

    - ``fixed``: a 0.40 m square box whose near face is the run's starting distance ahead of
      the front sensor, on the arc the follower will drive (forward speed and turn rate from
      the run's mean grip force through the generator's own dead band and gains), its face
      square to the arc; the follower drives into it unless something stops it;
    - ``moving``: a walking person (a 0.25 m disc) at the same place, walking straight at the
      follower at the run's speed (0.3-0.6 m/s) and stopping once 0.30 m from its footprint
      (people do not walk into robots; what closes the last 0.30 m is the follower).

    Arm-work runs have the follower standing, so their obstacles are straight ahead.

Figures (``SimScore``)
    - collision: a contact between the footprint and an obstacle beginning (the simulator's
      contact test); counted per obstacle run;
    - near miss: an obstacle run whose minimum clearance (footprint to obstacle) fell below
      ``near_miss_m`` = 0.10 m without any contact;
    - off axis: a collision or near miss at whose moment (the step before the first contact,
      else the step of the minimum clearance) the nearest of the four filtered ToF distances
      exceeded the clearance by more than ``OFF_AXIS_MARGIN_M`` = 0.10 m, or no sensor saw
      anything: the footprint met the obstacle away from where the sensors look (typically
      a front corner of a turning follower; the sensors sit at the middles of the sides);
    - burst effects: what a misoperation burst physically did in its scoring window (burst
      start to 1 s after its end, as in ``metrics``), from the simulated body's truth, not
      from commands: metres driven (path length of the body), degrees turned (absolute
      heading change), millimetres of arm and of lift travel (absolute), and outrigger
      travel away from where the intention wants them, in strokes (1 = a full retract or
      deploy, 1 s in the body): raised during arm work, lowered while moving. Motion carried
      into the window is not the burst's (a burst may begin 1 s after a genuine change, the
      follower still finishing it): unintended wheels, arm and lift count from the first
      step they stand (the operator's own axes count in full). Only the axes the operator
      is not working are the burst's effect: during intended arm work driving, turning and
      the outriggers; while moving, arm, lift and the outriggers. A burst has a physical
      effect when one of those exceeds its ``EFFECT_THRESHOLDS`` entry (see there for why
      those values).

Pure: no clock, no I/O; the simulator's sensor noise comes from a generator seeded with the
session's seed, so a session gives the same figures every run (and in any process:
``score_methods_sim`` may spread methods over worker processes).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from schemas.messages import Behavior
from services.gateway import obstacle as ob
from services.gateway.command import motion_frame
from services.gateway.protocol import Decoder, OutriggerState, TelemetryFrame, encode, next_seq
from services.intention.behavior_map import BEHAVIORS, MOVE, OPERATE_ARM
from services.intention.estimator import EstimatorInputs, LiveEstimator
from services.intention.params import EstimatorParams
from services.motion import generator as gen
from services.scenario import Mover, Pose, Wall, World
from services.sim_follower.simulator import SimParams, Simulator
from services.sim_follower.world import Disc, Pose2D, clearance, discs_at, static_segments
from tools.quality.campaign import Burst, ObstacleRun, Session
from tools.quality.metrics import SETTLE_S

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
CodeArray = npt.NDArray[np.uint8]

_NS_PER_S = 1_000_000_000
# Behaviors handed on when avoid is disabled: each avoid variant as its driving behavior.
_NO_AVOID = {
    Behavior.AVOID_DURING_MOVEMENT: Behavior.MOVE,
    Behavior.AVOID_DURING_ARM_OPERATION: Behavior.OPERATE_ARM,
}
_MOVING_EPS = 1e-6  # [m/s]: below this an axis counts as standing
OFF_AXIS_MARGIN_M = 0.10
# What a burst physically did (``BurstEffect``), in these units.
QUANTITIES = ("driven_m", "turned_deg", "arm_mm", "lift_mm", "outrigger_strokes")
# Above these a quantity counts as an effect. The simulated body has no noise and an axis
# stands unless commanded: a window without misoperation gives exactly 0. For wheels, arm
# and lift the threshold is about half of what the shortest flip, one 0.2 s estimator
# sample, does through the generator's acceleration limits from rest (up, then down):
# wheels 0.5 m/s^2 -> 0.02 m, turning 2 rad/s^2 -> 4.6 deg, arm and lift 0.1 m/s^2 -> 4 mm;
# round-off and a stray 20 ms world step (0.1 mm) stay far below. Outriggers: any motion
# off the intended end (one world step is 0.02 stroke), since the follower then reports
# them as moving and the generator's interlocks treat that as not deployed / not retracted.
EFFECT_THRESHOLDS = {
    "driven_m": 0.01,
    "turned_deg": 2.0,
    "arm_mm": 2.0,
    "lift_mm": 2.0,
    "outrigger_strokes": 0.01,
}
# The axes the operator is not working, per intended behavior: their motion is the effect.
UNINTENDED = {
    OPERATE_ARM: ("driven_m", "turned_deg", "outrigger_strokes"),
    MOVE: ("arm_mm", "lift_mm", "outrigger_strokes"),
}


class ClosedLoopError(ValueError):
    """Base of the errors of this module."""


class LoopConfigError(ClosedLoopError):
    """A closed-loop configuration that cannot be run."""


@dataclass(frozen=True, slots=True)
class ClosedLoopConfig:
    """How the loop is run; the defaults are the documented ``--sim`` campaign.

    ``avoid=False`` hands avoid_* behaviors to the generator as move / operate_arm (the
    estimator still computes them), to show what the avoid behaviors are worth.
    """

    world_hz: float = 50.0
    motion: gen.MotionParams = field(default_factory=gen.MotionParams)
    sim: SimParams = field(default_factory=SimParams)
    obstacle: ob.ObstacleParams = field(default_factory=ob.ObstacleParams)
    avoid: bool = True
    near_miss_m: float = 0.10
    box_size_m: float = 0.40
    person_radius_m: float = 0.25
    person_standoff_m: float = 0.30

    def steps_per_sample(self, period_s: float) -> int:
        """World steps per estimator sample; the sample period must be a whole number."""
        ratio = period_s * self.world_hz
        if self.world_hz <= 0 or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise LoopConfigError(
                f"world_hz={self.world_hz} must divide the sample period {period_s} s"
            )
        return round(ratio)


@dataclass(frozen=True, slots=True)
class Trace:
    """One session through the loop: 5 Hz estimates and per world step truth.

    Per-step arrays have ``len(session) * steps_per_sample`` entries, step ``j`` at
    ``j / world_hz`` s. ``clearance_m`` is NaN where no obstacle is in the world;
    ``run_index`` is the obstacle run in the world (-1: none); ``sensed_m`` the nearest of
    the gateway filter's four distances as the generator last saw them (NaN: none in range).
    The body's truth at step ``j`` is as the step begins (before its command acts): pose
    ``x_m``, ``y_m``, ``heading_rad``; ``arm_m`` and ``lift_m`` positions; ``outrigger`` the
    outriggers' position fraction (0 retracted, 1 deployed).
    """

    behavior: tuple[Behavior, ...]
    step_s: float
    left_mps: FloatArray
    right_mps: FloatArray
    arm_mps: FloatArray
    lift_mps: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    contact: BoolArray
    clearance_m: FloatArray
    run_index: npt.NDArray[np.int64]
    sensed_m: FloatArray
    heading_rad: FloatArray
    arm_m: FloatArray
    lift_m: FloatArray
    outrigger: FloatArray


@dataclass(frozen=True, slots=True)
class ObstacleOutcome:
    """One obstacle run as met by the follower."""

    kind: str
    collisions: int
    min_clearance_m: float | None
    near_miss_m: float
    sensed_m: float | None = None

    @property
    def near_miss(self) -> bool:
        """Closer than ``near_miss_m`` without a contact."""
        m = self.min_clearance_m
        return self.collisions == 0 and m is not None and m < self.near_miss_m

    @property
    def off_axis(self) -> bool:
        """A collision or near miss away from the sensors' axes (see the module docstring)."""
        if not (self.collisions or self.near_miss) or self.min_clearance_m is None:
            return False
        return self.sensed_m is None or self.sensed_m > self.min_clearance_m + OFF_AXIS_MARGIN_M


@dataclass(frozen=True, slots=True)
class BurstEffect:
    """What one burst physically did in its scoring window (see the module docstring)."""

    intention: int
    kind: str
    length_s: float
    driven_m: float
    turned_deg: float
    arm_mm: float
    lift_mm: float
    outrigger_strokes: float

    def quantity(self, name: str) -> float:
        """One of ``QUANTITIES`` by name."""
        value: float = getattr(self, name)
        return value

    def effects(self) -> tuple[str, ...]:
        """The unintended quantities above their ``EFFECT_THRESHOLDS``."""
        names = UNINTENDED.get(self.intention, QUANTITIES)
        return tuple(n for n in names if self.quantity(n) > EFFECT_THRESHOLDS[n])

    @property
    def physical(self) -> bool:
        """The burst moved an axis the operator was not working."""
        return bool(self.effects())


@dataclass(frozen=True, slots=True)
class Summary:
    """Median, 90th percentile and maximum of one quantity over bursts."""

    median: float
    p90: float
    max: float


@dataclass(slots=True)
class SimScore:
    """Closed-loop figures of one method, accumulated over sessions."""

    sessions: int = 0
    sim_s: float = 0.0
    obstacles: list[ObstacleOutcome] = field(default_factory=list)
    bursts: list[BurstEffect] = field(default_factory=list)

    def extend(self, other: SimScore) -> None:
        """Add another score's events to this one."""
        self.sessions += other.sessions
        self.sim_s += other.sim_s
        self.obstacles.extend(other.obstacles)
        self.bursts.extend(other.bursts)

    def collisions(self) -> int:
        """Contacts begun, over all runs."""
        return sum(o.collisions for o in self.obstacles)

    def runs_with_collision(self) -> int:
        """Obstacle runs with at least one contact."""
        return sum(o.collisions > 0 for o in self.obstacles)

    def near_misses(self) -> int:
        """Obstacle runs closer than the near-miss clearance without contact."""
        return sum(o.near_miss for o in self.obstacles)

    def off_axis(self) -> int:
        """Runs with a collision or near miss away from the sensors' axes."""
        return sum(o.off_axis for o in self.obstacles)

    def median_clearance_m(self) -> float:
        """Median over runs of the minimum clearance [m]; NaN when none was measured."""
        values = [o.min_clearance_m for o in self.obstacles if o.min_clearance_m is not None]
        return float(np.median(values)) if values else math.nan

    def bursts_of(self, intention: int | None = None) -> list[BurstEffect]:
        """The bursts, optionally only those of one intention."""
        return [b for b in self.bursts if intention is None or b.intention == intention]

    def with_effect(self, intention: int | None = None) -> tuple[int, int]:
        """(bursts with a physical effect, bursts), optionally of one intention."""
        chosen = self.bursts_of(intention)
        return sum(b.physical for b in chosen), len(chosen)

    def effect_quantiles(self, quantity: str, intention: int | None = None) -> Summary:
        """Median, p90 and max of ``quantity`` over the bursts (NaN when there are none)."""
        values = np.array([b.quantity(quantity) for b in self.bursts_of(intention)])
        if values.shape[0] == 0:
            return Summary(math.nan, math.nan, math.nan)
        median, p90 = np.quantile(values, (0.5, 0.9), method="inverted_cdf")
        return Summary(float(median), float(p90), float(values.max()))


def arc_pose(pose: Pose2D, curvature_per_m: float, length_m: float) -> Pose2D:
    """The pose after driving ``length_m`` along a circle of ``curvature_per_m`` (0: straight)."""
    h = pose.heading_rad
    if abs(curvature_per_m) < 1e-9:
        return Pose2D(pose.x_m + length_m * math.cos(h), pose.y_m + length_m * math.sin(h), h)
    h1 = h + curvature_per_m * length_m
    return Pose2D(
        pose.x_m + (math.sin(h1) - math.sin(h)) / curvature_per_m,
        pose.y_m - (math.cos(h1) - math.cos(h)) / curvature_per_m,
        h1,
    )


def _curvature(session: Session, run: ObstacleRun, p: gen.MotionParams) -> float:
    """Curvature [1/m] the follower will drive in the run, from its mean grip force."""
    if session.intention[run.start] != MOVE:
        return 0.0
    fx = float(np.mean(session.inputs.fx_n[run.start : run.end]))
    fy = float(np.mean(session.inputs.fy_n[run.start : run.end]))
    v = gen.shape_force(fx, p.dead_band_n, p.forward_gain_mps_per_n, p.max_forward_mps)
    w = gen.shape_force(fy, p.dead_band_n, p.turn_gain_radps_per_n, p.max_turn_radps)
    return 0.0 if v <= 0.0 else w / v


def box_walls(centre: Pose2D, size_m: float) -> tuple[Wall, ...]:
    """The four edges of a square box centred on ``centre``, turned to its heading."""
    c, s = math.cos(centre.heading_rad), math.sin(centre.heading_rad)
    h = size_m / 2.0
    local = ((-h, -h), (h, -h), (h, h), (-h, h))
    pts = [(centre.x_m + c * lx - s * ly, centre.y_m + s * lx + c * ly) for lx, ly in local]
    return tuple(
        Wall(x0_m=pts[k][0], y0_m=pts[k][1], x1_m=pts[(k + 1) % 4][0], y1_m=pts[(k + 1) % 4][1])
        for k in range(4)
    )


def place_obstacle(
    session: Session, run: ObstacleRun, robot: Pose2D, config: ClosedLoopConfig
) -> World:
    """The world for ``run``, as it begins with the follower at ``robot``."""
    distance_m = float(session.inputs.distance_m[run.start])
    front_m = config.sim.robot.depth_m / 2.0
    curvature = _curvature(session, run, config.motion)
    if run.kind == "fixed":
        centre = arc_pose(robot, curvature, front_m + distance_m + config.box_size_m / 2.0)
        return World(robot_start=_pose(robot), walls=box_walls(centre, config.box_size_m))
    at = arc_pose(robot, curvature, front_m + distance_m + config.person_radius_m)
    person = Mover(x_m=at.x_m, y_m=at.y_m, radius_m=config.person_radius_m)
    return World(robot_start=_pose(robot), movers=(person,))


def _pose(pose: Pose2D) -> Pose:
    return Pose(x_m=pose.x_m, y_m=pose.y_m, heading_rad=pose.heading_rad)


def walk_person(
    world: World, robot: Pose2D, speed_mps: float, dt_s: float, config: ClosedLoopConfig
) -> World:
    """The person one step on, straight at the follower, halting at the standoff clearance."""
    person = world.movers[0]
    disc = Disc(person.x_m, person.y_m, person.radius_m, "mover:0")
    gap = clearance(robot, config.sim.robot.footprint, (), (disc,))
    if gap is None or gap <= config.person_standoff_m:
        return world
    dx, dy = robot.x_m - person.x_m, robot.y_m - person.y_m
    norm = math.hypot(dx, dy)
    stride = min(speed_mps * dt_s, gap - config.person_standoff_m)
    moved = person.model_copy(
        update={"x_m": person.x_m + stride * dx / norm, "y_m": person.y_m + stride * dy / norm}
    )
    return world.model_copy(update={"movers": (moved,)})


@dataclass(slots=True)
class _Loop:
    """The mutable state of one session's run (kept in one place, local to ``run_session``)."""

    sim: Simulator
    estimator: LiveEstimator
    decoder: Decoder = field(default_factory=Decoder)
    tracker: ob.ObstacleTracker = field(default_factory=ob.ObstacleTracker)
    state: gen.GeneratorState = field(default_factory=gen.GeneratorState)
    obstacles: gen.ObstaclesView | None = None
    deployed: bool | None = None
    estimate: gen.EstimateView | None = None
    rx: bytes = b""
    seq: int = 0


def _set_world(sim: Simulator, world: World) -> None:
    # The simulator takes its world at construction; a campaign run changes it mid-session.
    sim.world = world
    sim.segments = static_segments(world)


def _telemetry(loop: _Loop, now_ns: int, config: ClosedLoopConfig) -> None:
    for decoded in loop.decoder.feed(loop.sim.advance(loop.rx, now_ns)):
        if not isinstance(decoded.frame, TelemetryFrame):
            continue
        t = decoded.frame
        loop.tracker, estimates = ob.update(
            loop.tracker, t.ranges_mm, t.range_status, t.uptime_ms, config.obstacle
        )
        loop.obstacles = gen.ObstaclesView(
            tuple(
                gen.SensorObstacle(e.position, e.distance_m, e.approach_velocity_mps)  # type: ignore[arg-type]
                for e in estimates
            ),
            now_ns,
        )
        loop.deployed = t.outrigger is OutriggerState.DEPLOYED
    loop.rx = b""


def _estimate(loop: _Loop, session: Session, k: int, now_ns: int, avoid: bool) -> Behavior:
    x = session.inputs
    sensors = () if loop.obstacles is None else loop.obstacles.sensors
    inputs = EstimatorInputs(
        float(x.fx_n[k]),
        float(x.fy_n[k]),
        float(x.fz_n[k]),
        float(x.step_length_mm[k]),
        tuple((s.distance_m, s.approach_velocity_mps) for s in sensors),
    )
    result = loop.estimator.step(inputs, now_ns)
    behavior = result.behavior if avoid else _NO_AVOID.get(result.behavior, result.behavior)
    risk = result.risk_corrected if math.isfinite(result.risk_corrected) else 0.0
    loop.estimate = gen.EstimateView(behavior, risk, now_ns)
    return result.behavior


def _command(loop: _Loop, session: Session, k: int, now_ns: int, p: gen.MotionParams) -> None:
    """One generator step and its MOTION bytes."""
    x = session.inputs
    force = gen.ForceView(float(x.fx_n[k]), float(x.fy_n[k]), float(x.fz_n[k]), now_ns)
    loop.state, sp = gen.step(
        loop.state, loop.estimate, force, loop.obstacles, now_ns, p, loop.deployed
    )
    frame = motion_frame(
        sp.left_mps, sp.right_mps, sp.lift_mps, sp.arm_mps, sp.outrigger, sp.emergency_stop
    )
    loop.rx = encode(frame, loop.seq)
    loop.seq = next_seq(loop.seq)


def _runs_by_sample(session: Session) -> npt.NDArray[np.int64]:
    index = np.full(len(session), -1, dtype=np.int64)
    for i, run in enumerate(session.obstacles):
        index[run.start : run.end] = i
    return index


_AXES = ("left", "right", "arm", "lift", "x", "y", "heading", "arm_m", "lift_m", "outrigger")


@dataclass(slots=True)
class _Steps:
    """The per world step truth of one session, filled in step by step."""

    n: int
    axes: dict[str, FloatArray] = field(init=False)
    gap: FloatArray = field(init=False)
    sensed: FloatArray = field(init=False)
    touching: BoolArray = field(init=False)

    def __post_init__(self) -> None:
        self.axes = {k: np.zeros(self.n) for k in _AXES}
        self.gap, self.sensed = np.full(self.n, math.nan), np.full(self.n, math.nan)
        self.touching = np.zeros(self.n, dtype=bool)

    def take(self, j: int, loop: _Loop, in_run: bool, cfg: ClosedLoopConfig) -> None:
        """Step ``j``'s robot, contacts, sensed distance and (in a run) clearance."""
        sim, robot = loop.sim, loop.sim.robot
        self.axes["left"][j], self.axes["right"][j] = robot.left_mps, robot.right_mps
        self.axes["arm"][j], self.axes["lift"][j] = robot.arm_mps, robot.lift_mps
        self.axes["x"][j], self.axes["y"][j] = robot.pose.x_m, robot.pose.y_m
        self.axes["heading"][j], self.axes["outrigger"][j] = (
            robot.pose.heading_rad,
            robot.outrigger_fraction,
        )
        self.axes["arm_m"][j], self.axes["lift_m"][j] = robot.arm_m, robot.lift_m
        self.touching[j] = bool(sim.contacts)
        self.sensed[j] = _nearest_m(loop.obstacles)
        if in_run:
            # The person stands still between steps.
            discs = discs_at(sim.world, 0.0)
            found = clearance(robot.pose, cfg.sim.robot.footprint, sim.segments, discs)
            self.gap[j] = math.nan if found is None else found

    def trace(
        self, behaviors: list[Behavior], step_s: float, run_index: npt.NDArray[np.int64]
    ) -> Trace:
        a = self.axes
        return Trace(
            tuple(behaviors),
            step_s,
            a["left"],
            a["right"],
            a["arm"],
            a["lift"],
            a["x"],
            a["y"],
            self.touching,
            self.gap,
            run_index,
            self.sensed,
            a["heading"],
            a["arm_m"],
            a["lift_m"],
            a["outrigger"],
        )


def _update_world(
    sim: Simulator, session: Session, run: int, entered: bool, dt_s: float, cfg: ClosedLoopConfig
) -> None:
    """A run just ``entered`` gets its world (none: an empty one); a moving obstacle walks."""
    if entered:
        obstacle = session.obstacles[run] if run >= 0 else None
        world = (
            World() if obstacle is None else place_obstacle(session, obstacle, sim.robot.pose, cfg)
        )
        _set_world(sim, world)
    elif run >= 0 and session.obstacles[run].kind == "moving":
        speed = float(session.inputs.velocity_mps[session.obstacles[run].start])
        sim.world = walk_person(sim.world, sim.robot.pose, speed, dt_s, cfg)


def run_session(
    session: Session, params: EstimatorParams, config: ClosedLoopConfig | None = None
) -> Trace:
    """Drive the simulated follower through one session with estimator ``params``."""
    cfg = config or ClosedLoopConfig()
    per = cfg.steps_per_sample(session.period_s)
    step_ns = round(_NS_PER_S / cfg.world_hz)
    sim = Simulator(World(), cfg.sim, np.random.default_rng(session.seed), start_ns=0)
    loop = _Loop(sim, LiveEstimator(params))
    sim.connect(0)
    run_of = _runs_by_sample(session)
    steps = _Steps(len(session) * per)
    behaviors: list[Behavior] = []
    current = -1
    for j in range(steps.n):
        now_ns, k = j * step_ns, j // per
        entered, current = run_of[k] != current, int(run_of[k])
        _update_world(sim, session, current, entered, step_ns / _NS_PER_S, cfg)
        _telemetry(loop, now_ns, cfg)
        if j % per == 0:
            behaviors.append(_estimate(loop, session, k, now_ns, cfg.avoid))
        _command(loop, session, k, now_ns, cfg.motion)
        steps.take(j, loop, current >= 0, cfg)
    return steps.trace(behaviors, step_ns / _NS_PER_S, np.repeat(run_of, per))


def _nearest_m(obstacles: gen.ObstaclesView | None) -> float:
    if obstacles is None:
        return math.nan
    found = [s.distance_m for s in obstacles.sensors if s.distance_m is not None]
    return min(found) if found else math.nan


def obstacle_outcomes(session: Session, trace: Trace, near_miss_m: float) -> list[ObstacleOutcome]:
    """Collisions and minimum clearance per obstacle run of the session."""
    outcomes = []
    for i, run in enumerate(session.obstacles):
        mine = trace.run_index == i
        touching = trace.contact & mine
        began = int(np.count_nonzero(touching[1:] & ~touching[:-1])) + int(touching[0])
        gaps = np.where(mine, trace.clearance_m, np.nan)
        if not np.isfinite(gaps).any():
            outcomes.append(ObstacleOutcome(run.kind, began, None, near_miss_m))
            continue
        # The step before the first contact: once inside, a sensor looks past the near face.
        moment = max(int(np.argmax(touching)) - 1, 0) if began else int(np.nanargmin(gaps))
        sensed = float(trace.sensed_m[moment])
        outcomes.append(
            ObstacleOutcome(
                run.kind,
                began,
                float(np.nanmin(gaps)),
                near_miss_m,
                sensed if math.isfinite(sensed) else None,
            )
        )
    return outcomes


def _at_rest(*speeds: FloatArray) -> int:
    """The first step at which every one of the axes stands (their length: never)."""
    moving = np.zeros(speeds[0].shape[0], dtype=bool)
    for speed in speeds:
        moving |= np.abs(speed) > _MOVING_EPS
    return int(np.argmin(moving)) if not moving.all() else moving.shape[0]


def _travel(positions: FloatArray) -> float:
    """Absolute travel along one axis: the sum of the step-to-step changes."""
    return float(np.abs(np.diff(positions)).sum())


def _outrigger_strokes(fraction: FloatArray, intention: int) -> float:
    """Outrigger travel away from where ``intention`` wants them (else all of it)."""
    change = np.diff(fraction)
    if intention == OPERATE_ARM:
        return float(np.clip(-change, 0.0, None).sum())  # raised during arm work
    if intention == MOVE:
        return float(np.clip(change, 0.0, None).sum())  # lowered while moving
    return float(np.abs(change).sum())


def burst_effect(session: Session, trace: Trace, burst: Burst, per: int) -> BurstEffect:
    """What one burst physically did in its scoring window (see the module docstring)."""
    lo = burst.start * per
    # The commands of steps [lo, end) act up to the body's state at step ``end``.
    end = (burst.end + round(SETTLE_S / session.period_s)) * per
    hi = min(end + 1, trace.x_m.shape[0])
    # Motion carried into the window (the follower still finishing the genuine change) is
    # not the burst's: unintended wheels, arm and lift count from the first step they stand.
    unintended = UNINTENDED.get(burst.intention, QUANTITIES)

    def since_rest(quantity: str, *speeds: FloatArray) -> int:
        return lo + _at_rest(*(v[lo:hi] for v in speeds)) if quantity in unintended else lo

    wheels = since_rest("driven_m", trace.left_mps, trace.right_mps)
    arm = since_rest("arm_mm", trace.arm_mps)
    lift = since_rest("lift_mm", trace.lift_mps)
    x, y = trace.x_m[wheels:hi], trace.y_m[wheels:hi]
    turns = np.remainder(np.diff(trace.heading_rad[wheels:hi]) + math.pi, math.tau) - math.pi
    return BurstEffect(
        burst.intention,
        burst.kind,
        burst.length_s(session.period_s),
        driven_m=float(np.hypot(np.diff(x), np.diff(y)).sum()),
        turned_deg=math.degrees(float(np.abs(turns).sum())),
        arm_mm=1000.0 * _travel(trace.arm_m[arm:hi]),
        lift_mm=1000.0 * _travel(trace.lift_m[lift:hi]),
        outrigger_strokes=_outrigger_strokes(trace.outrigger[lo:hi], burst.intention),
    )


def score_session_sim(session: Session, trace: Trace, config: ClosedLoopConfig) -> SimScore:
    """The closed-loop figures of one session's trace."""
    per = config.steps_per_sample(session.period_s)
    return SimScore(
        sessions=1,
        sim_s=len(session) * session.period_s,
        obstacles=obstacle_outcomes(session, trace, config.near_miss_m),
        bursts=[burst_effect(session, trace, b, per) for b in session.bursts],
    )


def score_method_sim(
    params: EstimatorParams, sessions: Iterable[Session], config: ClosedLoopConfig | None = None
) -> SimScore:
    """Every session through the loop with estimator ``params``, scored and summed."""
    cfg = config or ClosedLoopConfig()
    total = SimScore()
    for session in sessions:
        total.extend(score_session_sim(session, run_session(session, params, cfg), cfg))
    return total


def _score_task(task: tuple[EstimatorParams, Sequence[Session], ClosedLoopConfig]) -> SimScore:
    return score_method_sim(*task)


def score_methods_sim(
    tasks: Sequence[tuple[EstimatorParams, Sequence[Session]]],
    config: ClosedLoopConfig | None = None,
    workers: int = 1,
) -> list[SimScore]:
    """:func:`score_method_sim` of every (params, sessions) task, in the order given.

    With ``workers`` > 1 the tasks run in that many processes: the same figures, since every
    session's run is pure and seeded.
    """
    cfg = config or ClosedLoopConfig()
    jobs = [(params, sessions, cfg) for params, sessions in tasks]
    if workers <= 1 or len(jobs) <= 1:
        return [_score_task(job) for job in jobs]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        return list(pool.map(_score_task, jobs))


def behavior_codes(trace: Trace) -> CodeArray:
    """The trace's 5 Hz behaviors as codes of ``behavior_map.BEHAVIORS``."""
    codes = {name: i for i, name in enumerate(BEHAVIORS)}
    return np.array([codes[b] for b in trace.behavior], dtype=np.uint8)
