"""The bus messages as the viz serves them: the same JSON, with times in Foxglove's form.

A bus stamp is integer nanoseconds of the Unix epoch, near 1.8e18: beyond 2**53, so a
JavaScript viewer parsing the JSON gets a double in 256 ns steps. On the viz's channels each
such field, ``<name>_ns`` (``header.stamp_ns``, ``deadline_ns``, ``force_stamp_ns`` ...), is
``<name>: {sec, nsec}`` instead (``header.stamp``), which Foxglove reads as a time and both of
whose parts are exact. Everything else is the bus message unchanged. The channel's JSON Schema
is the wire model's (schemas/messages.py) with the same substitution, so it says so; the bus
contract itself is untouched.

A stamp field is recognised in the model's own JSON Schema: an integer (or integer-or-null)
property whose name ends in ``_ns``. Every such field of the wire models is a Unix-epoch time.
"""

from __future__ import annotations

import copy
from functools import cache
from typing import Any

from pydantic import BaseModel

from mcapkit.wire import schema_name
from schemas.messages import Header, Message
from schemas.topics import topic_by_schema
from services.viz.foxglove_json import Time, time_json

STAMP_SUFFIX = "_ns"
TIME_DEF = "Time"
_TIME_REF = {"$ref": f"#/$defs/{TIME_DEF}"}
TIME_COMMENT = (
    "Served by the lfr viz: every integer-nanosecond stamp <name>_ns of the bus message is "
    "<name>: {sec, nsec} here (Foxglove's time), so a JavaScript client reads it exactly."
)


def time_name(name: str) -> str:
    """``stamp_ns`` → ``stamp``, ``deadline_ns`` → ``deadline``."""
    return name.removesuffix(STAMP_SUFFIX)


def _is_integer(prop: dict[str, Any]) -> bool:
    branches = prop.get("anyOf", [prop])
    return any(b.get("type") == "integer" for b in branches)


def is_stamp(name: str, prop: dict[str, Any]) -> bool:
    return name.endswith(STAMP_SUFFIX) and _is_integer(prop)


def _time_prop(prop: dict[str, Any]) -> dict[str, Any]:
    nullable = any(b.get("type") == "null" for b in prop.get("anyOf", ()))
    out: dict[str, Any] = {"anyOf": [_TIME_REF, {"type": "null"}]} if nullable else dict(_TIME_REF)
    if "description" in prop:
        out["description"] = f"{prop['description']}, as {{sec, nsec}}"
    return out


def _with_times(obj: dict[str, Any]) -> dict[str, Any]:
    """One object schema with its stamp properties renamed and retyped."""
    props: dict[str, Any] = obj.get("properties", {})
    stamps = {name for name, prop in props.items() if is_stamp(name, prop)}
    if not stamps:
        return obj
    out = dict(obj)
    out["properties"] = {
        (time_name(n) if n in stamps else n): (_time_prop(p) if n in stamps else p)
        for n, p in props.items()
    }
    if "required" in obj:
        out["required"] = [time_name(n) if n in stamps else n for n in obj["required"]]
    return out


@cache
def _channel_schema(model: type[BaseModel]) -> dict[str, Any]:
    schema = _with_times(model.model_json_schema())
    defs = {name: _with_times(d) for name, d in schema.get("$defs", {}).items()}
    defs[TIME_DEF] = Time.model_json_schema()
    schema["$defs"] = defs
    comment = schema.get("$comment")
    schema["$comment"] = f"{comment} {TIME_COMMENT}" if comment else TIME_COMMENT
    return schema


def channel_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON Schema of a bus model's viz channel (title: the model's name)."""
    return copy.deepcopy(_channel_schema(model))


@cache
def _stamp_fields(model: type[BaseModel]) -> frozenset[str]:
    props: dict[str, Any] = model.model_json_schema().get("properties", {})
    return frozenset(name for name, prop in props.items() if is_stamp(name, prop))


def to_foxglove(message: BaseModel) -> dict[str, Any]:
    """A validated bus message as its viz channel carries it."""
    return _convert(message, message.model_dump(mode="json"))


def _convert(model: BaseModel, dumped: dict[str, Any]) -> dict[str, Any]:
    stamps = _stamp_fields(type(model))
    out: dict[str, Any] = {}
    for name, value in dumped.items():
        if name in stamps:
            out[time_name(name)] = None if value is None else time_json(value)
        else:
            out[name] = _convert_value(getattr(model, name), value)
    return out


def _convert_value(attr: Any, value: Any) -> Any:
    # The model instance says where nested models are; the dump gives their JSON values.
    if isinstance(attr, BaseModel):
        return _convert(attr, value)
    if isinstance(attr, tuple):
        return [_convert_value(a, v) for a, v in zip(attr, value, strict=True)]
    return value


def decode(encoding: str, payload: bytes) -> Message | None:
    """A raw bus sample as its wire model, by the schema its encoding names.

    None when the encoding names no registered model (then the key has no schema to serve).
    Raises pydantic's ValidationError when the payload does not validate.
    """
    name = schema_name(encoding)
    topic = None if name is None else topic_by_schema(name)
    return None if topic is None else topic.model.model_validate_json(payload)


def stamp_ns(message: Message) -> int:
    """The header stamp every wire model carries: the message's time on its channels."""
    header = getattr(message, "header", None)
    if not isinstance(header, Header):
        raise TypeError(f"{type(message).__name__} has no header")
    return header.stamp_ns
