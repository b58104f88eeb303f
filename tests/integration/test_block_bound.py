"""A BLOCK publisher behind a frozen subscriber waits at most the bus's bound, then goes on.

The subscriber is a separate process, stopped with SIGSTOP (as ``docker pause`` does): the
kernel keeps accepting its bytes until the socket buffers are full, then zenoh's queue
towards it fills and a BLOCK put waits. After ``wait_before_close`` (set by the bus) zenoh
closes that transport and puts return at once again.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import zenoh

from services.common.bus import BLOCK_WAIT_BEFORE_CLOSE_US
from tests.helpers import wait_for

PAYLOAD = b"x" * 60_000  # one message per batch (zenoh's batch is 65,535 bytes)
_SUBSCRIBER = """
import sys, time
from services.common.bus import Bus
from tests.helpers import peer_settings
bus = Bus.open(peer_settings(sys.argv[1]), sys.argv[2], "frozen")
bus.subscribe_raw(sys.argv[3])
print("ready", flush=True)
time.sleep(600)
"""


def test_a_put_waits_at_most_the_bound_behind_a_frozen_subscriber(make_bus, robot_id, hub_endpoint):
    key = f"lfr/{robot_id}/bulk"
    # The with block closes the child's pipe and reaps it, whatever the test does.
    with subprocess.Popen(
        [sys.executable, "-c", _SUBSCRIBER, hub_endpoint, robot_id, key], stdout=subprocess.PIPE
    ) as child:
        try:
            assert child.stdout is not None and child.stdout.readline().strip() == b"ready"
            bus = make_bus("bulk")
            pub = bus.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
            wait_for(lambda: pub.matching_status.matching, timeout_s=10)
            os.kill(child.pid, signal.SIGSTOP)
            longest_s, end = 0.0, time.monotonic() + 30.0
            while time.monotonic() < end and pub.matching_status.matching:
                start = time.monotonic()
                pub.put(PAYLOAD)
                longest_s = max(longest_s, time.monotonic() - start)
            bound_s = BLOCK_WAIT_BEFORE_CLOSE_US / 1e6
            print(f"longest put {longest_s:.3f} s with the bound at {bound_s:g} s")
            assert not pub.matching_status.matching  # zenoh gave the frozen peer up
            assert 0.5 * bound_s <= longest_s <= bound_s + 0.5  # it blocked, and only that long
            start = time.monotonic()
            for _ in range(100):
                pub.put(PAYLOAD)
            assert time.monotonic() - start < 1.0  # the loop goes on at full speed
        finally:
            child.kill()
            child.wait(10)
