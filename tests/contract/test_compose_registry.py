"""compose.yaml and the service registry (services/registry.py) name the same services.

Every compose service is a registry service's deployment, started with ``python -m`` on the
registry's package, under exactly the registry's profiles, and sets only environment
variables of the bus (``LFR_*``) or of its own service (``<NAME>_*``, naming a real settings
field). The registry's own entries are checked too: each ``main``, each ``__main__`` and
config file, and each environment name ``lfr sim`` sets.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from pydantic import BaseModel

from services.registry import SERVICES, ComposeService, ServiceSpec

REPO = Path(__file__).resolve().parents[2]
COMPOSE = REPO / "compose.yaml"
Compose = dict[str, Any]


def load_compose(path: Path = COMPOSE) -> Compose:
    """The ``services`` section of a compose file, its anchors and merge keys resolved."""
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    services: Compose = data["services"]
    return services


def _env_names(service: Mapping[str, Any]) -> list[str]:
    env = service.get("environment") or {}
    if isinstance(env, Mapping):
        return [str(k) for k in env]
    return [str(item).partition("=")[0] for item in env]  # the list form, KEY=VALUE


def _own_env(spec: ServiceSpec, name: str) -> bool:
    return name.startswith(("LFR_", f"{spec.name.upper()}_"))


def _service_mismatches(
    spec: ServiceSpec, deployment: ComposeService, found: Mapping[str, Any]
) -> list[str]:
    where = f"compose service {deployment.name} ({spec.name})"
    errors = []
    command = ["python", "-m", spec.package]
    if list(found.get("command") or []) != command:
        errors.append(f"{where}: command {found.get('command')!r}, registry says {command!r}")
    profiles = sorted(found.get("profiles") or [])
    if profiles != sorted(deployment.profiles):
        errors.append(f"{where}: profiles {profiles}, registry says {list(deployment.profiles)}")
    foreign = [n for n in _env_names(found) if not _own_env(spec, n)]
    if foreign:
        errors.append(f"{where}: sets another service's environment {foreign}")
    return errors


def compose_mismatches(compose: Compose, services: Sequence[ServiceSpec] = SERVICES) -> list[str]:
    """Every disagreement between compose's services and the registry; [] when they agree."""
    expected = {d.name: (spec, d) for spec in services for d in spec.compose}
    errors = [f"compose service {n} is in no registry entry" for n in compose if n not in expected]
    for name, (spec, deployment) in expected.items():
        if name not in compose:
            errors.append(f"registry's {spec.name} runs as {name}, not a compose service")
            continue
        errors.extend(_service_mismatches(spec, deployment, compose[name]))
    return errors


def test_compose_and_the_registry_agree() -> None:
    assert compose_mismatches(load_compose()) == []


def _set(name: str, key: str, value: object) -> Callable[[Compose], None]:
    def mutate(compose: Compose) -> None:
        compose[name][key] = value

    return mutate


def _drop(name: str, key: str | None = None) -> Callable[[Compose], None]:
    def mutate(compose: Compose) -> None:
        if key is None:
            del compose[name]
        else:
            compose[name].pop(key, None)

    return mutate


def _add_service(compose: Compose) -> None:
    compose["sidecar"] = copy.deepcopy(compose["motion"])


def _add_env(compose: Compose) -> None:
    compose["gateway"]["environment"]["VISION_SOURCE"] = "sim:"


MUTATIONS: dict[str, Callable[[Compose], None]] = {
    "service missing": _drop("gateway_hw"),
    "unknown service": _add_service,
    "wrong module": _set("motion", "command", ["python", "-m", "services.intention"]),
    "no command": _drop("recorder", "command"),
    "wrong profile": _set("vision", "profiles", ["hardware"]),
    "profile dropped": _drop("replay", "profiles"),
    "core service given a profile": _set("intention", "profiles", ["sim"]),
    "another service's env": _add_env,
}


@pytest.mark.parametrize("mutate", MUTATIONS.values(), ids=MUTATIONS.keys())
def test_a_compose_file_that_disagrees_fails(mutate: Callable[[Compose], None]) -> None:
    compose = copy.deepcopy(load_compose())
    mutate(compose)
    assert compose_mismatches(compose) != []


def test_a_registry_that_disagrees_fails() -> None:
    motion = next(s for s in SERVICES if s.name == "motion")
    moved = dataclasses.replace(motion, compose=(ComposeService("motion", ("sim",)),))
    extra = dataclasses.replace(motion, name="motion2", compose=(ComposeService("motion2"),))
    others = [s for s in SERVICES if s is not motion]
    assert compose_mismatches(load_compose(), [*others, moved]) != []
    assert compose_mismatches(load_compose(), [*SERVICES, extra]) != []


# --- the registry's own entries ----------------------------------------------------------


def test_names_and_compose_services_are_unique() -> None:
    names = [s.name for s in SERVICES]
    deployed = [d.name for s in SERVICES for d in s.compose]
    assert len(set(names)) == len(names) and len(set(deployed)) == len(deployed)


@pytest.mark.parametrize("spec", SERVICES, ids=lambda s: s.name)
def test_entry_points_and_config_exist(spec: ServiceSpec) -> None:
    assert callable(importlib.import_module(spec.main_module).main)
    # python -m <package> runs __main__, which must start this main (not import-run here).
    found = importlib.util.find_spec(f"{spec.package}.__main__")
    assert found is not None and found.origin is not None
    assert f"from {spec.main_module} import main" in Path(found.origin).read_text()
    if spec.config is not None:
        assert (REPO / "config" / f"{spec.config}.yaml").is_file()


def _names_a_field(model: type[BaseModel], path: list[str]) -> bool:
    field = model.model_fields.get(path[0])
    if field is None or len(path) == 1:
        return field is not None
    nested = field.annotation
    return (
        isinstance(nested, type)
        and issubclass(nested, BaseModel)
        and _names_a_field(nested, path[1:])
    )


def _settings_field(spec: ServiceSpec, env_name: str) -> bool:
    """Whether ``<NAME>_FIELD[__SUB]`` names a field of the service's settings."""
    model = importlib.import_module(spec.main_module).main.settings_model
    rest = env_name.removeprefix(f"{spec.name.upper()}_")
    return rest != env_name and _names_a_field(model, rest.lower().split("__"))


SETTINGS_SERVICES = [s for s in SERVICES if s.bus_client]


@pytest.mark.parametrize("spec", SETTINGS_SERVICES, ids=lambda s: s.name)
def test_every_environment_name_is_a_settings_field(spec: ServiceSpec) -> None:
    compose = load_compose()
    named = list(spec.sim_env.values())
    for deployment in spec.compose:
        named += [n for n in _env_names(compose[deployment.name]) if not n.startswith("LFR_")]
    unknown = [n for n in named if not _settings_field(spec, n)]
    assert unknown == [], f"{spec.name}: no settings field for {unknown}"


def test_a_misspelt_environment_name_is_caught() -> None:
    by_name = {s.name: s for s in SERVICES}
    gateway, leader = by_name["gateway"], by_name["leader_sensor"]
    assert _settings_field(gateway, "GATEWAY_PORT_URL")
    assert _settings_field(leader, "LEADER_SENSOR_PROCESSING__DECIMATION")
    assert not _settings_field(gateway, "GATEWAY_PORT")
    assert not _settings_field(gateway, "VISION_SOURCE")
    assert not _settings_field(gateway, "GATEWAY_PORT_URL__X")
    assert not _settings_field(leader, "LEADER_SENSOR_PROCESSING__DECIMATE")
