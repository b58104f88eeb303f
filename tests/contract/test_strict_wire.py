"""The strict wire: what the exported JSON Schemas refuse, the bus refuses too.

For every topic in the registry, schema-invalid payloads are generated from the committed
JSON Schema itself (``schemas/json/``), not from the pydantic models: starting from a valid
document built from that schema, each location gets wrong-typed values (a number as a string,
a string as a number, a float for an integer, null where null is not allowed, objects and
arrays for scalars), a missing required field, an unknown field, values just past each bound,
strings and arrays of the wrong length, enum values that differ only in case or a trailing
space, and NaN/Infinity tokens. Every one must be refused by

(a) the pydantic model (``model_validate_json``, as :class:`services.common.bus.Inbox` does),
(b) a JSON Schema validator of the committed schema, and
(c) an Inbox on a real zenoh session (peer mode, loopback), which counts it invalid and drops
    it while the valid message sent right after it still arrives.

Conversely, the valid documents generated from the same schemas pass (a), (b) and (c), and
what a model writes validates against its schema.

JSON Schema's "integer" also admits 1.0; the wire does not (a float cannot carry a nanosecond
stamp exactly), and the schemas say so in their top-level ``$comment``. The validator used
here follows that comment: an integer is a JSON number without fraction or exponent, and a
number is a finite IEEE-754 double. A test pins that integral floats and numbers beyond a
double are the only generated payloads a stock 2020-12 validator would let through.
"""

from __future__ import annotations

import copy
import json
import math
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import jsonschema
import pytest
from pydantic import ValidationError

from schemas.export import JSON_DIR
from schemas.messages import STRICT_COMMENT
from schemas.topics import MOTION_COMMAND, TOPICS, Topic
from services.common.bus import Bus, Inbox
from services.common.settings import ZenohSettings
from tests.helpers import free_tcp_port, peer_settings, wait_for

Json = Any
Where = tuple[str | int, ...]

# --------------------------------------------------------------------------- the validator


def _is_integer(_checker: Any, value: Any) -> bool:
    # Stock draft 2020-12 also counts 1.0; the wire's integers are integer literals only.
    return isinstance(value, int) and not isinstance(value, bool)


StrictValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("integer", _is_integer),
)


def _no_constant(token: str) -> float:
    raise ValueError(f"{token} is not JSON")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond a finite double")
    return value


def parse_json(payload: bytes, *, finite: bool = True) -> Json:
    """RFC 8259 JSON: no NaN/Infinity tokens; with ``finite``, numbers fit a double."""
    if finite:
        return json.loads(payload, parse_constant=_no_constant, parse_float=_finite_float)
    return json.loads(payload, parse_constant=_no_constant)


def schema_of(topic: Topic[Any]) -> dict[str, Any]:
    """The committed schema file, the contract other languages read."""
    schema: dict[str, Any] = json.loads(
        (JSON_DIR / f"{topic.schema_name}.json").read_text(encoding="utf-8")
    )
    return schema


def schema_accepts(topic: Topic[Any], payload: bytes, *, stock: bool = False) -> bool:
    """(b): the payload is JSON and valid against the committed schema.

    ``stock``: a stock 2020-12 validator over any RFC 8259 number instead of the schemas'
    ``$comment`` reading.
    """
    try:
        doc = parse_json(payload, finite=not stock)
    except ValueError:
        return False
    cls = jsonschema.Draft202012Validator if stock else StrictValidator
    return bool(cls(schema_of(topic)).is_valid(doc))


def model_accepts(topic: Topic[Any], payload: bytes) -> bool:
    """(a): the wire model validates the payload, exactly as an Inbox decodes it."""
    try:
        topic.model.model_validate_json(payload)
    except ValidationError:
        return False
    return True


# --------------------------------------------------------------------------- schema walking


