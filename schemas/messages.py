"""The wire contract: every message that travels on the bus.

Each model is frozen and rejects unknown fields, so a typo on either side is an error rather
than a silently ignored value. Units are in the field names (``_n`` newtons, ``_nm`` newton
metres, ``_mm``/``_m`` length, ``_mps`` metres per second, ``_ns``/``_s`` time). Floats must be
finite: NaN and infinity are rejected at validation, so they never reach a core. Payloads are
JSON (``Model.model_dump_json()``) with the Zenoh encoding ``application/json;<ModelName>``.

Time stamps are nanoseconds of the Unix epoch taken where the data was measured. All services
of one robot run on hosts whose clocks agree to well under the staleness limits (one host in
the sim, NTP/PTP between the leader PC and the follower on hardware).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema


# The one vocabulary of behaviors: the estimator, the motion generator, the simulators and the
# tools all name them through this enum. Members are ``str``: a member equals its wire name,
# hashes and prints as it. Their order is the behavior map's code order.
class Behavior(StrEnum):
    """The five behaviors of the behavior map (Table 2 of the paper), by their wire names."""

    MOVE = "move"
    AVOID_DURING_MOVEMENT = "avoid_during_movement"
    OPERATE_ARM = "operate_arm"
    AVOID_DURING_ARM_OPERATION = "avoid_during_arm_operation"
    STOP = "stop"


def _behavior_by_name(value: object) -> object:
    # Strict mode takes only a member from Python; a caller's exact wire name ("move") is the
    # same value, so it is looked up here. Anything else (bytes, "Move") is still refused.
    return Behavior(value) if isinstance(value, str) else value


# Exported inline, as a plain string enum in each field (the form the schemas always had, and
# the one the shipped recordings embed), rather than as a shared $defs entry. pydantic gives an
# enum field no title, so the fields below state theirs.
_BEHAVIOR_JSON_SCHEMA = {"enum": [b.value for b in Behavior], "type": "string"}
BehaviorField = Annotated[
    Behavior, BeforeValidator(_behavior_by_name), WithJsonSchema(_BEHAVIOR_JSON_SCHEMA)
]
SensorPosition = Literal["front", "back", "left", "right"]
OutriggerCommand = Literal["retract", "hold", "deploy"]
DeviceState = Literal["starting", "ok", "fault", "reconnecting", "stopped"]

Unit = Annotated[float, Field(ge=-1.0, le=1.0)]
NonNegInt = Annotated[int, Field(ge=0)]
# Nanosecond stamps fit int64 (until 2262); an unbounded one could never go stale.
StampNs = Annotated[int, Field(ge=0, lt=2**63)]


# Said in every exported schema, for what JSON Schema cannot express: its "integer" also
# admits 1.0, but a float cannot carry a nanosecond stamp exactly, so the wire refuses it.
STRICT_COMMENT = (
    "Strict wire: values are never coerced. An integer field takes a JSON integer only "
    "(1.0 and 1e3 are refused); a number field takes a finite JSON number (NaN and Infinity "
    "are refused); strings, booleans and enum values must be exactly of their type."
)


class Message(BaseModel):
    """Base of every wire model: frozen, strict types, no unknown fields, finite floats only.

    ``strict=True`` makes validation what the exported JSON Schema says: no number from a
    string, no boolean from 0/1 or "true", no integer from 1.0.
    """

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        allow_inf_nan=False,
        strict=True,
    )

    @classmethod
    def model_json_schema(cls, *args: Any, **kwargs: Any) -> dict[str, Any]:
        """The pydantic schema with :data:`STRICT_COMMENT` at its top (not in each $def)."""
        return {"$comment": STRICT_COMMENT, **super().model_json_schema(*args, **kwargs)}


class Header(Message):
    """Who produced a message, when, and its place in that publisher's stream."""

    stamp_ns: StampNs = Field(description="Measurement time, Unix epoch [ns]")
    seq: NonNegInt = Field(description="Per-publisher sequence number, from 0, +1 per message")
    source: str = Field(min_length=1, max_length=64, description="Publishing service name")


class SensorStatus(Message):
    """Status bits of the Leptrino data frame (SPEC113 §6.1 byte 18)."""

    calibration_error: bool = Field(default=False, description="Bit 0: ROM calibration error")
    sensor_error: bool = Field(default=False, description="Bit 1: sensor error")
    over_rated_load: bool = Field(default=False, description="Bit 2: load beyond rated range")


