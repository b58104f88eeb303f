"""``lfr tune --recordings DIR``: the random search of ``tune`` on labelled recordings.

Every ``*.mcap`` in DIR with labels beside it (``lfr label``, ``FILE.mcap.labels.csv``) becomes a
scored session (``recorded.session_from_recording``: bursts = its misoperation labels, changes =
its change labels); unlabelled files are skipped with a note. The recordings are split into a
tuning and a held-out set (``tune.split_recordings``: ``--holdout-files`` names them, else a
share ``--holdout-share`` drawn with ``--split-seed``), the search runs on the tuning set and the
figures of the result (and of the starting parameters) are measured on the held-out set. The
tuned YAML's text comes back to ``lfr tune``, which writes it as for seeds, with the split in its
header. Bad labels (row and column named), an unusable recording or a split that leaves a set
empty raise; ``lfr tune`` exits 2 on them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import yaml

from services.intention.params import EstimatorParams
from tools.quality.campaign import Session
from tools.quality.label_cli import attached
from tools.quality.metrics import MethodScore, score_method
from tools.quality.recorded import RecordingSessionError, session_from_recording
from tools.quality.tune import TuneResult, split_recordings, tune


def labelled_sessions(directory: Path) -> dict[str, Session]:
    """Every labelled recording in ``directory`` as a session, by file name (sorted)."""
    if not directory.is_dir():
        raise RecordingSessionError(f"{directory}: not a directory")
    sessions: dict[str, Session] = {}
    for seed, path in enumerate(sorted(directory.glob("*.mcap"))):
        labels = attached(path)
        if labels is None:
            print(f"lfr tune: {path.name}: no labels, skipped (lfr label)", file=sys.stderr)
            continue
        sessions[path.name] = session_from_recording(path, labels, seed)
    if not sessions:
        raise RecordingSessionError(f"{directory}: no labelled recording (lfr label FILE.mcap)")
    return sessions


def figures(score: MethodScore) -> str:
    """Suppression (done/total), follow median and p90 of a score, as the YAML header says."""
    done, total = score.suppression()
    share = f"{100 * done / total:.1f} %" if total else "- %"
    return (
        f"suppression {share} ({done}/{total}), follow median {score.follow_quantile(0.5):.1f} s,"
        f" p90 {score.follow_quantile(0.9):.1f} s ({len(score.follows)} changes)"
    )


def tuned_yaml(
    args: argparse.Namespace,
    result: TuneResult,
    split: tuple[Sequence[str], Sequence[str]],
    held: MethodScore,
    held_start: MethodScore,
) -> str:
    """The tuned parameters with a header: the command, the split and the figures."""
    tuning, held_out = split
    best = result.best
    how = (
        f"--holdout-files {','.join(held_out)}"
        if args.holdout_files
        else f"--holdout-share {args.holdout_share} --split-seed {args.split_seed}"
    )
    header = [
        f"# Tuned by: lfr tune --method {args.method} --recordings {args.recordings} {how}"
        f" --trials {args.trials} --search-seed {args.search_seed}"
        f" --max-follow-median {args.max_follow_median} --max-follow-p90 {args.max_follow_p90}",
        f"# Tuning recordings {','.join(tuning)}: suppression {100 * best.suppression:.1f} %,"
        f" follow median {best.follow_median_s:.1f} s, p90 {best.follow_p90_s:.1f} s"
        f" (trial {best.index} of {len(result.trials)}; feasible: {result.any_feasible})",
        f"# Held-out recordings {','.join(held_out)}: {figures(held)}",
        f"# Held-out, starting parameters: {figures(held_start)}",
    ]
    body = yaml.safe_dump(best.params.model_dump(mode="json"), sort_keys=False)
    return "\n".join(header) + "\n" + body


def tune_on_recordings(args: argparse.Namespace, base: EstimatorParams) -> tuple[str, TuneResult]:
    """``lfr tune --recordings DIR``: the tuned YAML's text and the search's result."""
    held_files = [n.strip() for n in (args.holdout_files or "").split(",") if n.strip()]
    sessions = labelled_sessions(Path(args.recordings))
    tuning, held_out = split_recordings(
        list(sessions), args.holdout_share, args.split_seed, held_files
    )
    result = tune(
        args.method,
        base,
        [sessions[n] for n in tuning],
        args.trials,
        args.search_seed,
        args.max_follow_median,
        args.max_follow_p90,
    )
    held_sessions = [sessions[n] for n in held_out]
    held = score_method(result.best.params, held_sessions)
    held_start = score_method(result.trials[0].params, held_sessions)
    return tuned_yaml(args, result, (tuning, held_out), held, held_start), result