def resolve(schema: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    """Follow ``$ref`` into ``$defs``; sibling keywords (descriptions) are kept."""
    while "$ref" in schema:
        target = root["$defs"][schema["$ref"].rsplit("/", 1)[-1]]
        schema = {**target, **{k: v for k, v in schema.items() if k != "$ref"}}
    return schema


def branches(schema: dict[str, Any], root: dict[str, Any]) -> list[dict[str, Any]]:
    schema = resolve(schema, root)
    if "anyOf" in schema:
        return [b for option in schema["anyOf"] for b in branches(option, root)]
    return [schema]


def _bounds(s: dict[str, Any], step: float) -> tuple[float | None, float | None]:
    lo = s.get("minimum", None if "exclusiveMinimum" not in s else s["exclusiveMinimum"] + step)
    hi = s.get("maximum", None if "exclusiveMaximum" not in s else s["exclusiveMaximum"] - step)
    return lo, hi


def _example_number(s: dict[str, Any], rich: bool) -> int | float:
    integer = s["type"] == "integer"
    lo, hi = _bounds(s, 1 if integer else 1e-3)
    if integer:
        lo_i = None if lo is None else int(lo)
        hi_i = None if hi is None else int(hi)
        if lo_i is not None and hi_i is not None:
            return lo_i + (hi_i - lo_i) // 2 if rich else lo_i
        if lo_i is not None:
            return lo_i + 7 if rich else lo_i
        return (hi_i - 7 if rich else hi_i) if hi_i is not None else (7 if rich else 0)
    # A rich number has a fraction; a minimal one is an integer, which "number" admits.
    if lo is not None and hi is not None:
        return (lo + hi) / 2 + (hi - lo) / 8 if rich else math.ceil(lo)
    if lo is not None:
        return lo + 0.25 if rich else math.ceil(lo)
    if hi is not None:
        return hi - 0.25 if rich else math.floor(hi)
    return 0.25 if rich else 0


def example(schema: dict[str, Any], root: dict[str, Any], rich: bool) -> Json:
    """A valid document: ``rich`` fills every property with a non-null value and every array
    with one item; otherwise only required properties, null where allowed, empty arrays."""
    options = branches(schema, root)
    non_null = [b for b in options if b.get("type") != "null"]
    if not rich and len(non_null) < len(options):
        return None
    s = non_null[0]
    if "const" in s:
        return s["const"]
    if "enum" in s:
        return s["enum"][-1] if rich else s["enum"][0]
    kind = s["type"]
    if kind == "object":
        props: dict[str, Any] = s.get("properties", {})
        keys = list(props) if rich else list(s.get("required", []))
        doc = {k: example(props[k], root, rich) for k in keys}
        extra = s.get("additionalProperties")
        if rich and isinstance(extra, dict):
            doc["entry"] = example(extra, root, rich)
        return doc
    if kind == "array":
        prefix = [example(p, root, rich) for p in s.get("prefixItems", [])]
        n = max(s.get("minItems", 0), 1 if rich else 0) - len(prefix)
        return prefix + [example(s["items"], root, rich) for _ in range(max(n, 0))]
    if kind == "string":
        return "s" * max(s.get("minLength", 0), min(3 if rich else 1, s.get("maxLength", 3)))
    if kind == "boolean":
        return rich
    return _example_number(s, rich)


# --------------------------------------------------------------------------- mutations


@dataclass(frozen=True)
class Raw:
    """Text put into a payload verbatim: tokens ``json`` cannot write (1e3, 1e400, NaN)."""

    text: str


class _Remove:
    """Marks a property to delete."""


REMOVE = _Remove()


@dataclass(frozen=True)
class Case:
    """One generated invalid payload and what was done to the valid document."""

    label: str
    payload: bytes


def encode(doc: Json) -> bytes:
    raws: list[str] = []

    def swap(node: Json) -> Json:
        if isinstance(node, Raw):
            raws.append(node.text)
            return f"\x00raw{len(raws) - 1}\x00"
        if isinstance(node, dict):
            return {k: swap(v) for k, v in node.items()}
        if isinstance(node, list):
            return [swap(v) for v in node]
        return node

    text = json.dumps(swap(doc), separators=(",", ":"), allow_nan=False)
    for i, raw in enumerate(raws):
        text = text.replace(json.dumps(f"\x00raw{i}\x00"), raw)
    return text.encode()


def replaced(doc: Json, path: Where, value: Any) -> Json:
    if not path:
        return value
    out = copy.deepcopy(doc)
    node = out
    for part in path[:-1]:
        node = node[part]
    if value is REMOVE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _kind(value: Any) -> str:
    """JSON Schema type name of a value, with integral floats apart (see _is_integer)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, Raw):
        return "integral float"
    if isinstance(value, float):
        return "integral float" if value.is_integer() else "number"
    names: dict[type, str] = {str: "string", list: "array", dict: "object"}
    return names[type(value)]


def _allowed_kinds(options: list[dict[str, Any]]) -> set[str]:
    kinds = {b.get("type") for b in options}
    if "number" in kinds:
        kinds |= {"integer", "integral float"}
    return {k for k in kinds if isinstance(k, str)}


def _as_string(value: Json) -> str:
    # What lax parsing would coerce back: "0.25", "7", "true"; a string becomes a number.
    if isinstance(value, str | dict | list):
        return "text"
    return json.dumps(value)


def wrong_types(value: Json, options: list[dict[str, Any]]) -> Iterator[tuple[str, Any]]:
    allowed = _allowed_kinds(options)
    candidates: list[Any] = [None, True, 1, 0.5, 7.0, _as_string(value), [], {}]
    if "integer" in allowed and "number" not in allowed:
        candidates += [Raw("1e3"), 2.0**53]  # integral floats, exponent and plain form
    if "boolean" in allowed:
        candidates += [0]  # 1 and "true" are above
    for candidate in candidates:
        if _kind(candidate) not in allowed:
            shown = candidate.text if isinstance(candidate, Raw) else json.dumps(candidate)
            yield f"{_kind(candidate)} {shown}", candidate


def past_bounds(options: list[dict[str, Any]]) -> Iterator[tuple[str, Any]]:
    for s in options:
        kind = s.get("type")
        if kind in ("integer", "number"):
            integer = kind == "integer"
            if "minimum" in s:
                m = s["minimum"]
                yield "below minimum", m - 1 if integer else math.nextafter(m, -math.inf)
            if "maximum" in s:
                m = s["maximum"]
                yield "above maximum", m + 1 if integer else math.nextafter(m, math.inf)
            if "exclusiveMinimum" in s:
                yield "at exclusiveMinimum", s["exclusiveMinimum"]
            if "exclusiveMaximum" in s:
                yield "at exclusiveMaximum", s["exclusiveMaximum"]
            for token in ("NaN", "Infinity", "-Infinity", "1e400"):
                yield f"token {token}", Raw(token)
        if kind == "string":
            if s.get("minLength", 0) > 0:
                yield "shorter than minLength", "x" * (s["minLength"] - 1)
            if "maxLength" in s:
                yield "longer than maxLength", "x" * (s["maxLength"] + 1)


def bad_enum(value: Json, options: list[dict[str, Any]]) -> Iterator[tuple[str, Any]]:
    for s in options:
        allowed = s.get("enum", [s["const"]] if "const" in s else None)
        if allowed is None or not isinstance(value, str):
            continue
        for candidate in (value.upper(), value + " ", "no_such_value"):
            if candidate not in allowed:
                yield f"not in enum {candidate!r}", candidate


def mutations(
    doc: Json, schema: dict[str, Any], root: dict[str, Any], path: Where = ()
) -> Iterator[tuple[Where, str, Any]]:
    """Every (location, what, replacement) the schema forbids, walking ``doc`` with it."""
    options = branches(schema, root)
    for what, value in [*wrong_types(doc, options), *bad_enum(doc, options)]:
        yield path, what, value
    for what, value in past_bounds(options):
        yield path, what, value
    matching = [b for b in options if _kind(doc) in _allowed_kinds([b])]
    for s in matching:
        if isinstance(doc, dict) and s.get("type") == "object":
            yield from _object_mutations(doc, s, root, path)
        if isinstance(doc, list) and s.get("type") == "array":
            yield from _array_mutations(doc, s, root, path)


def _object_mutations(
    doc: dict[str, Any], s: dict[str, Any], root: dict[str, Any], path: Where
) -> Iterator[tuple[Where, str, Any]]:
    for name in s.get("required", []):
        yield (*path, name), "missing required", REMOVE
    extra = s.get("additionalProperties", True)
    if extra is False:
        yield (*path, "unexpected"), "unknown property", 1
    props: dict[str, Any] = s.get("properties", {})
    for name, value in doc.items():
        sub = props.get(name, extra if isinstance(extra, dict) else None)
        if sub is not None:
            yield from mutations(value, sub, root, (*path, name))


def _array_mutations(
    doc: list[Any], s: dict[str, Any], root: dict[str, Any], path: Where
) -> Iterator[tuple[Where, str, Any]]:
    item = doc[0] if doc else example(s["items"], root, rich=True)
    if "maxItems" in s:
        yield path, "more than maxItems", [item] * (s["maxItems"] + 1)
    if s.get("minItems", 0) > 0:
        yield path, "fewer than minItems", [item] * (s["minItems"] - 1)
    prefix = s.get("prefixItems", [])
    for i, value in enumerate(doc):
        sub = prefix[i] if i < len(prefix) else s.get("items")
        if isinstance(sub, dict):
            yield from mutations(value, sub, root, (*path, i))


def valid_documents(topic: Topic[Any]) -> dict[str, Json]:
    schema = schema_of(topic)
    return {"rich": example(schema, schema, True), "minimal": example(schema, schema, False)}


def invalid_cases(topic: Topic[Any]) -> list[Case]:
    """The generated invalid payloads of a topic, distinct, in a fixed order."""
    schema = schema_of(topic)
    doc = valid_documents(topic)["rich"]
    cases: dict[bytes, Case] = {}
    for path, what, value in mutations(doc, schema, schema):
        where = ".".join(str(p) for p in path) or "(root)"
        payload = encode(replaced(doc, path, value))
        cases.setdefault(payload, Case(f"{where}: {what}", payload))
    return list(cases.values())


CASES = {topic.suffix: invalid_cases(topic) for topic in TOPICS}
IDS = [t.suffix for t in TOPICS]

# --------------------------------------------------------------------------- the generator


def test_every_exported_schema_states_the_strict_rule() -> None:
    for topic in TOPICS:
        assert schema_of(topic)["$comment"] == STRICT_COMMENT, topic.schema_name


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_the_generator_reaches_every_property_and_every_kind(topic: Topic[Any]) -> None:
    """Each property of the valid document is broken at least once, in each applicable way."""
    labels = [c.label for c in CASES[topic.suffix]]
    schema = schema_of(topic)
    doc = valid_documents(topic)["rich"]

    def paths(node: Json, prefix: str) -> Iterator[str]:
        if isinstance(node, dict):
            for k, v in node.items():
                yield f"{prefix}{k}"
                yield from paths(v, f"{prefix}{k}.")

    for where in paths(doc, ""):
        assert any(label.startswith(f"{where}: ") for label in labels), where
    for what in ("null", "missing required", "unknown property", "string", "array"):
        assert any(f": {what}" in label for label in labels), what
    for name, sub in schema["properties"].items():
        if any(b.get("type") == "number" for b in branches(sub, schema)):
            assert f"{name}: string {json.dumps(json.dumps(doc[name]))}" in labels, name
            assert f"{name}: token NaN" in labels, name


def test_how_many_payloads_the_generator_makes() -> None:
    counts = {suffix: len(cases) for suffix, cases in CASES.items()}
    print(f"strict wire: {sum(counts.values())} invalid payloads over {len(counts)} topics:")
    for suffix, n in counts.items():
        print(f"  {suffix}: {n}")
    assert min(counts.values()) >= 30


# --------------------------------------------------------------------------- (a) and (b)


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_valid_documents_pass_model_and_schema(topic: Topic[Any]) -> None:
    for name, doc in valid_documents(topic).items():
        payload = encode(doc)
        assert schema_accepts(topic, payload), name
        assert model_accepts(topic, payload), name
        # What a service writes is valid against the same schema, byte for byte through JSON.
        written = topic.model.model_validate_json(payload).model_dump_json().encode()
        assert schema_accepts(topic, written), name
        assert topic.model.model_validate_json(written) == topic.model.model_validate_json(payload)


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_the_model_refuses_every_generated_payload(topic: Topic[Any]) -> None:
    accepted = [c.label for c in CASES[topic.suffix] if model_accepts(topic, c.payload)]
    assert accepted == []


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_the_schema_refuses_every_generated_payload(topic: Topic[Any]) -> None:
    accepted = [c.label for c in CASES[topic.suffix] if schema_accepts(topic, c.payload)]
    assert accepted == []


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_a_stock_validator_differs_only_where_the_comment_says(topic: Topic[Any]) -> None:
    """Stock 2020-12 lets integral floats into integer fields and numbers past a double
    through; nothing else the wire refuses."""
    through = [c.label for c in CASES[topic.suffix] if schema_accepts(topic, c.payload, stock=True)]
    assert through, "the comment's rule would then be unneeded"
    assert all("integral float" in x or "token 1e400" in x for x in through), through


def test_a_wheel_speed_or_deadline_sent_as_a_string_is_refused() -> None:
    """The case that made the wire strict: lax parsing drove the wheels from "0.25"."""
    doc = valid_documents(MOTION_COMMAND)["rich"]
    for field, text in (("left_wheel_mps", "0.25"), ("deadline_ns", "1700000000000000000")):
        payload = encode(replaced(doc, (field,), text))
        assert not model_accepts(MOTION_COMMAND, payload), field
        assert not schema_accepts(MOTION_COMMAND, payload), field
    for field, value in (("emergency_stop", 1), ("emergency_stop", "true"), ("deadline_ns", 1.0)):
        assert not model_accepts(MOTION_COMMAND, encode(replaced(doc, (field,), value))), field


# --------------------------------------------------------------------------- (c) on zenoh


@pytest.fixture(scope="module")
def buses() -> Iterator[tuple[Bus, Bus]]:
    """A hub, a sender and a receiver on loopback, shared by the topics of this module."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), source="hub")
    robot_id = "s" + uuid.uuid4().hex[:10]
    sender = Bus.open(peer_settings(endpoint), robot_id, source="sender")
    receiver = Bus.open(peer_settings(endpoint), robot_id, source="receiver")
    try:
        yield sender, receiver
    finally:
        for bus in (receiver, sender, hub):
            bus.close()


def _valid_payload(topic: Topic[Any], seq: int) -> bytes:
    doc = valid_documents(topic)["rich"]
    return encode(replaced(doc, ("header", "seq"), seq))


def _arrived(receiver: Bus, inbox: Inbox[Any], want: int, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while inbox.received < want and time.monotonic() < deadline:
        receiver.wait(0.05)
        time.sleep(0.0002)  # let the callback thread land the second sample
    return inbox.received >= want


@pytest.mark.parametrize("topic", TOPICS, ids=IDS)
def test_an_inbox_drops_each_one_and_the_next_valid_message_arrives(
    buses: tuple[Bus, Bus], topic: Topic[Any]
) -> None:
    sender, receiver = buses
    inbox = receiver.subscribe(topic)
    key, encoding = topic.key(sender.robot_id), f"application/json;{topic.schema_name}"
    try:
        # Discovery takes a moment: send valid probes until one is heard, then let any
        # probe still in flight land before taking the baseline.
        def heard() -> bool:
            sender.put_raw(key, _valid_payload(topic, 0), encoding)
            return bool(inbox.poll())

        wait_for(heard)
        time.sleep(0.2)
        inbox.poll()
        for name, doc in valid_documents(topic).items():
            before = inbox.received
            sender.put_raw(key, encode(doc), encoding, block=True)
            assert _arrived(receiver, inbox, before + 1), name
            assert [r.msg for r in inbox.poll()] == [topic.model.model_validate_json(encode(doc))]
        misses: list[str] = []
        for seq, case in enumerate(CASES[topic.suffix], start=1):
            before_received, before_invalid = inbox.received, inbox.invalid
            sender.put_raw(key, case.payload, encoding, block=True)
            sender.put_raw(key, _valid_payload(topic, seq), encoding, block=True)
            arrived = _arrived(receiver, inbox, before_received + 2)
            got = [r.msg.header.seq for r in inbox.poll()]
            if not (arrived and got == [seq] and inbox.invalid == before_invalid + 1):
                misses.append(
                    f"{case.label}: valid seqs {got}, invalid +{inbox.invalid - before_invalid}"
                )
        assert misses == []
        assert inbox.dropped == 0
    finally:
        receiver.unsubscribe(inbox)
