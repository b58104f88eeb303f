"""Wire models: JSON round trip, strictness, and committed JSON Schemas current."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from pydantic import ValidationError

from schemas.export import JSON_DIR, render_schemas
from schemas.messages import (
    MESSAGE_MODELS,
    ForceSample,
    Header,
    IntentionEstimate,
    Message,
    MotionCommand,
    StepLength,
)

HEADER = Header(stamp_ns=1_700_000_000_000_000_000, seq=7, source="test")


def _example(model: type[Message]) -> Message:
    """A minimal valid instance built from the JSON Schema's required fields.

    Validated from JSON, as on the wire: strict Python validation would refuse the list
    JSON gives for a tuple field.
    """
    schema = model.model_json_schema()
    defs = schema.get("$defs", {})
    return model.model_validate_json(json.dumps(_fill(schema, defs)))


def _fill(schema: dict[str, Any], defs: dict[str, Any]) -> Any:
    if "$ref" in schema:
        return _fill(defs[schema["$ref"].split("/")[-1]], defs)
    if "anyOf" in schema:
        return _fill(schema["anyOf"][0], defs)
    if "enum" in schema:
        return schema["enum"][0]
    if "const" in schema:
        return schema["const"]
    kind = schema.get("type")
    if kind == "object":
        if schema.get("title") == "Header":
            return HEADER.model_dump()
        props = schema.get("properties", {})
        return {k: _fill(v, defs) for k, v in props.items() if k in schema.get("required", [])}
    if kind == "array":
        return []
    if kind == "string":
        return "x" * max(1, schema.get("minLength", 1))
    if kind == "boolean":
        return False
    if kind in ("integer", "number"):
        return max(0, schema.get("minimum", 0), 1 if schema.get("exclusiveMinimum") == 0 else 0)
    return None


@pytest.mark.parametrize("model", MESSAGE_MODELS, ids=lambda m: m.__name__)
def test_round_trip_through_json(model):
    msg = _example(model)
    again = model.model_validate_json(msg.model_dump_json())
    assert again == msg


@pytest.mark.parametrize("model", MESSAGE_MODELS, ids=lambda m: m.__name__)
def test_unknown_fields_are_rejected_and_messages_are_frozen(model):
    data = json.loads(_example(model).model_dump_json())
    data["surprise"] = 1
    with pytest.raises(ValidationError, match="surprise"):
        model.model_validate_json(json.dumps(data))
    msg = _example(model)
    with pytest.raises(ValidationError):
        msg.header = HEADER  # type: ignore[attr-defined]


@pytest.mark.parametrize("model", MESSAGE_MODELS, ids=lambda m: m.__name__)
def test_every_field_is_described(model):
    for name, field in model.model_fields.items():
        assert field.description, f"{model.__name__}.{name} has no description"


def test_non_finite_floats_are_rejected():
    with pytest.raises(ValidationError):
        ForceSample(
            header=HEADER, fx_n=math.nan, fy_n=0, fz_n=0, mx_nm=0, my_nm=0, mz_nm=0, valid=True
        )
    with pytest.raises(ValidationError):
        ForceSample.model_validate_json(
            '{"header":{"stamp_ns":1,"seq":0,"source":"s"},"fx_n":Infinity,"fy_n":0,'
            '"fz_n":0,"mx_nm":0,"my_nm":0,"mz_nm":0,"valid":true}'
        )


def test_range_limits_hold():
    with pytest.raises(ValidationError):
        StepLength(header=HEADER, step_length_mm=-1.0, markers_found=2, valid=True)
    with pytest.raises(ValidationError):
        StepLength(header=HEADER, step_length_mm=1.0, markers_found=3, valid=True)
    with pytest.raises(ValidationError, match="movement"):
        IntentionEstimate.model_validate_json(
            json.dumps(
                {**json.loads(_example(IntentionEstimate).model_dump_json()), "movement": 1.5}
            )
        )
    with pytest.raises(ValidationError, match="left_wheel_mps"):
        MotionCommand.model_validate_json(
            json.dumps(
                {**json.loads(_example(MotionCommand).model_dump_json()), "left_wheel_mps": 9.0}
            )
        )


def test_committed_json_schemas_are_current():
    rendered = render_schemas()
    committed = {p.name: p.read_text(encoding="utf-8") for p in JSON_DIR.glob("*.json")}
    assert committed == rendered, "run `python -m schemas.export` and commit schemas/json/"
