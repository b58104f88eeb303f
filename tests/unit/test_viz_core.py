"""The viz cores: bus messages with Foxglove times, the scene, the behavior map, the schemas."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from pydantic import BaseModel

from schemas.messages import (
    MESSAGE_MODELS,
    Behavior,
    DeviceStatus,
    IntentionEstimate,
    MisoperationEpisode,
    ObstaclePose,
    SimTruth,
)
from services.viz.foxglove_json import Time, time_json
from services.viz.scene import (
    BEHAVIOR_MAP_TOPIC,
    DERIVED_MODELS,
    SCENE_TOPIC,
    TRANSFORM_TOPIC,
    BehaviorMapPoint,
    Geometry,
    behavior_point,
    derived,
    follower_transform,
    outputs,
    ranges_scene,
    topics_fed,
    truth_scene,
)
from services.viz.wire import channel_schema, decode, is_stamp, to_foxglove
from tests import messages as msgs

STAMP_NS = 1_800_000_000_987_654_321  # above 2**53: a double rounds it to a 256 ns step
HEADER = msgs.header(STAMP_NS, seq=3)
GEOMETRY = Geometry()


def _refs(node: Any) -> list[str]:
    if isinstance(node, dict):
        return [v for k, v in node.items() if k == "$ref"] + [
            r for k, v in node.items() if k != "$ref" for r in _refs(v)
        ]
    if isinstance(node, list):
        return [r for item in node for r in _refs(item)]
    return []


def check_schema(schema: dict[str, Any]) -> jsonschema.Draft202012Validator:
    """What the Foxglove WebSocket protocol asks of a jsonschema channel schema."""
    assert schema["type"] == "object"
    assert all(ref.startswith("#/$defs/") for ref in _refs(schema))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_time_is_exact_where_a_double_is_not() -> None:
    assert float(STAMP_NS) != STAMP_NS
    assert time_json(STAMP_NS) == {"sec": 1_800_000_000, "nsec": 987_654_321}
    assert Time.of_ns(999_999_999) == Time(sec=0, nsec=999_999_999)


@pytest.mark.parametrize("model", MESSAGE_MODELS, ids=lambda m: m.__name__)
def test_every_wire_model_has_a_channel_schema_without_ns_stamps(model: type[BaseModel]) -> None:
    schema = channel_schema(model)
    check_schema(schema)
    assert schema["title"] == model.__name__
    objects = [schema, *schema["$defs"].values()]
    assert not [n for o in objects for n, p in o.get("properties", {}).items() if is_stamp(n, p)]
    assert "{sec, nsec}" in schema["$comment"]


def test_the_stamps_converted_are_the_time_fields_of_the_contract() -> None:
    # Each of these is a Unix-epoch time; a new `_ns` integer that is not one must be looked at.
    found = {
        name
        for model in MESSAGE_MODELS
        for obj in (model.model_json_schema(), *model.model_json_schema().get("$defs", {}).values())
        for name, prop in obj.get("properties", {}).items()
        if is_stamp(name, prop)
    }
    assert found == {
        "stamp_ns",
        "force_stamp_ns",
        "step_length_stamp_ns",
        "obstacle_stamp_ns",
        "start_stamp_ns",
        "end_stamp_ns",
        "deadline_ns",
    }


def _estimate(stale: bool = False) -> IntentionEstimate:
    return msgs.intention_estimate(
        HEADER,
        movement=None if stale else 0.5,
        arm=None if stale else 0.0,
        risk=None if stale else 0.9,
        movement_corrected=None if stale else 0.4,
        arm_corrected=None if stale else 0.1,
        risk_corrected=None if stale else 0.8,
        behavior=Behavior.STOP if stale else Behavior.AVOID_DURING_MOVEMENT,
        raw_behavior=Behavior.STOP if stale else Behavior.MOVE,
        stale=stale,
        force_stamp_ns=STAMP_NS - 1,
        obstacle_stamp_ns=0,
        oldest_input_age_s=None,
    )


EXAMPLES: list[BaseModel] = [
    _estimate(),
    MisoperationEpisode(
        header=HEADER,
        start_stamp_ns=STAMP_NS - 10**9,
        end_stamp_ns=STAMP_NS,
        duration_s=1.0,
        raw_behavior=Behavior.MOVE,
        kept_behavior=Behavior.STOP,
        samples=5,
    ),
    msgs.motion_command(HEADER, deadline_in_ns=1),
    # A counter named like a stamp is a counter: only the schema's stamp fields convert.
    DeviceStatus(header=HEADER, device="x", state="ok", counters={"wait_ns": 5}),
    msgs.step_length(HEADER, step_length_mm=None, markers_found=1, valid=False),
]


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
def test_a_message_on_its_channel_validates_and_keeps_everything_but_the_stamp_form(
    message: BaseModel,
) -> None:
    served = to_foxglove(message)
    check_schema(channel_schema(type(message))).validate(served)
    assert served["header"] == {"stamp": time_json(STAMP_NS), "seq": 3, "source": "test"}
    bus = message.model_dump(mode="json")
    rest = {k: v for k, v in bus.items() if not k.endswith("_ns") and k != "header"}
    assert {k: served[k] for k in rest} == rest


def test_stamps_by_name_and_nulls_stay_null() -> None:
    served = to_foxglove(EXAMPLES[0])
    assert served["force_stamp"] == time_json(STAMP_NS - 1)
    assert served["step_length_stamp"] is None
    assert served["obstacle_stamp"] == {"sec": 0, "nsec": 0}
    assert to_foxglove(EXAMPLES[2])["deadline"] == time_json(STAMP_NS + 1)
    assert to_foxglove(EXAMPLES[3])["counters"] == {"wait_ns": 5}


def test_decode_by_the_encoding_schema_name() -> None:
    payload = EXAMPLES[0].model_dump_json().encode()
    assert decode("application/json;IntentionEstimate", payload) == EXAMPLES[0]
    assert decode("application/json;NoSuchModel", payload) is None
    assert decode("text/plain", payload) is None
    with pytest.raises(ValueError):
        decode("application/json;ForceSample", payload)


def _truth(heading_rad: float = 0.0, colliding: bool = False) -> SimTruth:
    return msgs.sim_truth(
        HEADER,
        x_m=2.0,
        y_m=1.0,
        heading_rad=heading_rad,
        in_collision=colliding,
        obstacles=(ObstaclePose(kind="wall", x_m=0.0, y_m=3.0, radius_m=1.5),),
    )


@pytest.mark.parametrize("model", DERIVED_MODELS.values(), ids=lambda m: m.__name__)
def test_derived_schemas_are_plain_object_schemas(model: type[BaseModel]) -> None:
    check_schema(model.model_json_schema())


def test_the_transform_puts_the_follower_at_its_pose() -> None:
    tf = follower_transform(_truth(heading_rad=math.pi))
    assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "follower")
    assert (tf.translation.x, tf.translation.y) == (2.0, 1.0)
    assert tf.rotation.z == pytest.approx(1.0) and tf.rotation.w == pytest.approx(0.0, abs=1e-12)
    assert tf.timestamp == Time.of_ns(STAMP_NS)


def test_the_truth_scene_draws_obstacles_footprint_and_four_cones() -> None:
    obstacles, body = truth_scene(_truth(colliding=True), GEOMETRY).entities
    assert obstacles.frame_id == "world" and body.frame_id == "follower"
    (wall,) = obstacles.cylinders
    assert (wall.pose.position.x, wall.pose.position.y, wall.size.x) == (0.0, 3.0, 3.0)
    (cube,) = body.cubes
    assert (cube.size.x, cube.size.y) == (GEOMETRY.depth_m, GEOMETRY.width_m)
    assert cube.color.r > cube.color.b  # in collision: drawn red
    front = body.lines[0].points
    assert (front[0].x, front[0].y) == (GEOMETRY.depth_m / 2, 0.0)  # mounted mid front side
    half = math.radians(GEOMETRY.sensor_fov_deg) / 2
    edge = front[1]
    assert math.atan2(edge.y, edge.x - front[0].x) == pytest.approx(-half)
    assert math.hypot(edge.x - front[0].x, edge.y) == pytest.approx(GEOMETRY.sensor_range_m)
    left = body.lines[2].points[0]
    assert (left.x, left.y) == (0.0, GEOMETRY.width_m / 2)


def test_ranges_draw_only_valid_readings_at_their_distance() -> None:
    right, front = msgs.range_reading("right", 0.5), msgs.range_reading("front", None)
    readings = msgs.range_readings(HEADER, sensors=(right, front))
    (entity,) = ranges_scene(readings, GEOMETRY).entities
    ray, arc = entity.lines
    assert (ray.points[1].x, ray.points[1].y) == pytest.approx((0.0, -GEOMETRY.width_m / 2 - 0.5))
    assert all(
        math.hypot(p.x, p.y + GEOMETRY.width_m / 2) == pytest.approx(0.5) for p in arc.points
    )
    assert [t.text for t in entity.texts] == ["right 0.50 m"]
    empty = msgs.range_readings(HEADER, sensors=readings.sensors[1:])
    assert ranges_scene(empty, GEOMETRY).entities[0].lines == ()


def test_the_behavior_map_point_is_flat_with_codes_in_behavior_order() -> None:
    point = behavior_point(_estimate())
    assert (point.movement_corrected, point.arm_corrected, point.risk_corrected) == (0.4, 0.1, 0.8)
    assert (point.behavior_code, point.raw_behavior_code) == (1, 0)
    stale = behavior_point(_estimate(stale=True))
    assert stale.movement is None and stale.behavior_code == list(Behavior).index(Behavior.STOP)


def test_outputs_are_the_key_channel_then_the_derived_ones() -> None:
    found = outputs("lfr/r1/sim/truth", _truth(), GEOMETRY)
    assert [o.topic for o in found] == ["lfr/r1/sim/truth", TRANSFORM_TOPIC, SCENE_TOPIC]
    assert {o.time_ns for o in found} == {STAMP_NS}
    for out in found:
        check_schema(out.schema()).validate(json.loads(json.dumps(out.json)))
    assert [o.topic for o in outputs("k", _estimate(), GEOMETRY)][1:] == [BEHAVIOR_MAP_TOPIC]
    assert derived(EXAMPLES[4], GEOMETRY) == []


@pytest.mark.parametrize(
    "message", [_truth(), _estimate(), *EXAMPLES], ids=lambda m: type(m).__name__
)
def test_topics_fed_are_those_outputs_puts_on(message: BaseModel) -> None:
    encoding = f"application/json;{type(message).__name__}"
    made = [o.topic for o in outputs("k", message, GEOMETRY)]  # type: ignore[arg-type]
    assert topics_fed("k", encoding) == tuple(made)


LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "lfr-layout.json"


def _panels(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_the_shipped_layout_shows_what_the_viz_serves() -> None:
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    assert sorted(_panels(layout["layout"])) == sorted(config)
    assert {p.partition("!")[0] for p in config} == {
        "3D",
        "Plot",
        "StateTransitions",
        "RawMessages",
    }
    fields = BehaviorMapPoint.model_fields
    paths = [
        path["value"] for panel in config.values() if "paths" in panel for path in panel["paths"]
    ]
    assert len(paths) == 8  # three corrected, three raw, the two behaviors
    for path in paths:
        topic, _, field = path.partition(".")
        assert topic == BEHAVIOR_MAP_TOPIC and field in fields, path
    scene = next(c for p, c in config.items() if p.startswith("3D!"))
    assert set(scene["topics"]) == {SCENE_TOPIC, TRANSFORM_TOPIC}
    assert scene["followTf"] == "world"
    raw = next(c for p, c in config.items() if p.startswith("RawMessages!"))
    assert raw["topicPath"] == "lfr/r1/intention/estimate"
