"""The model follower's start: world time 0 on the wall clock, and the READY held for the boot."""

from __future__ import annotations

from schemas.messages import Header
from services.scenario import Scenario
from services.sim_follower.launch import (
    BOOT_DELAY_NS,
    PortOpenReset,
    make_simulator,
    model_truth,
)
from services.sim_follower.simulator import SimParams

MS = 1_000_000
SCENARIO = Scenario.model_validate(
    {
        "name": "still",
        "segments": [
            {
                "label": "stand",
                "duration_s": 10.0,
                "intention": "stop",
                "force_n": [0.0, 0.0, 0.0],
                "step_length_mm": 0.0,
            }
        ],
    }
)


def test_ready_waits_for_the_boot_and_goes_out_once() -> None:
    reset = PortOpenReset()
    assert not reset.booting and reset.due(0) == b""
    reset.opened(1_000 * MS, b"READY")
    assert reset.booting and reset.due(1_000 * MS + BOOT_DELAY_NS - 1) == b""
    assert reset.due(1_000 * MS + BOOT_DELAY_NS) == b"\x00READY"  # a 0x00 ends line noise
    assert not reset.booting and reset.due(2_000 * MS) == b""


def test_simulator_world_time_counts_from_the_given_start() -> None:
    sim = make_simulator(SCENARIO, SimParams(), 0, 100.0, 5_000 * MS, 2_000 * MS)
    assert sim.start_ns == 3_000 * MS  # world time 0 lay 2 s before now
    assert sim.params.control_period_s == 0.01  # the watchdog is checked once per step
    msg = model_truth(sim, sim.truth(5_000 * MS), Header(stamp_ns=1, seq=0, source="t"), 0)
    assert msg.last_command_age_s is None and msg.commands_received == 0
