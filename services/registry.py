"""The one list of lfr's services: what each is called, where its ``main`` is, where it runs.

``lfr run NAME`` resolves NAME here, ``lfr sim`` starts the entries marked ``sim`` in this
order (devices first, so the drivers find them listening) with the settings it names here,
and tests/contract/test_compose_registry.py fails when compose.yaml's services, commands or
profiles disagree with it. A new service is one entry here (and its compose service).

A service's ``name`` is also its liveliness name, its key-grant subject and its
environment prefix (``GATEWAY_PORT_URL`` sets the gateway's ``port_url``); ``config`` is the
stem of its file in config/. Pure data: imports nothing of ours.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum


class SimSetting(StrEnum):
    """What ``lfr sim`` sets on a service through its environment (the names are per service)."""

    FORCE_SENSOR_PORT = "force_sensor_port"  # the URL leader_sensor dials: sim_leptrino's
    FOLLOWER_PORT = "follower_port"  # the URL the gateway dials: sim_follower's
    LEPTRINO_LISTEN = "leptrino_listen"  # the TCP port sim_leptrino serves frames on
    LEPTRINO_CONTROL_LISTEN = "leptrino_control_listen"  # sim_leptrino's fault-control port
    FOLLOWER_LISTEN = "follower_listen"  # the TCP port sim_follower serves the serial link on
    SOURCE = "source"  # the camera source: the simulated camera
    SCENARIO = "scenario"  # the scenario file a simulator plays
    SCENARIO_START_NS = "scenario_start_ns"  # the shared Unix instant of scenario time 0
    DECIMATION = "decimation"  # force frames averaged into one published sample
    DECIMATION_MODE = "decimation_mode"
    SINK_DIRECTORY = "sink_directory"  # where the recorder writes
    SINK_LABEL = "sink_label"  # the recording's file name label
    PROFILE = "profile"  # the recorder's key profile
    # ``lfr sim --sched-fifo``: set on the services a force passes through to the wheels, and on
    # the simulated devices at its ends (they stand for hardware the host's load cannot delay)
    SCHED_FIFO_PRIORITY = "sched_fifo_priority"


@dataclass(frozen=True, slots=True)
class ComposeService:
    """One compose.yaml service running a registry service; ``profiles`` () is every profile."""

    name: str
    profiles: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class ServiceSpec:
    """One deployable service (see the module docstring for what ``name`` also is)."""

    name: str
    package: str  # ``python -m <package>`` starts it (its __main__ calls ``main``)
    main_module: str  # the module holding ``main``
    config: str | None  # config/<config>.yaml; None: the service reads no YAML of its own
    compose: tuple[ComposeService, ...]
    sim: bool = False  # one of the processes of ``lfr sim``
    # Environment variable names ``lfr sim`` sets (only those it sets on this service).
    sim_env: Mapping[SimSetting, str] = field(default_factory=dict)
    # A client of the bus: a liveliness token and an ACL subject with key grants of its own;
    # False for the router, which is the bus.
    bus_client: bool = True


def _service(
    name: str,
    compose: tuple[ComposeService, ...],
    *,
    sim: bool = False,
    sim_env: Mapping[SimSetting, str] | None = None,
) -> ServiceSpec:
    """The usual layout: services/<name>/service.py with ``main``, config/<name>.yaml."""
    return ServiceSpec(
        name=name,
        package=f"services.{name}",
        main_module=f"services.{name}.service",
        config=name,
        compose=compose,
        sim=sim,
        sim_env=sim_env or {},
    )


def _fifo_env(prefix: str) -> dict[SimSetting, str]:
    return {SimSetting.SCHED_FIFO_PRIORITY: f"{prefix}_SCHED_FIFO_PRIORITY"}


def _scenario_env(prefix: str) -> dict[SimSetting, str]:
    return {
        SimSetting.SCENARIO: f"{prefix}_SCENARIO",
        SimSetting.SCENARIO_START_NS: f"{prefix}_SCENARIO_START_NS",
    }


_SIM = ("sim",)
_HW = ("hardware",)

SERVICES: tuple[ServiceSpec, ...] = (
    ServiceSpec(
        name="router",
        package="services.router",
        main_module="services.router.service",
        config=None,  # a Zenoh JSON5 file, config/zenoh/
        compose=(ComposeService("router"),),
        bus_client=False,
    ),
    # Devices first: lfr sim starts the pipeline in this order.
    _service(
        "sim_leptrino",
        (ComposeService("sim_leptrino", _SIM),),
        sim=True,
        sim_env=_scenario_env("SIM_LEPTRINO")
        | _fifo_env("SIM_LEPTRINO")
        | {
            SimSetting.LEPTRINO_LISTEN: "SIM_LEPTRINO_PORT",
            SimSetting.LEPTRINO_CONTROL_LISTEN: "SIM_LEPTRINO_CONTROL_PORT",
        },
    ),
    _service(
        "sim_follower",
        (ComposeService("sim_follower", _SIM),),
        sim=True,
        sim_env=_scenario_env("SIM_FOLLOWER")
        | _fifo_env("SIM_FOLLOWER")
        | {SimSetting.FOLLOWER_LISTEN: "SIM_FOLLOWER_PORT"},
    ),
    _service(
        "leader_sensor",
        (ComposeService("leader_sensor", _SIM), ComposeService("leader_sensor_hw", _HW)),
        sim=True,
        sim_env={
            SimSetting.FORCE_SENSOR_PORT: "LEADER_SENSOR_PORT",
            SimSetting.DECIMATION: "LEADER_SENSOR_PROCESSING__DECIMATION",
            SimSetting.DECIMATION_MODE: "LEADER_SENSOR_PROCESSING__DECIMATION_MODE",
        }
        | _fifo_env("LEADER_SENSOR"),
    ),
    _service(
        "vision",
        (ComposeService("vision", _SIM), ComposeService("vision_hw", _HW)),
        sim=True,
        sim_env={SimSetting.SOURCE: "VISION_SOURCE"},
    ),
    _service(
        "gateway",
        (ComposeService("gateway", _SIM), ComposeService("gateway_hw", _HW)),
        sim=True,
        sim_env={SimSetting.FOLLOWER_PORT: "GATEWAY_PORT_URL"} | _fifo_env("GATEWAY"),
    ),
    _service("intention", (ComposeService("intention"),), sim=True),
    _service("motion", (ComposeService("motion"),), sim=True, sim_env=_fifo_env("MOTION")),
    _service(
        "recorder",
        (ComposeService("recorder", ("record",)),),
        sim_env={
            SimSetting.SINK_DIRECTORY: "RECORDER_SINK__DIRECTORY",
            SimSetting.SINK_LABEL: "RECORDER_SINK__LABEL",
            SimSetting.PROFILE: "RECORDER_PROFILE",
        },
    ),
    _service("replay", (ComposeService("replay", ("replay",)),)),
    _service("viz", (ComposeService("viz", ("viz",)),)),  # Foxglove; `lfr sim --viz`
)

BY_NAME: Mapping[str, ServiceSpec] = {s.name: s for s in SERVICES}
BUS_CLIENTS: tuple[str, ...] = tuple(s.name for s in SERVICES if s.bus_client)
SIM_PIPELINE: tuple[ServiceSpec, ...] = tuple(s for s in SERVICES if s.sim)
