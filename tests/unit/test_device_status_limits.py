"""The DeviceStatus publisher's length limits come from the schema, not from copies."""

from __future__ import annotations

import pytest

from schemas.messages import DeviceStatus, Header
from services.common import device_status as ds


def test_limits_are_the_schemas() -> None:
    props = DeviceStatus.model_json_schema()["properties"]
    schema_limits = (props["device"]["maxLength"], props["detail"]["maxLength"])
    assert schema_limits == (ds.DEVICE_MAX, ds.DETAIL_MAX)


def test_text_cut_to_the_limits_makes_a_valid_message() -> None:
    msg = DeviceStatus(
        header=Header(stamp_ns=1, seq=0, source="t"),
        device=("socket://" + "x" * 1000)[: ds.DEVICE_MAX],
        state="fault",
        detail=("e" * 5000)[: ds.DETAIL_MAX],
    )
    assert len(msg.device) == ds.DEVICE_MAX and len(msg.detail) == ds.DETAIL_MAX


def test_a_field_without_a_limit_is_an_error_not_a_guess() -> None:
    with pytest.raises(KeyError):
        ds.max_length("state")
