"""Campaign sessions through the simulated follower, offline in simulated time (issue 8, ``--sim``).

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
    - burst effects: whether a misoperation burst reached the actuators in its scoring
      window (burst start to 1 s after its end, as in ``metrics``): during intended arm work
      the outriggers commanded up or the wheels starting to turn; while moving, the
      outriggers commanded down or the arm or lift starting to move.

Pure: no clock, no I/O; the simulator's sensor noise comes from a generator seeded with the
session's seed, so a session gives the same figures every run.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from services.gateway import obstacle as ob
from services.gateway.protocol import (
    CommandFlags,
    Decoder,
    MotionFrame,
    Outrigger,
    TelemetryFrame,
    encode,
)
from services.intention.behavior_map import BEHAVIORS, MOVE, OPERATE_ARM, Behavior
from services.intention.estimator import EstimatorInputs, LiveEstimator
from services.intention.params import EstimatorParams
from services.motion import generator as gen
from services.quality.campaign import Burst, ObstacleRun, Session
from services.quality.metrics import SETTLE_S
from services.scenario import Mover, Pose, Wall, World
from services.sim_follower.simulator import SimParams, Simulator
from services.sim_follower.world import Disc, Pose2D, clearance, discs_at, static_segments

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
CodeArray = npt.NDArray[np.uint8]

_NS_PER_S = 1_000_000_000
_OUTRIGGER = {"retract": Outrigger.RETRACT, "deploy": Outrigger.DEPLOY}
_DEPLOYED_REPORT = 2  # TELEMETRY outrigger state "deployed" (reference/hardware.md)
# Behaviors handed on when avoid is disabled: each avoid variant as its driving behavior.
_NO_AVOID = {"avoid_during_movement": "move", "avoid_during_arm_operation": "operate_arm"}
_MOVING_EPS = 1e-6  # [m/s]: below this an axis counts as standing
OFF_AXIS_MARGIN_M = 0.10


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
    """

    behavior: tuple[Behavior, ...]
    step_s: float
    left_mps: FloatArray
    right_mps: FloatArray
    arm_mps: FloatArray
    lift_mps: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    deploy_commanded: BoolArray
    contact: BoolArray
    clearance_m: FloatArray
    run_index: npt.NDArray[np.int64]
    sensed_m: FloatArray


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
    """Whether one burst reached the actuators (see the module docstring)."""

    intention: int
    kind: str
    length_s: float
    outriggers: bool
    started_axes: bool

    @property
    def reached(self) -> bool:
        """The burst changed what the follower's actuators did."""
        return self.outriggers or self.started_axes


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

    def reached(self, intention: int | None = None) -> tuple[int, int]:
        """(bursts that reached the actuators, bursts), optionally of one intention."""
        chosen = [b for b in self.bursts if intention is None or b.intention == intention]
        return sum(b.reached for b in chosen), len(chosen)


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
        loop.deployed = t.outrigger == _DEPLOYED_REPORT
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


def _command(loop: _Loop, session: Session, k: int, now_ns: int, p: gen.MotionParams) -> bool:
    """One generator step and its MOTION bytes; returns whether deploy is commanded."""
    x = session.inputs
    force = gen.ForceView(float(x.fx_n[k]), float(x.fy_n[k]), float(x.fz_n[k]), now_ns)
    loop.state, sp = gen.step(
        loop.state, loop.estimate, force, loop.obstacles, now_ns, p, loop.deployed
    )
    flags = CommandFlags.EMERGENCY_STOP if sp.estimate_stale or sp.ttc_stop else 0
    frame = MotionFrame(
        sp.left_mps * 1000,
        sp.right_mps * 1000,
        sp.lift_mps * 1000,
        sp.arm_mps * 1000,
        _OUTRIGGER[sp.outrigger],
        CommandFlags(flags),
    )
    loop.rx = encode(frame, loop.seq)
    loop.seq = (loop.seq + 1) % 65536
    return sp.outrigger == "deploy"


def _runs_by_sample(session: Session) -> npt.NDArray[np.int64]:
    index = np.full(len(session), -1, dtype=np.int64)
    for i, run in enumerate(session.obstacles):
        index[run.start : run.end] = i
    return index


