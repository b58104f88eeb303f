"""How the model-firmware follower starts and answers a port open (pure).

World time 0 lies on the wall clock either at the shared ``scenario_start_ns`` (the simulated
leader devices count from it too) or at the looping session's phase. A TCP connection is a
port open, which resets a Mega: the READY comes only after the bootloader's time
(:class:`PortOpenReset`); sent at once it could arrive while the host's serial open still
flushes its input, and be lost. The model path's SimTruth comes from :func:`model_truth`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.messages import Header, SimTruth
from services.scenario import Scenario, World, loop_phase_s
from services.sim_follower import truth as tr
from services.sim_follower.simulator import SimParams, Simulator, Truth

# The real board's bootloader takes about 1 s; a short delay keeps reconnects quick.
BOOT_DELAY_NS = 200_000_000


def since_start_ns(scenario: Scenario, start_ns: int | None, wall_ns: int) -> int:
    """How long [ns] world time 0 lies before ``wall_ns`` (negative: still to come)."""
    if start_ns is None:
        return round(loop_phase_s(scenario, wall_ns) * 1e9)
    return wall_ns - start_ns


def make_simulator(
    scenario: Scenario,
    params: SimParams,
    seed: int,
    step_hz: float,
    mono_ns: int,
    since_start_ns: int,
) -> Simulator:
    """The simulator for ``scenario``, its world time 0 ``since_start_ns`` before ``mono_ns``."""
    world = scenario.world if scenario.world is not None else World()
    period = scenario.duration_s if scenario.loop else None
    # The firmware checks its watchdog once per world step.
    params = params.model_copy(update={"control_period_s": 1.0 / step_hz})
    sim = Simulator(world, params, np.random.default_rng(seed), start_ns=mono_ns, period_s=period)
    # Set after construction: a start still in the future would put the simulator's first
    # step before its boot (world time is negative until then).
    sim.start_ns = mono_ns - since_start_ns
    return sim


def model_truth(sim: Simulator, truth: Truth, header: Header, mono_ns: int) -> SimTruth:
    """Ground truth on the wire; the last command's age from the simulator's clock."""
    last = sim.firmware.last_command_ns
    return tr.truth_message(
        truth,
        header,
        world=sim.world,
        segments=sim.segments,
        footprint=sim.params.robot.footprint,
        last_command_age_s=None if last is None else max(0, mono_ns - last) / 1e9,
        commands_received=sim.firmware.commands_received,
    )


@dataclass(slots=True)
class PortOpenReset:
    """The READY owed after a port open, held back for the bootloader's time."""

    delay_ns: int = BOOT_DELAY_NS
    due_ns: int | None = None
    ready: bytes = b""

    @property
    def booting(self) -> bool:
        """True while the board neither listens nor talks."""
        return self.due_ns is not None

    def opened(self, mono_ns: int, ready: bytes) -> None:
        """A connection: the board resets; ``ready`` goes out after the delay."""
        self.due_ns, self.ready = mono_ns + self.delay_ns, b"\x00" + ready  # 0x00 ends noise

    def due(self, mono_ns: int) -> bytes:
        """The READY bytes once they are due (then the board runs), else nothing."""
        if self.due_ns is None or mono_ns < self.due_ns:
            return b""
        self.due_ns = None
        return self.ready
