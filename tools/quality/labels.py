"""Labels of a recording: misoperation episodes and genuine changes of intention.

A labels file is a CSV a person can write by hand, stored beside the recording as
``FILE.mcap.labels.csv`` (``sidecar``)::

    kind,start_s,end_s,intention
    change,4.0,,operate_arm
    misoperation,12.0,13.0,operate_arm

- ``kind``: ``change`` (at ``start_s`` the operator's intention becomes ``intention``; ``end_s``
  stays empty) or ``misoperation`` (from ``start_s`` to ``end_s`` the intention stays
  ``intention`` while the inputs say otherwise).
- ``start_s``, ``end_s``: seconds from the recording's start, the log time of its first
  message (what ``lfr recordings info`` calls the start; ``lfr estimate``'s ``t`` is counted
  from its first sample, a fraction of a second later). Seconds, not absolute ns: a person
  reads them off a plot and writes ``12.5``, not ``1797563830859012709``.
- ``intention``: an operator's intention, ``services.scenario.Intention``: the behaviors of
  ``schemas.messages.Behavior`` without the avoid variants (those are the estimator's
  reaction to risk, not something an operator means).

Meaning over the recording: before the first change the intention is stop (nobody is
operating); each change holds until the next one. Rules (checked by ``parse_labels`` and
``check_against``): changes in increasing time, each to another intention than the one in
force; misoperations with start < end, not overlapping one another, no change inside one, and
their intention the one in force at their start; every time inside the recording.
Blank lines and lines starting with ``#`` are skipped. A bad file raises :class:`LabelError`
naming the line (``row``, counted from 1 = the header) and the column.

``from_scenario`` derives the labels of a scenario file played from a known instant. Pure: text
in, labels out; no file access beyond the caller's.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from schemas.messages import Behavior
from services.scenario import Intention, Scenario, Segment

LabelKind = Literal["misoperation", "change"]
KINDS: tuple[LabelKind, ...] = get_args(LabelKind)
INTENTIONS: tuple[Behavior, ...] = get_args(Intention)
HEADER = ("kind", "start_s", "end_s", "intention")
SIDECAR_SUFFIX = ".labels.csv"
BEFORE_ANY_CHANGE = Behavior.STOP


class LabelError(ValueError):
    """A labels file that cannot be used; the message names the row and the column."""


@dataclass(frozen=True, slots=True)
class Label:
    """One labelled span: a change (``end_s`` None) or a misoperation episode."""

    kind: LabelKind
    start_s: float
    end_s: float | None
    intention: Behavior
    row: int = 0  # the line of the labels file it came from (0: not from a file)


def sidecar(recording: Path) -> Path:
    """Where a recording's labels live: ``FILE.mcap`` -> ``FILE.mcap.labels.csv``."""
    return recording.with_name(recording.name + SIDECAR_SUFFIX)


def _where(source: str, row: int, column: str) -> str:
    return f"{source} row {row}, column {column}"


