"""Router settings and the zenoh configuration keys a router process opens with.

Model: one Zenoh router (mode ``"router"``) that every lfr service joins as a client over
TCP. Docker carries no multicast between containers (DESIGN.md §5), so multicast scouting is
always off and clients connect to the router's endpoint explicitly. The default endpoint is
``tcp/0.0.0.0:7447`` (7447 is Zenoh's default port; 0.0.0.0 rather than ``[::]`` because a
container's network namespace may have IPv6 disabled).

Precedence, highest first: command-line overrides (``--listen``, ``--config``), then the
environment (``ROUTER_LISTEN``, ``ROUTER_CONFIG_FILE``, ``ROUTER_ROBOT_ID``,
``ROUTER_LOG_LEVEL``, with ``LFR_ROBOT_ID`` / ``LFR_LOG_LEVEL`` as deployment-wide
fallbacks), then the JSON5 config file's own keys, then the defaults here. ``ROUTER_LISTEN``
is a JSON list or a comma-separated list of endpoints.

Pure: the shell passes the environment as a mapping; nothing here touches zenoh or the OS.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

DEFAULT_LISTEN: tuple[str, ...] = ("tcp/0.0.0.0:7447",)
SERVICE_NAME = "router"

# A Zenoh locator is "<protocol>/<address>", e.g. tcp/0.0.0.0:7447 or tcp/[::]:7447.
_ENDPOINT_RE = re.compile(r"^[a-z][a-z0-9]*/\S+$")

# Environment variable -> settings field; later entries win over earlier ones.
_ENV_FIELDS: tuple[tuple[str, str], ...] = (
    ("LFR_ROBOT_ID", "robot_id"),
    ("LFR_LOG_LEVEL", "log_level"),
    ("ROUTER_ROBOT_ID", "robot_id"),
    ("ROUTER_LOG_LEVEL", "log_level"),
    ("ROUTER_CONFIG_FILE", "config_file"),
    ("ROUTER_LISTEN", "listen"),
)


class RouterConfigError(Exception):
    """Base of every router configuration error."""


class InvalidEndpoint(RouterConfigError):
    """A listen endpoint that is not ``<protocol>/<address>``."""


class InvalidSettings(RouterConfigError):
    """Settings that do not validate; ``str()`` names each offending field."""


def _check_endpoint(endpoint: str) -> str:
    if not _ENDPOINT_RE.match(endpoint):
        raise InvalidEndpoint(f"not a zenoh endpoint (<protocol>/<address>): {endpoint!r}")
    return endpoint


class RouterSettings(BaseModel):
    """What the router process needs: where to listen, an optional base file, identity."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    config_file: str | None = Field(
        default=None, description="Zenoh JSON5 config applied first (TLS, ACL, endpoints)"
    )
    listen: tuple[str, ...] = Field(
        default=(), description="Listen endpoints; empty keeps the file's, else the default"
    )
    robot_id: str = Field(
        default="r1", pattern=r"^[a-z0-9_]+$", description="Prefix chunk of the alive token"
    )
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = Field(
        default="INFO", description="Python logging level"
    )

    @field_validator("listen")
    @classmethod
    def _endpoints_valid(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        try:
            return tuple(_check_endpoint(e) for e in value)
        except InvalidEndpoint as exc:
            # pydantic turns ValueError into a field error carrying this message.
            raise ValueError(str(exc)) from exc


def parse_endpoints(text: str) -> tuple[str, ...]:
    """Endpoints from a JSON list (``'["tcp/0.0.0.0:7447"]'``) or ``'a, b'``; checked."""
    stripped = text.strip()
    if stripped.startswith("["):
        try:
            items = json.loads(stripped)
        except json.JSONDecodeError as exc:
            raise InvalidEndpoint(f"endpoint list is not valid JSON: {exc}") from exc
        if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
            raise InvalidEndpoint(f"endpoint list must be a JSON list of strings: {text!r}")
        endpoints = [i.strip() for i in items]
    else:
        endpoints = [part.strip() for part in stripped.split(",") if part.strip()]
    return tuple(_check_endpoint(e) for e in endpoints)


def _from_environ(environ: Mapping[str, str]) -> dict[str, object]:
    values: dict[str, object] = {}
    for name, field in _ENV_FIELDS:
        raw = environ.get(name)
        if raw is None or raw == "":
            continue
        values[field] = parse_endpoints(raw) if field == "listen" else raw
    if isinstance(values.get("log_level"), str):
        values["log_level"] = str(values["log_level"]).upper()
    return values


def resolve_settings(
    environ: Mapping[str, str], overrides: Mapping[str, object] | None = None
) -> RouterSettings:
    """Settings from the environment with ``overrides`` (non-None values) on top.

    Raises :class:`InvalidEndpoint` or :class:`InvalidSettings`.
    """
    values = _from_environ(environ)
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    try:
        return RouterSettings.model_validate(values)
    except ValidationError as exc:
        fields = "; ".join(
            f"{'.'.join(str(p) for p in err['loc']) or '(root)'}: {err['msg']}"
            for err in exc.errors()
        )
        raise InvalidSettings(f"invalid router settings: {fields}") from exc


def config_overrides(settings: RouterSettings) -> dict[str, str]:
    """Zenoh config keys (``insert_json5`` paths) to JSON values, applied over the file.

    Router mode and multicast scouting off are forced. Listen endpoints: the settings' if
    given; else the file's; else (no file) :data:`DEFAULT_LISTEN`.
    """
    keys = {"mode": json.dumps("router"), "scouting/multicast/enabled": json.dumps(False)}
    if settings.listen:
        keys["listen/endpoints"] = json.dumps(list(settings.listen))
    elif settings.config_file is None:
        keys["listen/endpoints"] = json.dumps(list(DEFAULT_LISTEN))
    return keys
