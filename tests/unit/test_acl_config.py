"""The secure router's ACL (config/zenoh/secure/router.json5) against the topic registry.

Each policy must grant what schemas/topics.py (one publisher per key) and the services'
SUBSCRIBES constants say, nothing more. The file is parsed by zenoh itself, so a key zenoh
would reject fails here too. Grants are (message, flow, key_expr) triples of allow rules.
"""

from __future__ import annotations

import importlib
import json
import re
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import zenoh

from schemas.topics import DEFAULT_ROBOT_ID, MOTION_COMMAND, TOPICS, Topic, alive_key, robot_prefix
from services.registry import BUS_CLIENTS, BY_NAME

REPO = Path(__file__).resolve().parents[2]
ROUTER_FILE = REPO / "config" / "zenoh" / "secure" / "router.json5"
MAKE_CERTS = REPO / "scripts" / "make-certs.sh"
# No certificate: it would publish recorded keys owned by other services (compose.secure.yaml).
NO_IDENTITY = {"replay"}
# Identities without a service module: the operator's zero request and the read-only monitor.
EXTRA_IDENTITIES = {"operator", "monitor"}
Grant = tuple[str, str, str]


@cache
def router(key: str) -> Any:
    return json.loads(zenoh.Config.from_file(str(ROUTER_FILE)).get_json(key))


def acl() -> dict[str, Any]:
    return router("access_control")  # type: ignore[no-any-return]


def any_robot(key: str) -> str:
    """``lfr/r1/x`` → ``lfr/*/x``: the ACL grants a key for every robot id."""
    return "lfr/*/" + key.removeprefix(robot_prefix(DEFAULT_ROBOT_ID) + "/")


def topic_key(topic: Topic[Any]) -> str:
    return any_robot(topic.key())


def subjects() -> list[str]:
    return [s["id"] for s in acl()["subjects"]]


def grants(subject: str) -> set[Grant]:
    rules = {r["id"]: r for r in acl()["rules"]}
    return {
        (message, flow, key)
        for policy in acl()["policies"]
        if subject in policy["subjects"]
        for rule in map(rules.__getitem__, policy["rules"])
        for message in rule["messages"]
        for flow in rule["flows"]
        for key in rule["key_exprs"]
    }


def keys(subject: str, message: str, flow: str) -> set[str]:
    return {k for m, f, k in grants(subject) if (m, f) == (message, flow)}


def module(service: str) -> ModuleType:
    return importlib.import_module(BY_NAME[service].main_module)


def puts_on(key: str) -> set[str]:
    """Subjects with a put-ingress rule whose key expression intersects ``key``."""
    target = zenoh.KeyExpr(key)
    return {
        s
        for s in subjects()
        if any(zenoh.KeyExpr(k).intersects(target) for k in keys(s, "put", "ingress"))
    }


def test_transport_is_tls_only_default_deny_and_undiscoverable() -> None:
    assert router("mode") == "router"
    assert router("access_control/enabled") is True
    assert router("access_control/default_permission") == "deny"
    assert all(r["permission"] == "allow" for r in acl()["rules"])
    assert router("listen/endpoints") and all(
        e.startswith("tls/") for e in router("listen/endpoints")
    )
    assert router("scouting/multicast/enabled") is False
    assert router("scouting/gossip/enabled") is False
    assert router("adminspace/enabled") is False
    tls = router("transport/link/tls")
    assert tls["enable_mtls"] is True and tls["close_link_on_expiration"] is True
    assert all(tls[k] for k in ("root_ca_certificate", "listen_certificate", "listen_private_key"))


def test_rules_subjects_and_policies_reference_each_other_exactly() -> None:
    rule_ids = [r["id"] for r in acl()["rules"]]
    policies = acl()["policies"]
    used = {rid for p in policies for rid in p["rules"]}
    assert len(rule_ids) == len(set(rule_ids))
    assert used == set(rule_ids), "a policy names a missing rule, or a rule is unused"
    # One policy per subject, so a subject's rights are read in one place.
    assert sorted(s for p in policies for s in p["subjects"]) == sorted(subjects())


