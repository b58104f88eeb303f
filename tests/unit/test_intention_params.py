"""Estimator parameters: the project's defaults, the committed YAML, errors naming fields."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from services.intention.params import (
    EstimatorParams,
    ParamsFieldError,
    ParamsFileError,
    load_params,
)

ROOT = Path(__file__).resolve().parents[2]


def test_committed_config_validates_and_equals_the_issue_defaults() -> None:
    params = load_params(ROOT / "config" / "estimator.yaml")
    assert params == EstimatorParams()
    assert params.distance_peaks_m == (0.10, 0.30, 0.50, 0.80, 1.20)
    assert params.velocity_peaks_mps == (0.0, 0.10, 0.20, 0.30, 0.40)
    assert params.force_peaks_n == (-10.0, 0.0, 10.0)
    assert params.step_peaks_mm == (150.0, 350.0)
    assert (params.gain_movement, params.gain_arm, params.gain_risk) == (1.2, 1.5, 1.0)
    assert params.history_length == 30
    assert params.risk_history == "paper" and params.use_history


def test_every_field_is_described() -> None:
    for name, field in EstimatorParams.model_fields.items():
        assert field.description, name


def test_frozen_and_closed() -> None:
    with pytest.raises(ValidationError):
        EstimatorParams(unknown=1)  # type: ignore[call-arg]
    params = EstimatorParams()
    with pytest.raises(ValidationError):
        params.gain_arm = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("gain_arm: fast\n", "gain_arm"),
        ("risk_history: sometimes\n", "risk_history"),
        ("history_length: 0\n", "history_length"),
        ("distance_peaks_m: [0.1, 0.5, 0.3, 0.8, 1.2]\n", "distance_peaks_m"),
        ("step_peaks_mm: [150]\n", "step_peaks_mm"),
        ("gain_mvement: 1.0\n", "gain_mvement"),
    ],
)
def test_bad_field_is_named(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "estimator.yaml"
    path.write_text(text)
    with pytest.raises(ParamsFieldError) as info:
        load_params(path)
    assert info.value.field.split(".")[0] == field
    assert field in str(info.value)


def test_unreadable_or_not_a_mapping(tmp_path: Path) -> None:
    with pytest.raises(ParamsFileError):
        load_params(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ParamsFileError):
        load_params(tmp_path / "list.yaml")
    (tmp_path / "empty.yaml").write_text("")
    assert load_params(tmp_path / "empty.yaml") == EstimatorParams()