class ForceSample(Message):
    """One zeroed 6-axis sample from the grip force sensor."""

    header: Header = Field(description="Stamp, sequence and source")
    fx_n: float = Field(description="Force along x, forward positive [N]")
    fy_n: float = Field(description="Force along y, left positive [N]")
    fz_n: float = Field(description="Force along z, up positive [N]")
    mx_nm: float = Field(description="Moment about x [N·m]")
    my_nm: float = Field(description="Moment about y [N·m]")
    mz_nm: float = Field(description="Moment about z [N·m]")
    status: SensorStatus = Field(default_factory=SensorStatus, description="Sensor status bits")
    valid: bool = Field(description="False when the sensor reports an error: do not estimate")
    samples_averaged: int = Field(default=1, ge=1, description="Raw frames behind this sample")


class StepLength(Message):
    """The operator's step length, from the two toe markers seen by the leader camera."""

    header: Header = Field(description="Stamp (frame capture time), sequence and source")
    step_length_mm: float | None = Field(
        ge=0, description="Distance between marker centroids [mm]; null when not measured"
    )
    markers_found: int = Field(ge=0, le=2, description="Markers detected in the frame (0-2)")
    valid: bool = Field(description="True only when both markers were found")


class RangeReading(Message):
    """One time-of-flight sensor reading as the follower reported it."""

    position: SensorPosition = Field(description="Where the sensor looks")
    range_mm: int = Field(ge=0, le=65535, description="Raw range [mm]; 8190/8191 = out of range")
    range_status: int = Field(ge=0, le=255, description="VL53L0X range status, 0 = valid")
    distance_m: float | None = Field(
        ge=0, description="Valid distance [m], null when out of range or invalid"
    )


class RangeReadings(Message):
    """The follower's four distance sensors at one telemetry instant."""

    header: Header = Field(description="Stamp, sequence and source")
    sensors: tuple[RangeReading, ...] = Field(max_length=8, description="One entry per sensor")


class ObstacleReading(Message):
    """What one distance sensor says about the nearest obstacle in its cone."""

    position: SensorPosition = Field(description="Where the sensor looks")
    distance_m: float | None = Field(ge=0, description="Distance [m]; null = nothing in range")
    approach_velocity_mps: float = Field(
        description="Rate of closing [m/s], positive when the obstacle gets nearer"
    )


class ObstacleState(Message):
    """Per-sensor distance and approach velocity: the estimator's risk inputs."""

    header: Header = Field(description="Stamp, sequence and source")
    sensors: tuple[ObstacleReading, ...] = Field(max_length=8, description="One entry per sensor")


class FollowerState(Message):
    """The follower robot's own report of its actuators and health."""

    header: Header = Field(description="Stamp, sequence and source")
    left_wheel_mps: float = Field(description="Measured left wheel speed [m/s]")
    right_wheel_mps: float = Field(description="Measured right wheel speed [m/s]")
    lift_position_m: float = Field(description="Lift height above its lowest point [m]")
    arm_position_m: float = Field(description="Arm extension beyond retracted [m]")
    outriggers_deployed: bool = Field(description="True when the outriggers are down")
    watchdog_tripped: bool = Field(description="Firmware stopped the motors: no valid command")
    fault_bits: int = Field(ge=0, le=0xFFFF, description="Raw fault bits (docs/protocol.md)")
    faults: tuple[str, ...] = Field(default=(), description="Names of the set fault bits")
    uptime_ms: int = Field(ge=0, description="Follower uptime [ms]")


class DeviceStatus(Message):
    """Health of a device link (force sensor port, follower serial port, camera)."""

    header: Header = Field(description="Stamp, sequence and source")
    device: str = Field(max_length=128, description="Device URL or name")
    state: DeviceState = Field(description="Link state")
    detail: str = Field(default="", max_length=512, description="Human-readable reason")
    counters: dict[str, int] = Field(
        default_factory=dict, description="Monotonic counters, e.g. frames, rejected, reconnects"
    )


class IntentionEstimate(Message):
    """The estimator's output at one sample: the behavior-map point and the chosen behavior."""

    header: Header = Field(description="Stamp (estimate time), sequence and source")
    movement: Unit | None = Field(description="Raw degree of movement d_M (eq. 1); null if stale")
    arm: Unit | None = Field(description="Raw degree of arm operation d_A (eq. 1); null if stale")
    risk: Unit | None = Field(description="Raw degree of risk d_R (eq. 1); null if stale")
    movement_corrected: float | None = Field(description="d'_M from equation (2); null if stale")
    arm_corrected: float | None = Field(description="d'_A from equation (2); null if stale")
    risk_corrected: float | None = Field(
        description="Risk used on the map (d'_R, or max(d_R, d'_R) if conservative); null if stale"
    )
    behavior: BehaviorField = Field(
        title="Behavior", description="Behavior from the corrected point (Table 2)"
    )
    raw_behavior: BehaviorField = Field(
        title="Raw Behavior", description="Behavior the raw point alone would give"
    )
    stale: bool = Field(description="True when an input was too old or invalid: behavior is stop")
    stale_reason: str = Field(default="", max_length=256, description="Which input, and why")
    method: str = Field(default="paper", max_length=32, description="Estimator method")
    force_stamp_ns: int | None = Field(ge=0, description="Stamp of the force sample used")
    step_length_stamp_ns: int | None = Field(ge=0, description="Stamp of the step length used")
    obstacle_stamp_ns: int | None = Field(ge=0, description="Stamp of the obstacle state used")
    oldest_input_age_s: float | None = Field(
        ge=0, description="Age of the oldest input at estimate time [s]"
    )


