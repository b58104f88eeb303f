"""``lfr campaign`` and ``lfr tune``: estimation quality on seeded operator sessions.

    lfr campaign [--seeds 1000-1199] [--config FILE] [--methods paper,adaptive,...]
                 [--family held_grip|...|all] [--report FILE.md] [--plots DIR]
                 [--sim [--sim-seeds 1000-1039] [--sim-workers N]]
    lfr tune --method paper|adaptive --output FILE.yaml [--config FILE] [--seeds 0-99]
             [--holdout 1000-1199] [--trials 60] [--search-seed 0]
             [--max-follow-median 0.6] [--max-follow-p90 1.2]
    lfr tune --method paper|adaptive --output FILE.yaml --recordings DIR
             [--holdout-share 0.3 --split-seed 0 | --holdout-files A.mcap,...] (+ search options)

``campaign`` prints the headline table; with ``--report`` it writes the Markdown report
(tables and plot links; plots go to ``--plots``, default ``plots/`` beside the report).
``--family`` picks the misoperation physics (``tools.quality.families``, default held_grip);
with ``all`` one headline table per family is printed, and the report keeps its sections for
held_grip and adds a "Families" section with one headline table per family.
With ``--sim`` the sessions of ``--sim-seeds`` (default: the first 40 of ``--seeds``),
generated with each chosen family, also drive the simulated follower (``closed_loop``, in
``--sim-workers`` processes, default one per CPU, with the same figures): the obstacle and
burst-effects tables per method (of held_grip with ``all``, else of the family) and, with
``all``, a burst-effects table per family and method are printed and added to the report;
without it the output is as before.
``tune`` searches on ``--seeds`` and reports the result on ``--holdout``, then writes a
config loadable by ``lfr estimate --config`` (and the intention service's estimator_file).
Seeds are ranges and lists: ``0-99``, ``1,5,9``, ``0-9,20``. With ``--recordings`` the search
runs on labelled recordings instead of seeds (``tools.quality.tune_recordings``).

Exit codes: 0 success; 2 bad usage or config; 1 when a file cannot be written, or when no
tuning trial met the follow-delay limits (the least bad one is still written).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

from services.intention.params import EstimatorParams, ParamsError, load_params
from tools.cli import fail
from tools.quality.campaign import Session, generate_campaign
from tools.quality.closed_loop import SimScore, score_methods_sim
from tools.quality.families import (
    ALL,
    DEFAULT_FAMILY,
    FAMILIES,
    SUMMARY,
    FamilyError,
    FamilyName,
    describe,
    parse_families,
)
from tools.quality.labels import LabelError
from tools.quality.metrics import MethodScore, score_method
from tools.quality.recorded import RecordingSessionError
from tools.quality.report import (
    DEFAULT_METHODS,
    ReportError,
    by_length_table,
    by_since_table,
    headline,
    method_params,
    sim_families_table,
    sim_table,
    summary_table,
    write_plots,
)
from tools.quality.tune import SplitError, TuneResult, tune
from tools.quality.tune_recordings import tune_on_recordings

DEFAULT_CAMPAIGN_SEEDS = "1000-1199"
NOTES = """## How it is measured

- Sessions (`tools/quality/campaign.py`): chains of move / operate-arm / stop segments of
  3-12 s at 0.2 s with noise; genuine changes ramp the force over up to 0.6 s; one burst of
  0.2-1.6 s in most driving segments (foot slip during arm work, legs closing while moving, a
  sideways push, a turn to greet a colleague), starting 1 s or more after the change and
  ending 1 s or more before the segment ends; fixed and moving obstacles in some segments.
  That is the family held_grip; `--family NAME|all` picks other misoperation physics
  (`tools/quality/families.py`, defined in the "Families" section when it is present).
- Figures (`tools/quality/metrics.py`): a burst is suppressed when nothing harmful (move or
  avoid-during-movement while arm work is intended, operate-arm or avoid-during-arm-operation
  while moving) happens from its start to 1 s after its end; follow delay runs from a change
  into move or operate arm to the new behavior holding 1 s (changes into stop are not scored:
  with sensor noise the rule bases give stop only for exactly zero force; never-followed
  changes count as infinite); avoid is compared per obstacle run with no history.
