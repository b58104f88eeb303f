"""``lfr campaign`` and ``lfr tune``: estimation quality on seeded operator sessions (issue 8).

    lfr campaign [--seeds 1000-1199] [--config FILE] [--methods paper,adaptive,...]
                 [--report FILE.md] [--plots DIR] [--sim [--sim-seeds 1000-1039]]
    lfr tune --method paper|adaptive --output FILE.yaml [--config FILE] [--seeds 0-99]
             [--holdout 1000-1199] [--trials 60] [--search-seed 0]
             [--max-follow-median 0.6] [--max-follow-p90 1.2]

``campaign`` prints the headline table; with ``--report`` it writes the Markdown report
(tables and plot links; plots go to ``--plots``, default ``plots/`` beside the report).
With ``--sim`` the sessions of ``--sim-seeds`` (default: the first 40 of ``--seeds``) also
drive the simulated follower (``closed_loop``), and a collisions / near misses table per
method is printed and added to the report; without it the output is as before.
``tune`` searches on ``--seeds`` and reports the result on ``--holdout``, then writes a
config loadable by ``lfr estimate --config`` (and the intention service's estimator_file).
Seeds are ranges and lists: ``0-99``, ``1,5,9``, ``0-9,20``.

Exit codes: 0 success; 2 bad usage or config; 1 when a file cannot be written, or when no
tuning trial met the follow-delay limits (the least bad one is still written).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

from services.intention.params import EstimatorParams, ParamsError, load_params
from services.quality.campaign import Session, generate_campaign
from services.quality.closed_loop import SimScore, score_method_sim
from services.quality.metrics import MethodScore, score_method
from services.quality.report import (
    DEFAULT_METHODS,
    ReportError,
    by_length_table,
    by_since_table,
    headline,
    method_params,
    sim_table,
    summary_table,
    write_plots,
)
from services.quality.tune import TuneResult, tune

DEFAULT_CAMPAIGN_SEEDS = "1000-1199"
NOTES = """## How it is measured

- Sessions (`services/quality/campaign.py`): chains of move / operate-arm / stop segments of
  3-12 s at 0.2 s with noise; genuine changes ramp the force over up to 0.6 s; one burst of
  0.2-1.6 s in most driving segments (foot slip during arm work, legs closing while moving, a
  sideways push, a turn to greet a colleague), starting 1 s or more after the change and
  ending 1 s or more before the segment ends; fixed and moving obstacles in some segments.
- Figures (`services/quality/metrics.py`): a burst is suppressed when nothing harmful (move or
  avoid-during-movement while arm work is intended, operate-arm or avoid-during-arm-operation
  while moving) happens from its start to 1 s after its end; follow delay runs from a change
  into move or operate arm to the new behavior holding 1 s (changes into stop are not scored:
  with sensor noise the rule bases give stop only for exactly zero force; never-followed
  changes count as infinite); avoid is compared per obstacle run with no history.
