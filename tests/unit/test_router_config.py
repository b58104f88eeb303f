"""Router settings precedence and the zenoh keys the router forces (services.router.config)."""

from __future__ import annotations

import json

import pytest

from services.router.config import (
    DEFAULT_LISTEN,
    InvalidEndpoint,
    InvalidSettings,
    RouterConfigError,
    RouterSettings,
    config_overrides,
    parse_endpoints,
    resolve_settings,
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('["tcp/0.0.0.0:7447"]', ("tcp/0.0.0.0:7447",)),
        ("tcp/0.0.0.0:7447, tcp/[::]:7448", ("tcp/0.0.0.0:7447", "tcp/[::]:7448")),
        (
            ' [ "udp/127.0.0.1:7447" , "tcp/127.0.0.1:1" ] ',
            ("udp/127.0.0.1:7447", "tcp/127.0.0.1:1"),
        ),
        ("tcp/127.0.0.1:7447,", ("tcp/127.0.0.1:7447",)),
    ],
)
def test_parse_endpoints_accepts_json_and_comma_lists(text: str, expected: tuple[str, ...]) -> None:
    assert parse_endpoints(text) == expected


@pytest.mark.parametrize("text", ["0.0.0.0:7447", '["tcp/a", 3]', "[not json", "TCP/x", "tcp/"])
def test_parse_endpoints_rejects_non_locators(text: str) -> None:
    with pytest.raises(InvalidEndpoint):
        parse_endpoints(text)


def test_defaults_without_environment() -> None:
    settings = resolve_settings({})
    assert settings == RouterSettings()
    assert settings.listen == ()
    assert settings.config_file is None


def test_router_env_overrides_deployment_env() -> None:
    env = {"LFR_ROBOT_ID": "r2", "ROUTER_ROBOT_ID": "r3", "LFR_LOG_LEVEL": "debug"}
    settings = resolve_settings(env)
    assert settings.robot_id == "r3"
    assert settings.log_level == "DEBUG"


def test_command_line_overrides_environment_and_none_means_unset() -> None:
    env = {"ROUTER_LISTEN": "tcp/0.0.0.0:1", "ROUTER_CONFIG_FILE": "/etc/a.json5"}
    settings = resolve_settings(env, {"listen": ("tcp/127.0.0.1:2",), "config_file": None})
    assert settings.listen == ("tcp/127.0.0.1:2",)
    assert settings.config_file == "/etc/a.json5"


def test_empty_env_values_are_ignored() -> None:
    assert resolve_settings({"ROUTER_LISTEN": "", "ROUTER_ROBOT_ID": ""}) == RouterSettings()


@pytest.mark.parametrize(
    ("env", "field"),
    [({"ROUTER_ROBOT_ID": "R-1"}, "robot_id"), ({"ROUTER_LOG_LEVEL": "LOUD"}, "log_level")],
)
def test_invalid_settings_name_the_field(env: dict[str, str], field: str) -> None:
    with pytest.raises(InvalidSettings, match=field):
        resolve_settings(env)


def test_bad_listen_override_is_a_router_config_error() -> None:
    with pytest.raises(RouterConfigError, match="not a zenoh endpoint"):
        resolve_settings({}, {"listen": ("localhost:7447",)})


def test_overrides_force_router_mode_and_no_multicast() -> None:
    keys = config_overrides(RouterSettings(config_file="/x.json5"))
    assert json.loads(keys["mode"]) == "router"
    assert json.loads(keys["scouting/multicast/enabled"]) is False


def test_listen_defaults_only_without_a_file() -> None:
    no_file = config_overrides(RouterSettings())
    assert json.loads(no_file["listen/endpoints"]) == list(DEFAULT_LISTEN)
    # With a file and no explicit endpoints, the file's listen section stands.
    assert "listen/endpoints" not in config_overrides(RouterSettings(config_file="/x.json5"))


def test_explicit_listen_wins_over_file() -> None:
    settings = RouterSettings(config_file="/x.json5", listen=("tcp/127.0.0.1:9",))
    assert json.loads(config_overrides(settings)["listen/endpoints"]) == ["tcp/127.0.0.1:9"]