- Methods (`tools/quality/report.py`): no_history, paper (equation 2), conservative
  (max(R, R')), adaptive (`services/intention/adaptive.py`), and dwell_2 / dwell_9, the
  adaptive method without its grip-force cue (a fixed 2- or 9-sample dwell): the ablation
  showing that duration alone cannot meet both the suppression and the follow-delay targets.
- Tuned parameters: `lfr tune --method paper|adaptive --output config/tuned/<method>.yaml`
  (tuning seeds 0-99; the header gives figures on seeds the search never saw, of the same
  generator).
"""
LABELS_NOTES = """## Tuning from labelled recordings

The gains above were designed on generated sessions; `lfr tune --recordings DIR` designs them
on recordings instead, with what happened in them labelled by hand or from the scenario played.

- Labels (`tools/quality/labels.py`): a CSV beside the recording, `FILE.mcap.labels.csv`, with
  the columns `kind,start_s,end_s,intention`: `change` (at `start_s` the intention becomes
  `intention`) or `misoperation` (from `start_s` to `end_s` the intention stays `intention`
  while the inputs say otherwise); seconds from the recording's first message; intentions
  move, operate_arm, stop (the schemas' Behavior without the avoid variants); stop before the
  first change. `lfr label FILE.mcap --from labels.csv` checks them against the recording
  (inside its time range, consistent with one another; a bad cell is named by row and column)
  and attaches them; `lfr label FILE.mcap` prints them. The recording itself is not rewritten.
- From a scenario: `lfr label FILE.mcap --from-scenario config/scenarios/X.yaml` for a
  recording made by `lfr sim --scenario X --record DIR`; the scenario's start in the recording
  is fitted to the recorded force and step length (or given with `--scenario-start S`), its
  misoperation segments become misoperation labels and its changes of intention change
  labels (a segment without grip force counts as stop).
- Scoring (`tools/quality/recorded.py`): the recording is sampled on the intention service's
  grid (5 Hz) with the live service's input gathering (a stale sample is its stop, which
  resets the history); misoperation labels are the bursts and change labels the changes of
  the figures above (same definitions, `metrics.py`). The recordings are split into a tuning
  and a held-out set (`--holdout-share 0.3 --split-seed 0`, or `--holdout-files A.mcap,...`;
  at least one in each); the YAML header gives the result's figures on the held-out
  recordings and those of the starting parameters.
"""
DEFAULT_TUNE_SEEDS = "0-99"
DEFAULT_HOLDOUT_SHARE = 0.3  # of the labelled recordings, with --recordings
DEFAULT_SIM_SESSIONS = 40
SIM_NOTES = """Every session of the seeds above runs through the whole follower side offline in
simulated time (`tools/quality/closed_loop.py`): the session's force and step length at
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
- Burst effects (second table): what each misoperation burst physically did from its start
  to 1 s after its end, measured on the simulated body (not on commands), on the axes the
  operator is not working (–: the operator's own axes). During intended arm work: metres
  driven (path length of the body) and degrees turned (absolute heading change); while
  moving: millimetres of arm and of lift travel (absolute); both: outrigger travel away from
  where the intention wants them, in strokes (1 = fully raised or lowered, 1 s in the body;
  lowering them back after a raise is not counted). Motion carried into the window from the
  genuine change before it (a burst may begin 1 s after one, the follower still finishing
  it) is not the burst's: such an axis counts from the first step it stands.
- *With a physical effect*: a burst with more than 0.01 m driven, 2° turned or 2 mm of arm
  or lift travel, or any outrigger motion: about half of what a single 0.2 s flip of the
  behavior does through the generator's acceleration limits (0.02 m, 4.6°, 4 mm); the body
  has no noise, so a window without misoperation gives exactly 0. Median / p90 / max are
  over all bursts of the row, those without effect included. The wheels wait for the
  outriggers (1.5 s interlock): during arm work a burst raises the outriggers well before
  the follower can drive, so driving there takes a long burst or a slow follower.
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


def _base(config: str | None) -> EstimatorParams:
    return EstimatorParams() if config is None else load_params(config)


def score_all(
    names: Sequence[str], base: EstimatorParams, sessions: Sequence[Session]
) -> dict[str, MethodScore]:
    """Every named method (and no_history, the avoid reference) scored on ``sessions``."""
    wanted = list(dict.fromkeys(["no_history", *names]))
    return {name: score_method(method_params(name, base), sessions) for name in wanted}


def score_all_sim(
    names: Sequence[str],
    base: EstimatorParams,
    sessions: dict[FamilyName, list[Session]],
    workers: int = 1,
) -> dict[FamilyName, dict[str, SimScore]]:
    """Every named method (and no_history) through the simulated follower, per family.

    ``workers`` > 1 runs the (family, method) pairs in that many processes, same figures.
    """
    wanted = list(dict.fromkeys(["no_history", *names]))
    pairs = [(family, name) for family in sessions for name in wanted]
    tasks = [(method_params(name, base), sessions[family]) for family, name in pairs]
    sim: dict[FamilyName, dict[str, SimScore]] = {family: {} for family in sessions}
    for (family, name), score in zip(pairs, score_methods_sim(tasks, workers=workers), strict=True):
        sim[family][name] = score
    return sim


SIM_FAMILIES_NOTES = """The same seeds generated with each family (`--family all`): per family
and method, the share of bursts with a physical effect and the p90 / max of each quantity
over the bursts of the intention for which its axis is not the operator's (driven and
turned during arm work, arm and lift travel while moving, outriggers under both; defined
below). The tables above are held_grip's.
"""


def _sim_shown(sim: dict[FamilyName, dict[str, SimScore]]) -> FamilyName:
    """The family whose full tables are shown: held_grip among several, else the one."""
    return DEFAULT_FAMILY if len(sim) > 1 and DEFAULT_FAMILY in sim else next(iter(sim))


def _sim_section(
    seeds: str, sim: dict[FamilyName, dict[str, SimScore]], wall_s: float, workers: int
) -> list[str]:
    shown = _sim_shown(sim)
    first = next(iter(sim[shown].values()))
    runs = f"all methods and {len(sim)} families" if len(sim) > 1 else "all methods"
    lines = [
        "## Closed loop through the simulated follower (`--sim`)",
        "",
        f"Seeds {seeds}, family {shown} ({first.sessions} sessions, {first.sim_s / 60:.0f} min"
        f" of simulated time per method; {wall_s:.0f} s wall time for {runs} in"
        f" {workers} process{'es' if workers > 1 else ''}).",
        "",
        sim_table(sim[shown]),
    ]
    if len(sim) > 1:
        lines += ["### Burst effects per family", "", SIM_FAMILIES_NOTES, sim_families_table(sim)]
    return [*lines, SIM_NOTES]


FAMILIES_NOTES = """Each family varies one thing of the misoperation physics against held_grip,
the generator the adaptive method was designed on; its figures are the adaptive method's
test beyond its own cue (bursts keep the held grip pattern, genuine changes move it). Same
seeds, methods and scoring as above; the family's own draws come from a second generator
seeded with (seed, family), so every session is pure and seeded per (family, seed). The
definitions (`tools/quality/families.py`):
"""


def _families_section(
    sessions: dict[FamilyName, list[Session]], scores: dict[FamilyName, dict[str, MethodScore]]
) -> list[str]:
    """The report's "Families" section: each family's definition and headline table."""
    lines = ["## Families of misoperation physics", "", FAMILIES_NOTES]
    lines += [f"- `{name}`: {describe(name)}" for name in sessions]
    for family, family_scores in scores.items():
        reference = family_scores["no_history"]
        rows = [headline(name, score, reference) for name, score in family_scores.items()]
        bursts = sum(len(s.bursts) for s in sessions[family])
        lines += ["", f"### {family}", "", f"{SUMMARY[family]}; {bursts} bursts.", ""]
        lines.append(summary_table(rows))
    return lines


def _report_text(
    command: str,
    seeds: str,
    sessions: Sequence[Session],
    scores: dict[str, MethodScore],
    sim: list[str] | None = None,
    families: list[str] | None = None,
) -> str:
    reference = scores["no_history"]
    rows = [headline(name, score, reference) for name, score in scores.items()]
    bursts = sum(len(s.bursts) for s in sessions)
    samples = sum(len(s) for s in sessions)
    family = sessions[0].family if sessions else DEFAULT_FAMILY
    if family == DEFAULT_FAMILY:
        provenance = (
            " These are other seeds of the same generator the adaptive method was designed on"
            " (held_grip), not a held-out test of its physics;"
        )
    else:
        provenance = (
            f" The family varies the physics of held_grip, the generator the adaptive method"
            f" was designed on: {SUMMARY[family]};"
        )
    return "\n".join(
        [
            "# Estimation quality",
            "",
            f"Regenerate with `{command}`. Campaign: family {family}, seeds {seeds}"
            f" ({len(sessions)} sessions, {samples} samples at 0.2 s ="
            f" {samples * 0.2 / 60:.0f} min, {bursts} bursts)."
            + provenance
            + " `lfr tune` uses seeds 0-99 by default, never these."
            + (" The families of misoperation physics are below." if families else ""),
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
            *([] if families is None else [*families, ""]),
            NOTES,
            LABELS_NOTES,
            *([] if sim is None else ["", *sim]),
        ]
    )


def _campaign_inputs(
    args: argparse.Namespace,
) -> tuple[list[int], EstimatorParams, list[str], list[int]]:
    """Seeds, base parameters, method names and --sim seeds; raises on a bad argument."""
    seeds = parse_seeds(args.seeds)
    base = _base(args.config)
    names = [n.strip() for n in args.methods.split(",") if n.strip()]
    for name in names:
        method_params(name, base)
    return seeds, base, names, _sim_seeds(args, seeds)


def _run_sim(
    args: argparse.Namespace,
    names: list[str],
    base: EstimatorParams,
    sim_seeds: list[int],
    families: list[FamilyName],
) -> list[str]:
    """The ``--sim`` closed loop per family: its tables printed, its report section returned."""
    workers = max(1, args.sim_workers or os.cpu_count() or 1)
    started = time.perf_counter()
    sessions = {family: generate_campaign(sim_seeds, family=family) for family in families}
    sim = score_all_sim(names, base, sessions, workers)
    wall_s = time.perf_counter() - started
    shown = _sim_shown(sim)
    if len(sim) > 1:
        print(f"\nclosed loop (--sim), family {shown}:")
    print(sim_table(sim[shown]), end="")
    if len(sim) > 1:
        print("\nclosed loop (--sim), burst effects per family:")
        print(sim_families_table(sim), end="")
    print(
        f"lfr campaign: --sim took {wall_s:.1f} s wall time in {workers} process(es)",
        file=sys.stderr,
    )
    sim_label = args.sim_seeds or f"the first {len(sim_seeds)} of {args.seeds}"
    return _sim_section(sim_label, sim, wall_s, workers)


def _write_report(
    args: argparse.Namespace,
    sessions: Sequence[Session],
    scores: dict[str, MethodScore],
    sim_section: list[str] | None,
    families_section: list[str] | None = None,
) -> int:
    report = Path(args.report)
    plots = Path(args.plots) if args.plots else report.parent / "plots"
    command = f"lfr campaign --seeds {args.seeds} --report {args.report}"
    if args.family != DEFAULT_FAMILY:
        command += f" --family {args.family}"
    if args.sim:
        command += " --sim" + (f" --sim-seeds {args.sim_seeds}" if args.sim_seeds else "")
    try:
        write_plots(scores, plots)
        text = _report_text(command, args.seeds, sessions, scores, sim_section, families_section)
        report.write_text(text, encoding="utf-8")
    except OSError as exc:
        return fail("campaign", str(exc), 1)
    print(f"lfr campaign: report -> {report}, plots -> {plots}", file=sys.stderr)
    return 0


def run_campaign(args: argparse.Namespace) -> int:
    """Handler of ``lfr campaign``."""
    try:
        seeds, base, names, sim_seeds = _campaign_inputs(args)
    except (SeedsError, ParamsError, ReportError) as exc:
        return fail("campaign", str(exc), 2)
    try:
        chosen = parse_families(args.family)
    except FamilyError as exc:
        return fail("campaign", f"--family: {exc}", 2)
    sessions = {family: generate_campaign(seeds, family=family) for family in chosen}
    scores = {family: score_all(names, base, sessions[family]) for family in chosen}
    for index, family in enumerate(chosen):
        if len(chosen) > 1:
            print("\n" * bool(index) + f"family {family}: {SUMMARY[family]}")
        reference = scores[family]["no_history"]
        rows = [headline(n, s, reference) for n, s in scores[family].items()]
        print(summary_table(rows), end="")
    sim_section = _run_sim(args, names, base, sim_seeds, chosen) if args.sim else None
    if args.report is None:
        return 0
    shown = DEFAULT_FAMILY if len(chosen) > 1 else chosen[0]
    families_section = _families_section(sessions, scores) if len(chosen) > 1 else None
    return _write_report(args, sessions[shown], scores[shown], sim_section, families_section)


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
    if args.recordings is not None:
        if args.seeds is not None or args.holdout is not None:
            return fail("tune", "--seeds/--holdout: not with --recordings", 2)
        args.holdout_share = (
            DEFAULT_HOLDOUT_SHARE if args.holdout_share is None else args.holdout_share
        )
        args.split_seed = 0 if args.split_seed is None else args.split_seed
        try:
            text, result = tune_on_recordings(args, _base(args.config))
        except (ParamsError, LabelError, RecordingSessionError, SplitError) as exc:
            return fail("tune", str(exc), 2)
        return _write_tuned(Path(args.output), text, result)
    split = {"--holdout-files": args.holdout_files, "--holdout-share": args.holdout_share}
    split["--split-seed"] = args.split_seed
    given = [option for option, value in split.items() if value is not None]
    if given:
        return fail("tune", f"{'/'.join(given)}: only with --recordings", 2)
    args.seeds = DEFAULT_TUNE_SEEDS if args.seeds is None else args.seeds
    args.holdout = DEFAULT_CAMPAIGN_SEEDS if args.holdout is None else args.holdout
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
    return _write_tuned(Path(args.output), _tuned_yaml(result, args, held), result)


def _write_tuned(output: Path, text: str, result: TuneResult) -> int:
    """Write the tuned YAML, print its header; exit 1 if unwritable or no trial was feasible."""
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text, encoding="utf-8")
    except OSError as exc:
        return fail("tune", str(exc), 1)
    header = [line for line in text.splitlines() if line.startswith("#")]
    print("\n".join(line.lstrip("# ") for line in header))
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
    camp.add_argument(
        "--family",
        default=DEFAULT_FAMILY,
        help=f"misoperation physics, one of {', '.join(FAMILIES)}, or {ALL} (default:"
        f" {DEFAULT_FAMILY})",
    )
    camp.add_argument("--report", help="write the Markdown report here")
    camp.add_argument("--plots", help="plot directory (default: plots/ beside the report)")
    camp.add_argument(
        "--sim",
        action="store_true",
        help="also drive the simulated follower: obstacles and burst effects per method, family",
    )
    camp.add_argument(
        "--sim-seeds",
        help=f"seeds for --sim (default: the first {DEFAULT_SIM_SESSIONS} of --seeds)",
    )
    camp.add_argument(
        "--sim-workers",
        type=int,
        help="processes for --sim (default: one per CPU; the figures do not depend on it)",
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
    tun.add_argument("--seeds", help=f"tuning seeds (default {DEFAULT_TUNE_SEEDS})")
    tun.add_argument("--holdout", help=f"held-out seeds (default {DEFAULT_CAMPAIGN_SEEDS})")
    tun.add_argument(
        "--recordings", help="tune on the labelled recordings in this directory (lfr label)"
    )
    tun.add_argument(
        "--holdout-share",
        type=float,
        help="with --recordings: share held out, drawn with --split-seed (default 0.3)",
    )
    tun.add_argument(
        "--split-seed", type=int, help="with --recordings: seed of the held-out draw (default 0)"
    )
    tun.add_argument("--holdout-files", help="with --recordings: these file names held out")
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
