"""Service settings: a YAML file in config/ plus environment overrides.

Precedence, highest first: ``<SERVICE>_FIELD`` environment variables (nested with ``__``, e.g.
``INTENTION_ZENOH__CONNECT='["tcp/router:7447"]'``), then deployment-wide ``LFR_FIELD`` ones
(``LFR_ZENOH__CONNECT``, ``LFR_ROBOT_ID``: what compose sets for every container), then the
YAML file, then the defaults in the model. Unknown keys anywhere are an error, so a typo in
a config file stops the service at start instead of being ignored.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_settings import (
    BaseSettings,
    EnvSettingsSource,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    YamlConfigSettingsSource,
)

CONFIG_DIR_ENV = "LFR_CONFIG_DIR"


class ConfigError(Exception):
    """A settings file or override that does not validate; ``str()`` names every field."""


class ZenohSettings(BaseModel):
    """How a service joins the bus.

    The embedded default is peer mode on loopback with no router: one process listens on
    ``tcp/127.0.0.1:7447`` (``lfr sim`` does) and every other peer connects to it; gossip then
    links the peers directly. Under compose, ``LFR_ZENOH__MODE=client`` and
    ``LFR_ZENOH__CONNECT`` point at the router instead.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client"] = Field(default="peer", description="Zenoh session mode")
    connect: tuple[str, ...] = Field(
        default=("tcp/127.0.0.1:7447",), description="Endpoints to connect to"
    )
    listen: tuple[str, ...] = Field(
        default=("tcp/127.0.0.1:0",), description="Endpoints to listen on (peer mode only)"
    )
    multicast_scouting: bool = Field(default=False, description="Zenoh multicast discovery")
    config_file: str | None = Field(
        default=None, description="A zenoh JSON5 config file applied first (TLS, ACL)"
    )


class ServiceSettings(BaseSettings):
    """Base of every service's settings: robot identity and the bus."""

    model_config = SettingsConfigDict(
        extra="forbid", frozen=True, env_nested_delimiter="__", case_sensitive=False
    )

    robot_id: str = Field(default="r1", pattern=r"^[a-z0-9_]+$", description="Key prefix chunk")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings, description="Bus connection")
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = Field(
        default="INFO", description="Logging level"
    )
    sched_fifo_priority: int = Field(
        default=0,
        ge=0,
        le=99,
        description="Run the main thread and every thread started after start-up (zenoh's)"
        " under SCHED_FIFO at this priority (needs CAP_SYS_NICE or an RLIMIT_RTPRIO at least"
        " this high); 0: the normal scheduler",
    )

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # The YAML file and service name are passed through init kwargs by load_settings.
        return (init_settings,)


S = TypeVar("S", bound=ServiceSettings)


def config_dir() -> Path:
    """``$LFR_CONFIG_DIR``, defaulting to ./config."""
    return Path(os.environ.get(CONFIG_DIR_ENV, "config"))


def resolve_config_file(name: str) -> Path:
    """A file named in settings: absolute as given, else relative to the config dir."""
    path = Path(name)
    return path if path.is_absolute() else config_dir() / path


def default_config_path(service: str) -> Path:
    """``$LFR_CONFIG_DIR/<service>.yaml``."""
    return config_dir() / f"{service}.yaml"


def _format_errors(exc: ValidationError, origin: str) -> str:
    lines = [f"invalid settings in {origin}:"]
    for err in exc.errors():
        field = ".".join(str(p) for p in err["loc"]) or "(root)"
        lines.append(f"  {field}: {err['msg']}")
    return "\n".join(lines)


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _read_sources(model: type[S], service: str, path: Path | None) -> dict[str, Any]:
    data: dict[str, Any] = {}
    if path is not None:
        if not path.is_file():
            raise ConfigError(f"config file not found: {path}")
        data = YamlConfigSettingsSource(model, yaml_file=path)()
    for prefix in ("LFR_", f"{service.upper()}_"):
        env = EnvSettingsSource(model, env_prefix=prefix, env_nested_delimiter="__")()
        data = _merge(data, env)
    return data


def load_settings(model: type[S], service: str, path: str | Path | None = None) -> S:
    """Settings for ``service`` from ``path`` (or its default file, if present) and the env.

    Raises :class:`ConfigError` naming each offending field.
    """
    if path is None:
        candidate = default_config_path(service)
        resolved: Path | None = candidate if candidate.is_file() else None
    else:
        resolved = Path(path)
    origin = str(resolved) if resolved is not None else "defaults and environment"
    try:
        return model(**_read_sources(model, service, resolved))
    except ValidationError as exc:
        raise ConfigError(_format_errors(exc, origin)) from exc
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read settings from {origin}: {exc}") from exc
