"""intention: the live operating-intention estimator (paper §3–4).

Subscribes: leader/force, leader/step_length, follower/obstacle.
Publishes:  intention/estimate at ``rate_hz`` (5 Hz as in the paper), and
            intention/misoperation whenever an episode of history overriding the input closes.
Config:     config/intention.yaml; the estimator's parameters from ``estimator_file``
            (config/estimator.yaml) unless given inline under ``estimator``.
"""

from __future__ import annotations

import threading
import time

from pydantic import Field

from schemas.freshness import DEFAULT_CLOCK_TOLERANCE_S
from schemas.topics import ESTIMATE, FORCE, MISOPERATION, OBSTACLE, STEP_LENGTH
from services.common.bus import Bus, sleep_decoding
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ConfigError, ServiceSettings, resolve_config_file
from services.intention.estimator import LiveEstimator
from services.intention.inputs import FreezeWatch, gather
from services.intention.params import EstimatorParams, ParamsError, load_params
from services.intention.wire import episode_message, estimate_message

NAME = "intention"
SUBSCRIBES = (FORCE, STEP_LENGTH, OBSTACLE)
PUBLISHES = (ESTIMATE, MISOPERATION)


class IntentionSettings(ServiceSettings):
    rate_hz: float = Field(default=5.0, gt=0, le=2000, description="Estimate rate [Hz]")
    input_poll_s: float = Field(default=0.01, gt=0, le=1, description="Input decode period [s]")
    max_input_age_s: float = Field(
        default=0.5, gt=0, description="Inputs older than this give a stale stop [s]"
    )
    clock_tolerance_s: float = Field(
        default=DEFAULT_CLOCK_TOLERANCE_S,
        ge=0,
        description="Inputs stamped further ahead of this host's clock give a stale stop [s]",
    )
    estimator_file: str = Field(
        default="estimator.yaml", description="Estimator parameters, relative to the config dir"
    )
    estimator: EstimatorParams | None = Field(
        default=None, description="Inline estimator parameters (override estimator_file)"
    )
    frozen_force_after_s: float | None = Field(
        default=None,
        gt=0,
        description="Stop when the six force values stay bit-identical this long [s] (a frozen "
        "sensor); null disables it. About 0.5 on hardware; the sim's noise never trips it.",
    )


def estimator_params(settings: IntentionSettings) -> EstimatorParams:
    if settings.estimator is not None:
        return settings.estimator
    try:
        return load_params(resolve_config_file(settings.estimator_file))
    except ParamsError as exc:
        raise ConfigError(str(exc)) from exc


def serve(settings: IntentionSettings, bus: Bus, stop: threading.Event) -> None:
    estimator = LiveEstimator(estimator_params(settings))
    forces, steps, obstacles = (bus.subscribe(t) for t in SUBSCRIBES)
    estimates, episodes = bus.publisher(ESTIMATE), bus.publisher(MISOPERATION)
    period_s = 1.0 / settings.rate_hz
    next_s = time.monotonic()
    freeze = FreezeWatch()
    while not stop.is_set():
        now = now_ns()
        force, step, obstacle = (
            None if r is None else r.msg for r in (i.latest() for i in (forces, steps, obstacles))
        )
        freeze = freeze.update(force)
        used = gather(
            force,
            step,
            obstacle,
            now,
            settings.max_input_age_s,
            unchanged_s=freeze.unchanged_s(force),
            frozen_after_s=settings.frozen_force_after_s,
            clock_tolerance_s=settings.clock_tolerance_s,
        )
        result = estimator.step(used.inputs, now)
        estimates.put(estimate_message(estimates.header(result.stamp_ns), result, used))
        if result.episode is not None:
            episodes.put(episode_message(episodes.header(result.episode.end_ns), result.episode))
        next_s = max(next_s + period_s, time.monotonic() - period_s)  # no catch-up bursts
        sleep_decoding((forces, steps, obstacles), stop, next_s, settings.input_poll_s)


main = main_for(NAME, IntentionSettings, serve)

if __name__ == "__main__":
    main()