class MisoperationEpisode(Message):
    """A stretch where history overrode the input: raw and corrected behaviors disagreed."""

    header: Header = Field(description="Stamp (when the episode closed), sequence and source")
    start_stamp_ns: NonNegInt = Field(description="First disagreeing sample [ns]")
    end_stamp_ns: NonNegInt = Field(description="First agreeing sample after it [ns]")
    duration_s: float = Field(ge=0, description="end - start [s]")
    raw_behavior: BehaviorField = Field(
        title="Raw Behavior", description="What the inputs alone asked for (most samples)"
    )
    kept_behavior: BehaviorField = Field(
        title="Kept Behavior", description="What the estimator kept doing (most samples)"
    )
    samples: int = Field(ge=1, description="Samples in the episode")


class MotionCommand(Message):
    """Set-points for the follower, valid until ``deadline_ns``."""

    header: Header = Field(description="Stamp, sequence and source")
    left_wheel_mps: float = Field(ge=-2.0, le=2.0, description="Left wheel speed [m/s]")
    right_wheel_mps: float = Field(ge=-2.0, le=2.0, description="Right wheel speed [m/s]")
    lift_mps: float = Field(ge=-1.0, le=1.0, description="Lift speed, up positive [m/s]")
    arm_mps: float = Field(ge=-1.0, le=1.0, description="Arm extension speed, out positive [m/s]")
    outrigger: OutriggerCommand = Field(description="Outrigger command")
    behavior: BehaviorField = Field(title="Behavior", description="Behavior this command executes")
    deadline_ns: NonNegInt = Field(description="Do not apply after this time [ns]")
    estimate_seq: int | None = Field(ge=0, description="Seq of the estimate it was made from")
    emergency_stop: bool = Field(default=False, description="Stop now, with maximum braking")


class ZeroRequest(Message):
    """Ask the force-sensor capture to re-zero (the sensor has no tare of its own)."""

    header: Header = Field(description="Stamp, sequence and source")
    samples: int = Field(default=200, ge=1, le=100_000, description="Samples to average")


class ObstaclePose(Message):
    """An obstacle in the simulated world."""

    kind: Literal["wall", "box", "mover"] = Field(description="Obstacle type")
    x_m: float = Field(description="Centre x [m]")
    y_m: float = Field(description="Centre y [m]")
    radius_m: float = Field(ge=0, description="Bounding radius [m]")


class SimTruth(Message):
    """Ground truth of the simulated follower, for tests and evaluation."""

    header: Header = Field(description="Stamp, sequence and source")
    x_m: float = Field(description="Robot centre x [m]")
    y_m: float = Field(description="Robot centre y [m]")
    heading_rad: float = Field(description="Robot heading [rad]")
    left_wheel_mps: float = Field(description="Actual left wheel speed [m/s]")
    right_wheel_mps: float = Field(description="Actual right wheel speed [m/s]")
    lift_position_m: float = Field(description="Lift position [m]")
    arm_position_m: float = Field(description="Arm extension [m]")
    outriggers_deployed: bool = Field(description="Outriggers down")
    watchdog_tripped: bool = Field(description="Firmware watchdog has stopped the motors")
    collisions: NonNegInt = Field(description="Collisions since start")
    in_collision: bool = Field(description="Footprint overlaps an obstacle now")
    nearest_obstacle_m: float | None = Field(ge=0, description="Clearance to the nearest one [m]")
    last_command_age_s: float | None = Field(ge=0, description="Since the last valid command [s]")
    commands_received: NonNegInt = Field(description="Valid motion commands received")
    obstacles: tuple[ObstaclePose, ...] = Field(default=(), max_length=64, description="Obstacles")


MESSAGE_MODELS: tuple[type[Message], ...] = (
    ForceSample,
    StepLength,
    RangeReadings,
    ObstacleState,
    FollowerState,
    DeviceStatus,
    IntentionEstimate,
    MisoperationEpisode,
    MotionCommand,
    ZeroRequest,
    SimTruth,
)