def _seconds(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise LabelError(f"{where}: {text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value < 0:
        raise LabelError(f"{where}: {text!r} must be a finite number >= 0")
    return value


def _row(cells: list[str], row: int, source: str) -> Label:
    if len(cells) != len(HEADER):
        raise LabelError(
            f"{_where(source, row, HEADER[min(len(cells), len(HEADER) - 1)])}:"
            f" {len(cells)} cells, expected {len(HEADER)} ({','.join(HEADER)})"
        )
    kind, start, end, intention = (c.strip() for c in cells)
    if kind not in KINDS:
        raise LabelError(
            f"{_where(source, row, 'kind')}: {kind!r} is not one of {', '.join(KINDS)}"
        )
    names = [str(i) for i in INTENTIONS]
    if intention not in names:
        raise LabelError(
            f"{_where(source, row, 'intention')}: {intention!r} is not one of {', '.join(names)}"
        )
    start_s = _seconds(start, _where(source, row, "start_s"))
    end_s: float | None = None
    if kind == "change" and end:
        raise LabelError(f"{_where(source, row, 'end_s')}: a change is an instant; leave it empty")
    if kind == "misoperation":
        if not end:
            raise LabelError(f"{_where(source, row, 'end_s')}: a misoperation needs an end")
        end_s = _seconds(end, _where(source, row, "end_s"))
        if end_s <= start_s:
            raise LabelError(f"{_where(source, row, 'end_s')}: {end_s:g} is not after {start_s:g}")
    return Label(kind, start_s, end_s, Behavior(intention), row)


def parse_labels(text: str, source: str = "labels") -> list[Label]:
    """The labels of a CSV text, checked for the rules of the module docstring."""
    reader = csv.reader(io.StringIO(text))
    labels: list[Label] = []
    header_seen = False
    for cells in reader:
        row = reader.line_num
        if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
            continue
        if not header_seen:
            if tuple(c.strip() for c in cells) != HEADER:
                raise LabelError(
                    f"{_where(source, row, 'kind')}: header must be {','.join(HEADER)}"
                )
            header_seen = True
            continue
        labels.append(_row(cells, row, source))
    if not header_seen:
        raise LabelError(f"{_where(source, 1, 'kind')}: empty file; header {','.join(HEADER)}")
    check_consistent(labels, source)
    return labels


def intention_at(labels: Sequence[Label], t_s: float) -> Behavior:
    """The intention in force at ``t_s``: the latest change at or before it, else stop."""
    current = BEFORE_ANY_CHANGE
    for label in sorted((x for x in labels if x.kind == "change"), key=lambda x: x.start_s):
        if label.start_s <= t_s:
            current = label.intention
    return current


def check_consistent(labels: Sequence[Label], source: str = "labels") -> None:
    """The rules between labels (order, overlap, intention in force); raises LabelError."""
    changes = [x for x in labels if x.kind == "change"]
    previous: Label | None = None
    for change in changes:
        before = BEFORE_ANY_CHANGE if previous is None else previous.intention
        if previous is not None and change.start_s <= previous.start_s:
            raise LabelError(
                f"{_where(source, change.row, 'start_s')}: changes must come in increasing"
                f" time ({change.start_s:g} after {previous.start_s:g}, row {previous.row})"
            )
        if change.intention == before:
            raise LabelError(
                f"{_where(source, change.row, 'intention')}: the intention is already"
                f" {before} there; a change must change it"
            )
        previous = change
    spans = sorted((x for x in labels if x.kind == "misoperation"), key=lambda x: x.start_s)
    for a, b in itertools.pairwise(spans):
        assert a.end_s is not None
        if b.start_s < a.end_s:
            raise LabelError(
                f"{_where(source, b.row, 'start_s')}: overlaps the misoperation of row {a.row}"
            )
    for span in spans:
        assert span.end_s is not None
        inside = [c for c in changes if span.start_s < c.start_s < span.end_s]
        if inside:
            raise LabelError(
                f"{_where(source, inside[0].row, 'start_s')}: a change inside the misoperation"
                f" of row {span.row}"
            )
        held = intention_at(changes, span.start_s)
        if span.intention != held:
            raise LabelError(
                f"{_where(source, span.row, 'intention')}: the intention in force at"
                f" {span.start_s:g} s is {held}, not {span.intention}"
            )


def check_against(labels: Iterable[Label], duration_s: float, source: str = "labels") -> None:
    """Every label inside a recording ``duration_s`` long; raises LabelError."""
    for label in labels:
        for column, value in (("start_s", label.start_s), ("end_s", label.end_s)):
            if value is not None and value > duration_s + 1e-9:
                raise LabelError(
                    f"{_where(source, label.row, column)}: {value:g} s is past the recording's"
                    f" end ({duration_s:.3f} s)"
                )


def _number(value: float) -> str:
    return f"{value:.3f}".rstrip("0").rstrip(".") if value != 0 else "0"


def format_labels(labels: Iterable[Label]) -> str:
    """The CSV text of ``labels`` (time order), readable back by ``parse_labels``."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(HEADER)
    for label in sorted(labels, key=lambda x: (x.start_s, x.kind)):
        end = "" if label.end_s is None else _number(label.end_s)
        writer.writerow([label.kind, _number(label.start_s), end, str(label.intention)])
    return out.getvalue()


def _no_grip(segment: Segment) -> bool:
    zero = (0.0, 0.0, 0.0)
    return segment.force_n == zero and segment.force_end_n in (None, zero)


def from_scenario(scenario: Scenario, start_s: float) -> list[Label]:
    """The labels of ``scenario`` played from ``start_s`` seconds into a recording.

    A misoperation segment gives a misoperation label with its intention; every other
    segment's intention is in force from its start, and a change label is written where it
    differs from the one before (stop before the scenario starts). One exception: a segment
    without grip force (zero force throughout) that is no misoperation counts as stop.
    Nobody can mean to drive or work the arm without holding the grip, and the estimator
    cannot tell; the scenario files write the session's intention there (scenario 1 opens
    with 4 s of ``stop`` inputs under ``intention: operate_arm``).
    """
    labels: list[Label] = []
    current: Behavior = BEFORE_ANY_CHANGE
    at = start_s
    for segment in scenario.segments:
        end = at + segment.duration_s
        if segment.misoperation:
            last = labels[-1] if labels else None
            if last is not None and last.kind == "misoperation" and last.end_s == at:
                labels[-1] = Label("misoperation", last.start_s, end, last.intention)
            else:
                labels.append(Label("misoperation", at, end, current))
        else:
            meant = Behavior.STOP if _no_grip(segment) else Behavior(segment.intention)
            if meant != current:
                labels.append(Label("change", at, None, meant))
                current = meant
        at = end
    return [
        Label(
            x.kind, round(x.start_s, 6), None if x.end_s is None else round(x.end_s, 6), x.intention
        )
        for x in labels
    ]