def run_session(
    session: Session, params: EstimatorParams, config: ClosedLoopConfig | None = None
) -> Trace:
    """Drive the simulated follower through one session with estimator ``params``."""
    cfg = config or ClosedLoopConfig()
    per = cfg.steps_per_sample(session.period_s)
    step_ns = round(_NS_PER_S / cfg.world_hz)
    n = len(session) * per
    sim = Simulator(World(), cfg.sim, np.random.default_rng(session.seed), start_ns=0)
    loop = _Loop(sim, LiveEstimator(params))
    sim.connect(0)
    run_of = _runs_by_sample(session)
    out = {k: np.zeros(n) for k in ("left", "right", "arm", "lift", "x", "y")}
    gap, sensed = np.full(n, math.nan), np.full(n, math.nan)
    deploy, touching = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    behaviors: list[Behavior] = []
    current = -1
    for j in range(n):
        now_ns, k = j * step_ns, j // per
        if run_of[k] != current:
            current = int(run_of[k])
            empty = World()
            world = (
                empty
                if current < 0
                else place_obstacle(session, session.obstacles[current], sim.robot.pose, cfg)
            )
            _set_world(sim, world)
        elif current >= 0 and session.obstacles[current].kind == "moving":
            speed = float(session.inputs.velocity_mps[session.obstacles[current].start])
            sim.world = walk_person(sim.world, sim.robot.pose, speed, step_ns / _NS_PER_S, cfg)
        _telemetry(loop, now_ns, cfg)
        if j % per == 0:
            behaviors.append(_estimate(loop, session, k, now_ns, cfg.avoid))
        deploy[j] = _command(loop, session, k, now_ns, cfg.motion)
        robot = sim.robot
        out["left"][j], out["right"][j] = robot.left_mps, robot.right_mps
        out["arm"][j], out["lift"][j] = robot.arm_mps, robot.lift_mps
        out["x"][j], out["y"][j] = robot.pose.x_m, robot.pose.y_m
        touching[j] = bool(sim.contacts)
        sensed[j] = _nearest_m(loop.obstacles)
        if current >= 0:
            found = clearance(
                robot.pose,
                cfg.sim.robot.footprint,
                sim.segments,
                discs_at(sim.world, 0.0),  # the person stands still between steps
            )
            gap[j] = math.nan if found is None else found
    return Trace(
        tuple(behaviors),
        step_ns / _NS_PER_S,
        out["left"],
        out["right"],
        out["arm"],
        out["lift"],
        out["x"],
        out["y"],
        deploy,
        touching,
        gap,
        np.repeat(run_of, per),
        sensed,
    )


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


def _started(speed: FloatArray) -> bool:
    """An axis that stood at some step and moved at the next."""
    moving = np.abs(speed) > _MOVING_EPS
    return bool((moving[1:] & ~moving[:-1]).any())


def burst_effect(session: Session, trace: Trace, burst: Burst, per: int) -> BurstEffect:
    """What one burst did to the actuators in its scoring window (see the module docstring)."""
    lo = burst.start * per
    hi = min((burst.end + round(SETTLE_S / session.period_s)) * per, trace.contact.shape[0])
    deploy = trace.deploy_commanded[max(lo - 1, 0) : hi]
    if burst.intention == OPERATE_ARM:
        outriggers = bool((deploy[:-1] & ~deploy[1:]).any())  # deploy -> retract
        started = _started(trace.left_mps[lo:hi]) or _started(trace.right_mps[lo:hi])
    else:
        outriggers = bool((~deploy[:-1] & deploy[1:]).any())  # retract -> deploy
        started = _started(trace.arm_mps[lo:hi]) or _started(trace.lift_mps[lo:hi])
    return BurstEffect(
        burst.intention, burst.kind, burst.length_s(session.period_s), outriggers, started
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


def behavior_codes(trace: Trace) -> CodeArray:
    """The trace's 5 Hz behaviors as codes of ``behavior_map.BEHAVIORS``."""
    codes = {name: i for i, name in enumerate(BEHAVIORS)}
    return np.array([codes[b] for b in trace.behavior], dtype=np.uint8)
