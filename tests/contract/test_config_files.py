"""Every committed config file validates through the model that reads it."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from services.common.settings import ConfigError, load_settings
from services.intention.params import load_params
from services.registry import BY_NAME, SERVICES
from services.scenario import load_scenario

CONFIG = Path(__file__).resolve().parents[2] / "config"
SERVICE_FILES = sorted(p for p in CONFIG.glob("*.yaml") if p.stem != "estimator")


def _settings_model(service: str):
    main_module = BY_NAME[service].main_module
    module = importlib.import_module(main_module)
    assert module.main.service_name == service, f"{main_module} runs as another name"
    return module.main.settings_model


@pytest.mark.parametrize("path", SERVICE_FILES, ids=lambda p: p.name)
def test_service_config_validates(path: Path, monkeypatch):
    for var in [v for v in __import__("os").environ if v.startswith("LFR_")]:
        monkeypatch.delenv(var)
    assert path.stem in {s.config for s in SERVICES}, f"{path.name} belongs to no service"
    load_settings(_settings_model(path.stem), path.stem, path)


def test_estimator_defaults_validate():
    params = load_params(CONFIG / "estimator.yaml")
    assert (params.gain_movement, params.gain_arm, params.gain_risk) == (1.2, 1.5, 1.0)
    assert params.history_length == 30


@pytest.mark.parametrize(
    "path", sorted((CONFIG / "scenarios").glob("*.yaml")), ids=lambda p: p.name
)
def test_scenarios_validate(path: Path):
    assert load_scenario(path).duration_s > 0


def test_bad_config_names_the_field(tmp_path: Path):
    bad = tmp_path / "intention.yaml"
    bad.write_text("rate_hz: -5\nzenoh:\n  mode: broker\nsurprise: 1\n")
    with pytest.raises(ConfigError) as info:
        load_settings(_settings_model("intention"), "intention", bad)
    text = str(info.value)
    for field in ("rate_hz", "zenoh.mode", "surprise"):
        assert field in text