- Methods (`services/quality/report.py`): no_history, paper (equation 2), conservative
  (max(R, R')), adaptive (`services/intention/adaptive.py`), and dwell_2 / dwell_9, the
  adaptive method without its grip-force cue (a fixed 2- or 9-sample dwell): the ablation
  showing that duration alone cannot meet both the suppression and the follow-delay targets.
- Tuned parameters: `lfr tune --method paper|adaptive --output config/tuned/<method>.yaml`
  (tuning seeds 0-99, held-out figures in the file's header).
"""
DEFAULT_TUNE_SEEDS = "0-99"
DEFAULT_SIM_SESSIONS = 40
SIM_NOTES = """Every session of the seeds above runs through the whole follower side offline in
simulated time (`services/quality/closed_loop.py`): the session's force and step length at
5 Hz drive the estimator, whose behavior and corrected risk plus the force drive the motion
generator at 50 Hz, whose MOTION frames go through the gateway codec to the simulated
firmware, body and world stepped at 50 Hz; TELEMETRY comes back through the codec and the
gateway's obstacle filter into the generator and, as obstacle inputs, into the estimator.

- World: an open floor with one obstacle per campaign obstacle run, placed when the run
  starts and removed when it ends. Fixed: a 0.40 m square box whose near face is the run's
  starting distance ahead of the front sensor, on the arc the follower will drive (from the
  run's mean grip force through the generator's gains), face square to it. Moving: a person
  (0.25 m disc) at the same place walking straight at the follower at the run's speed and
  stopping 0.30 m from it, so what closes the last 0.30 m is the follower.
- Collision: a contact between the footprint and the obstacle beginning; *near miss*: a run
  whose minimum clearance (footprint to obstacle) fell below 0.10 m without contact.
- A burst *reaches the actuators* when, from its start to 1 s after its end, the outriggers
  are commanded up or the wheels start during intended arm work, or the outriggers are
  commanded down or the arm or lift start while moving intended. The wheels wait for the
  outriggers (1.5 s interlock), so a short burst during arm work shows as outriggers raised.
"""


class SeedsError(ValueError):
    """A --seeds value that is not a list of ranges."""


def parse_seeds(text: str) -> list[int]:
    """``"0-3,7"`` -> [0, 1, 2, 3, 7]."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.strip().partition("-")
            first, last = int(lo), int(hi) if dash else int(lo)
            if last < first or first < 0:
                raise SeedsError(f"bad seed range {part!r}")
            seeds.extend(range(first, last + 1))
    except ValueError as exc:
        raise SeedsError(f"seeds {text!r}: {exc}") from exc
    return seeds


def fail(command: str, message: str, code: int) -> int:
    print(f"lfr {command}: {message}", file=sys.stderr)
    return code


def _base(config: str | None) -> EstimatorParams:
    return EstimatorParams() if config is None else load_params(config)


def score_all(
    names: Sequence[str], base: EstimatorParams, sessions: Sequence[Session]
) -> dict[str, MethodScore]:
    """Every named method (and no_history, the avoid reference) scored on ``sessions``."""
    wanted = list(dict.fromkeys(["no_history", *names]))
    return {name: score_method(method_params(name, base), sessions) for name in wanted}


def score_all_sim(
    names: Sequence[str], base: EstimatorParams, sessions: Sequence[Session]
) -> dict[str, SimScore]:
    """Every named method (and no_history) through the simulated follower on ``sessions``."""
    wanted = list(dict.fromkeys(["no_history", *names]))
    return {name: score_method_sim(method_params(name, base), sessions) for name in wanted}


def _sim_section(seeds: str, sim: dict[str, SimScore], wall_s: float) -> list[str]:
    first = next(iter(sim.values()))
    return [
        "## Closed loop through the simulated follower (`--sim`)",
        "",
        f"Seeds {seeds} ({first.sessions} sessions, {first.sim_s / 60:.0f} min of simulated"
        f" time per method; {wall_s:.0f} s wall time for all methods on one core).",
        "",
        sim_table(sim),
        SIM_NOTES,
    ]


def _report_text(
    command: str,
    seeds: str,
    sessions: Sequence[Session],
    scores: dict[str, MethodScore],
    sim: list[str] | None = None,
) -> str:
    reference = scores["no_history"]
    rows = [headline(name, score, reference) for name, score in scores.items()]
    bursts = sum(len(s.bursts) for s in sessions)
    samples = sum(len(s) for s in sessions)
    return "\n".join(
        [
            "# Estimation quality (issue 8)",
            "",
            f"Regenerate with `{command}`. Campaign: seeds {seeds} ({len(sessions)} sessions,"
            f" {samples} samples at 0.2 s = {samples * 0.2 / 60:.0f} min, {bursts} bursts)."
            " Held-out: `lfr tune` uses seeds 0-99 by default, never these.",
            "",
            "## Headline",
            "",
            summary_table(rows),
            "## Suppression by burst length (within 6 s of a change / steady ≥ 6 s)",
            "",
            by_length_table(scores),
            "## Suppression by time since the last genuine change",
            "",
            by_since_table(scores),
            "![by length](plots/quality_suppression_length.png)",
            "",
            "![by time since change](plots/quality_suppression_since.png)",
            "",
            "![follow delay](plots/quality_follow_delay.png)",
            "",
            NOTES,
            *([] if sim is None else ["", *sim]),
        ]
    )


def run_campaign(args: argparse.Namespace) -> int:
    """Handler of ``lfr campaign``."""
    try:
        seeds = parse_seeds(args.seeds)
        base = _base(args.config)
        names = [n.strip() for n in args.methods.split(",") if n.strip()]
        for name in names:
            method_params(name, base)
        sim_seeds = _sim_seeds(args, seeds)
    except (SeedsError, ParamsError, ReportError) as exc:
        return fail("campaign", str(exc), 2)
    sessions = generate_campaign(seeds)
    scores = score_all(names, base, sessions)
    reference = scores["no_history"]
    print(summary_table([headline(n, s, reference) for n, s in scores.items()]), end="")
    sim_section = None
    if args.sim:
        started = time.perf_counter()
        sim = score_all_sim(names, base, generate_campaign(sim_seeds))
        wall_s = time.perf_counter() - started
        print(sim_table(sim), end="")
        print(f"lfr campaign: --sim took {wall_s:.1f} s wall time", file=sys.stderr)
        sim_label = args.sim_seeds or f"the first {len(sim_seeds)} of {args.seeds}"
        sim_section = _sim_section(sim_label, sim, wall_s)
    if args.report is None:
        return 0
    report = Path(args.report)
    plots = Path(args.plots) if args.plots else report.parent / "plots"
    command = f"lfr campaign --seeds {args.seeds} --report {args.report}"
    if args.sim:
        command += " --sim" + (f" --sim-seeds {args.sim_seeds}" if args.sim_seeds else "")
    try:
        write_plots(scores, plots)
        text = _report_text(command, args.seeds, sessions, scores, sim_section)
        report.write_text(text, encoding="utf-8")
    except OSError as exc:
        return fail("campaign", str(exc), 1)
    print(f"lfr campaign: report -> {report}, plots -> {plots}", file=sys.stderr)
    return 0


def _sim_seeds(args: argparse.Namespace, seeds: list[int]) -> list[int]:
    """The ``--sim`` seeds: ``--sim-seeds``, else the first 40 campaign seeds."""
    if not args.sim:
        return []
    return parse_seeds(args.sim_seeds) if args.sim_seeds else seeds[:DEFAULT_SIM_SESSIONS]


def _tuned_yaml(result: TuneResult, args: argparse.Namespace, held: MethodScore) -> str:
    done, total = held.suppression()
    best = result.best
    header = [
        f"# Tuned by: lfr tune --method {args.method} --seeds {args.seeds} --trials {args.trials}"
        f" --search-seed {args.search_seed} --max-follow-median {args.max_follow_median}"
        f" --max-follow-p90 {args.max_follow_p90}",
        f"# Tuning seeds: suppression {100 * best.suppression:.1f} %, follow median"
        f" {best.follow_median_s:.1f} s, p90 {best.follow_p90_s:.1f} s"
        f" (trial {best.index} of {len(result.trials)}; feasible: {result.any_feasible})",
        f"# Held-out seeds {args.holdout}: suppression {100 * done / max(total, 1):.1f} %"
        f" ({done}/{total}), follow median {held.follow_quantile(0.5):.1f} s,"
        f" p90 {held.follow_quantile(0.9):.1f} s",
    ]
    body = yaml.safe_dump(best.params.model_dump(mode="json"), sort_keys=False)
    return "\n".join(header) + "\n" + body


def run_tune(args: argparse.Namespace) -> int:
    """Handler of ``lfr tune``."""
    try:
        seeds, holdout = parse_seeds(args.seeds), parse_seeds(args.holdout)
        base = _base(args.config)
    except (SeedsError, ParamsError) as exc:
        return fail("tune", str(exc), 2)
    if set(seeds) & set(holdout):
        return fail("tune", "tuning and held-out seeds overlap", 2)
    result = tune(
        args.method,
        base,
        generate_campaign(seeds),
        args.trials,
        args.search_seed,
        args.max_follow_median,
        args.max_follow_p90,
    )
    held = score_method(result.best.params, generate_campaign(holdout))
    text = _tuned_yaml(result, args, held)
    try:
        output = Path(args.output)
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text, encoding="utf-8")
    except OSError as exc:
        return fail("tune", str(exc), 1)
    print("\n".join(line.lstrip("# ") for line in text.splitlines()[:3]))
    if not result.any_feasible:
        return fail("tune", "no trial met the follow-delay limits; wrote the best one", 1)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``campaign`` and ``tune`` subcommands to the ``lfr`` parser."""
    camp = subparsers.add_parser(
        "campaign",
        help="measure estimator methods on seeded misoperation sessions",
        description="Burst suppression, follow delay and avoid engagement per method.",
    )
    camp.add_argument("--seeds", default=DEFAULT_CAMPAIGN_SEEDS, help="session seeds, e.g. 0-99")
    camp.add_argument("--config", help="base estimator YAML (default: built-in defaults)")
    camp.add_argument(
        "--methods",
        default=",".join(DEFAULT_METHODS),
        help=f"comma-separated, from {','.join(DEFAULT_METHODS)}",
    )
    camp.add_argument("--report", help="write the Markdown report here")
    camp.add_argument("--plots", help="plot directory (default: plots/ beside the report)")
    camp.add_argument(
        "--sim",
        action="store_true",
        help="also drive the simulated follower: collisions and near misses per method",
    )
    camp.add_argument(
        "--sim-seeds",
        help=f"seeds for --sim (default: the first {DEFAULT_SIM_SESSIONS} of --seeds)",
    )
    camp.set_defaults(func=run_campaign)
    tun = subparsers.add_parser(
        "tune",
        help="search estimator parameters on campaign sessions",
        description="Maximise burst suppression under follow-delay limits; report held out.",
    )
    tun.add_argument("--method", choices=("paper", "adaptive"), required=True)
    tun.add_argument("--output", required=True, help="tuned estimator YAML to write")
    tun.add_argument("--config", help="starting estimator YAML (default: built-in defaults)")
    tun.add_argument("--seeds", default=DEFAULT_TUNE_SEEDS, help="tuning seeds")
    tun.add_argument("--holdout", default=DEFAULT_CAMPAIGN_SEEDS, help="held-out seeds")
    tun.add_argument("--trials", type=int, default=60, help="random-search trials")
    tun.add_argument("--search-seed", type=int, default=0, help="seed of the search")
    tun.add_argument("--max-follow-median", type=float, default=0.6, help="limit [s]")
    tun.add_argument("--max-follow-p90", type=float, default=1.2, help="limit [s]")
    tun.set_defaults(func=run_tune)


def main(argv: list[str] | None = None) -> int:
    """A stand-alone ``lfr`` with just these two subcommands."""
    parser = argparse.ArgumentParser(prog="lfr")
    subparsers = parser.add_subparsers(dest="command", required=True)
    register(subparsers)
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
