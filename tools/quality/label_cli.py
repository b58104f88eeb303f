"""``lfr label``: attach labels (misoperations, genuine changes) to a recording, or show them.

    lfr label FILE.mcap                          print the attached labels
    lfr label FILE.mcap --from LABELS.csv        check them against FILE and attach them
    lfr label FILE.mcap --from-scenario X.yaml [--scenario-start S]
                                                 derive them from the scenario FILE played

The format is in ``tools.quality.labels``. Attaching writes ``FILE.mcap.labels.csv`` beside the
recording (replacing one there); the recording itself is never rewritten. Why beside and not
inside: an MCAP file is complete when its recorder closes it (summary and index at the end),
so adding an attachment record means rewriting every chunk of a file that is the evidence of a
session (the shipped ones are checked by size and content); a CSV beside it is what a person
writes, reviews in a diff and edits again, and MCAP tools (``mcap info``, Foxglove) show the
recording as it was.

``--from-scenario`` is for recordings made by ``lfr sim --scenario X --record DIR``: the
recording does not say when the scenario started, so its time 0 is found by fitting the
scenario's inputs to the recorded force and step length (``recorded.scenario_start_s``), unless
``--scenario-start S`` [s from the recording start] gives it. A fit worse than
``MAX_MISFIT`` (rms, force in 5 N and step length in 100 mm) is refused: the recording does not
play that scenario.

Exit codes: 0 success; 2 bad input (a bad label names the row and the column; a label outside
the recording; a scenario that does not fit); 1 when no labels are attached (no --from) or the
labels file cannot be written.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from services.scenario import ScenarioError, load_scenario
from tools.cli import fail
from tools.quality.labels import (
    Label,
    LabelError,
    check_against,
    check_consistent,
    format_labels,
    from_scenario,
    parse_labels,
    sidecar,
)
from tools.quality.recorded import RecordingSessionError, read_span, scenario_start_s

MAX_MISFIT = 0.3


def read_labels(path: Path, duration_s: float) -> list[Label]:
    """The labels in ``path`` checked against a recording ``duration_s`` long."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LabelError(f"{path}: {exc}") from exc
    labels = parse_labels(text, str(path))
    check_against(labels, duration_s, str(path))
    return labels


def attached(recording: Path) -> list[Label] | None:
    """The labels attached to ``recording`` (checked against it), or None when there are none."""
    path = sidecar(recording)
    if not path.is_file():
        return None
    return read_labels(path, read_span(recording).duration_s)


def _write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def _from_scenario(args: argparse.Namespace, recording: Path, duration_s: float) -> list[Label]:
    scenario = load_scenario(args.from_scenario)
    if args.scenario_start is not None:
        start_s = float(args.scenario_start)
        note = "given"
    else:
        start_s, misfit = scenario_start_s(recording, scenario)
        if misfit > MAX_MISFIT:
            raise LabelError(
                f"{args.from_scenario}: does not fit {recording} (best start {start_s:g} s,"
                f" rms misfit {misfit:.2f} > {MAX_MISFIT}); give --scenario-start S if it does"
            )
        note = f"fitted, rms misfit {misfit:.3f}"
    print(f"lfr label: {scenario.name} starts at {start_s:g} s ({note})", file=sys.stderr)
    labels = from_scenario(scenario, start_s)
    check_consistent(labels, str(args.from_scenario))
    check_against(labels, duration_s, f"{args.from_scenario} from {start_s:g} s")
    return labels


def run_label(args: argparse.Namespace) -> int:
    """Handler of ``lfr label``."""
    recording = Path(args.recording)
    if not recording.is_file():
        return fail("label", f"{recording}: no such recording", 2)
    if args.scenario_start is not None and args.from_scenario is None:
        return fail("label", "--scenario-start: only with --from-scenario", 2)
    try:
        duration_s = read_span(recording).duration_s
        if args.source is None and args.from_scenario is None:
            labels = attached(recording)
            if labels is None:
                return fail(
                    "label", f"{recording}: no labels attached (lfr label FILE --from CSV)", 1
                )
            print(format_labels(labels), end="")
            return 0
        if args.source is not None:
            labels = read_labels(Path(args.source), duration_s)
        else:
            labels = _from_scenario(args, recording, duration_s)
    except (LabelError, ScenarioError, RecordingSessionError) as exc:
        return fail("label", str(exc), 2)
    target = sidecar(recording)
    try:
        _write(target, format_labels(labels))
    except OSError as exc:
        return fail("label", f"{target}: {exc}", 1)
    print(format_labels(labels), end="")
    print(f"lfr label: {len(labels)} labels -> {target}", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``label`` subcommand to the ``lfr`` parser."""
    parser = subparsers.add_parser(
        "label",
        help="attach misoperation / change labels to a recording, or print them",
        description="Labels beside FILE.mcap as FILE.mcap.labels.csv (kind,start_s,end_s,"
        "intention; seconds from the recording's start).",
    )
    parser.add_argument("recording", help="the MCAP recording")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--from", dest="source", help="labels CSV to check and attach")
    source.add_argument("--from-scenario", help="derive the labels from this scenario YAML")
    parser.add_argument(
        "--scenario-start",
        type=float,
        help="seconds from the recording start at which the scenario began (default: fitted)",
    )
    parser.set_defaults(func=run_label)
