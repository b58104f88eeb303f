"""The bus over real zenoh on loopback: typed round trip, invalid input counted and dropped."""

from __future__ import annotations

import threading
import time
from typing import Any

from schemas.topics import FORCE, STEP_LENGTH
from services.common.bus import sleep_decoding
from tests.helpers import wait_for
from tests.messages import force_sample, step_length


def test_typed_round_trip_keeps_order_and_sequence(make_bus, robot_id):
    sub_bus, pub_bus = make_bus("sub"), make_bus("pub")
    inbox = sub_bus.subscribe(FORCE)
    pub = pub_bus.publisher(FORCE)
    got: list[Any] = []

    def send_until_heard():
        pub.put(force_sample(pub.header(), fx_n=-1.0))
        got.extend(inbox.poll())
        return got

    wait_for(send_until_heard)  # discovery takes a moment
    for i in range(50):
        pub.put(force_sample(pub.header(), fx_n=float(i)))
    wait_for(lambda: got.extend(inbox.poll()) or (got and got[-1].msg.fx_n == 49.0))
    tail = [r.msg for r in got if r.msg.fx_n >= 0]
    assert [m.fx_n for m in tail] == [float(i) for i in range(50)]
    seqs = [m.header.seq for m in tail]
    assert seqs == list(range(seqs[0], seqs[0] + 50))
    assert all(r.key == f"lfr/{robot_id}/leader/force" for r in got)
    assert inbox.invalid == 0


def test_invalid_payloads_are_counted_and_dropped_while_valid_ones_flow(make_bus, robot_id):
    sub_bus, pub_bus = make_bus("sub"), make_bus("pub")
    inbox = sub_bus.subscribe(STEP_LENGTH)
    pub = pub_bus.publisher(STEP_LENGTH)
    key = f"lfr/{robot_id}/leader/step_length"

    wait_for(lambda: pub.put(step_length(pub.header(), step_length_mm=1.0)) or inbox.poll())
    bad = [b"{not json", b'{"header": 3}', b'{"step_length_mm": "x"}', b"\xff" * 10, b""]
    for payload in bad:
        pub_bus.put_raw(key, payload, "application/json")
        pub.put(step_length(pub.header(), step_length_mm=200.0))
    heard: list[Any] = []
    after = lambda: [r for r in heard if r.msg.step_length_mm == 200.0]  # noqa: E731
    wait_for(lambda: heard.extend(inbox.poll()) or len(after()) >= len(bad))
    assert len(after()) == len(bad)
    wait_for(lambda: inbox.poll() == [] and inbox.invalid == len(bad))


def test_publisher_rejects_wrong_model(make_bus):
    bus = make_bus("pub")
    pub = bus.publisher(FORCE)
    wrong = step_length(pub.header())
    try:
        pub.put(wrong)
    except TypeError as exc:
        assert "ForceSample" in str(exc)
    else:
        raise AssertionError("a StepLength was published on leader/force")


def test_sleep_decoding_decodes_while_waiting_and_returns_on_time_or_stop(make_bus):
    sub_bus, pub_bus = make_bus("sub"), make_bus("pub")
    inbox = sub_bus.subscribe(FORCE)
    pub = pub_bus.publisher(FORCE)
    wait_for(lambda: pub.put(force_sample(pub.header(), fx_n=-1.0)) or inbox.poll())
    stop = threading.Event()

    def publish_during_the_sleep() -> None:
        for i in range(20):
            pub.put(force_sample(pub.header(), fx_n=float(i)))
            time.sleep(0.005)

    sender = threading.Thread(target=publish_during_the_sleep)
    start_s = time.monotonic()
    sender.start()
    sleep_decoding([inbox], stop, start_s + 0.5, 0.01)
    slept_s = time.monotonic() - start_s
    sender.join()
    # Everything sent while it slept was decoded by it: nothing left queued, the newest kept.
    assert 0.5 <= slept_s < 1.5
    assert inbox.pending() == 0 and inbox.last is not None and inbox.last.msg.fx_n == 19.0
    assert inbox.invalid == 0

    threading.Timer(0.05, stop.set).start()
    start_s = time.monotonic()
    sleep_decoding([inbox], stop, start_s + 10.0, 0.01)
    assert time.monotonic() - start_s < 5.0, "a set stop ends the sleep"