def test_every_subject_is_one_certificate_cn_over_tls() -> None:
    cns = [cn for s in acl()["subjects"] for cn in s["cert_common_names"]]
    assert len(cns) == len(set(cns))
    for subject in acl()["subjects"]:
        assert subject["cert_common_names"] == [subject["id"]]
        assert subject["link_protocols"] == ["tls"]
        assert not (subject["interfaces"] or subject["usernames"] or subject["zids"])


def test_identities_are_the_services_and_the_certificates() -> None:
    assert set(subjects()) == (set(BUS_CLIENTS) - NO_IDENTITY) | EXTRA_IDENTITIES
    assert {t.publisher for t in TOPICS} <= set(subjects())
    script = MAKE_CERTS.read_text()
    match = re.search(r"^DEFAULT_IDENTITIES=\(([^)]*)\)", script, re.MULTILINE)
    assert match is not None
    assert sorted(match.group(1).split()) == sorted({*subjects(), "router"})


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.suffix)
def test_each_topic_is_put_only_by_its_publisher(topic: Topic[Any]) -> None:
    assert puts_on(topic_key(topic)) == {topic.publisher}


def test_only_motion_commands_and_only_gateway_reports_the_follower() -> None:
    assert puts_on(topic_key(MOTION_COMMAND)) == {"motion"}
    assert puts_on("lfr/*/follower/**") == {"gateway"}


@pytest.mark.parametrize("subject", sorted(set(BUS_CLIENTS) - NO_IDENTITY | EXTRA_IDENTITIES))
def test_publish_grants_are_the_registry_keys(subject: str) -> None:
    owned = {topic_key(t) for t in TOPICS if t.publisher == subject}
    if subject in BUS_CLIENTS:  # the registry and the module's PUBLISHES agree
        assert {topic_key(t) for t in module(subject).PUBLISHES} == owned
    assert keys(subject, "put", "ingress") == owned
    # A declared publisher learns of matching subscribers on its own keys only.
    assert keys(subject, "declare_subscriber", "egress") == owned


@pytest.mark.parametrize("service", sorted(set(BUS_CLIENTS) - NO_IDENTITY))
def test_subscribe_grants_are_the_service_subscribes(service: str) -> None:
    wanted = {
        k.replace("<robot_id>", "*") if isinstance(k, str) else topic_key(k)
        for k in module(service).SUBSCRIBES
    }
    assert keys(service, "declare_subscriber", "ingress") == wanted
    assert keys(service, "put", "egress") == wanted


@pytest.mark.parametrize("subject", sorted(set(BUS_CLIENTS) - NO_IDENTITY | EXTRA_IDENTITIES))
def test_no_grant_beyond_pubsub_and_own_liveliness(subject: str) -> None:
    pubsub = {("put", "ingress"), ("put", "egress")}
    pubsub |= {("declare_subscriber", "ingress"), ("declare_subscriber", "egress")}
    other = {(m, f, k) for m, f, k in grants(subject) if (m, f) not in pubsub}
    own_token = {("liveliness_token", "ingress", any_robot(alive_key(subject)))}
    if subject == "monitor":  # watches every token, declares none, puts nothing
        alive = any_robot(alive_key("**"))
        assert other == {
            ("declare_liveliness_subscriber", "ingress", alive),
            ("liveliness_query", "ingress", alive),
            ("liveliness_token", "egress", alive),
            ("reply", "egress", alive),
        }
        reads = keys(subject, "declare_subscriber", "ingress")
        assert keys(subject, "put", "egress") == reads
        for topic in TOPICS:  # lfr watch may look at any key
            assert any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(topic_key(topic))) for k in reads)
    else:
        assert other == (own_token if subject in BUS_CLIENTS else set())
