"""The methods compared on a campaign, their figures as Markdown tables, and the plots.

Methods, each derived from one base ``EstimatorParams`` (the defaults or ``--config``):

- ``no_history``: the raw indices (the reference for avoid engagement);
- ``paper``: equation (2) as written, risk included;
- ``conservative``: equation (2), the map using max(R, R') (history never lowers risk);
- ``adaptive``: ``services.intention.adaptive``;
- ``dwell_2`` and ``dwell_9``: the adaptive method with the force cue removed (every sample
  needs the same 2 or 9 samples), an ablation showing what duration alone can do.

Pure apart from :func:`write_plots`, which renders PNGs with matplotlib (Agg).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from services.intention.behavior_map import MOVE, OPERATE_ARM
from services.intention.params import EstimatorParams
from tools.quality.closed_loop import UNINTENDED, SimScore
from tools.quality.families import FamilyName
from tools.quality.metrics import MethodScore, avoid_comparison

DEFAULT_METHODS = ("no_history", "paper", "conservative", "adaptive", "dwell_2", "dwell_9")
BURST_LENGTHS_S = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6)
SINCE_BINS_S = ((1.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, float("inf")))
STEADY_S = 6.0  # the paper's n = 30 window at 0.2 s
# conservative differs from paper only in risk, so its suppression curves lie on paper's.
_STYLE = {"conservative": "s--", "dwell_2": "^:", "dwell_9": "v:"}


class ReportError(ValueError):
    """Base of the errors of this module."""


class UnknownMethodError(ReportError):
    """A method name not in ``DEFAULT_METHODS``."""


def _dwell(base: EstimatorParams, samples: int) -> EstimatorParams:
    # Every force cue needs at least confirm_samples samples, so with confirm = burst they
    # cannot switch earlier; the equation (2) fallback is never learned.
    adaptive = base.adaptive.model_copy(
        update={"confirm_samples": samples, "burst_samples": samples, "lead_samples": 1000}
    )
    return base.model_copy(update={"method": "adaptive", "adaptive": adaptive})


def method_params(name: str, base: EstimatorParams) -> EstimatorParams:
    """The parameters of method ``name`` derived from ``base``."""
    on = {"use_history": True}
    if name == "no_history":
        return base.model_copy(update={"use_history": False})
    if name == "paper":
        return base.model_copy(update={**on, "method": "paper"})
    if name == "conservative":
        return base.model_copy(update={**on, "method": "paper", "risk_history": "conservative"})
    if name == "adaptive":
        return base.model_copy(update={**on, "method": "adaptive"})
    if name in ("dwell_2", "dwell_9"):
        return _dwell(base.model_copy(update=on), int(name.split("_")[1]))
    raise UnknownMethodError(f"unknown method {name!r}; choose from {', '.join(DEFAULT_METHODS)}")


@dataclass(frozen=True, slots=True)
class Row:
    """The headline figures of one method."""

    method: str
    short: tuple[int, int]
    long: tuple[int, int]
    short_early: tuple[int, int]
    short_steady: tuple[int, int]
    follow_median_s: float
    follow_p90_s: float
    follow_p90_driving_s: float
    not_followed: int
    avoid_later: tuple[int, int]
    avoid_lost_m: float
    episodes: tuple[int, int]


def _share(pair: tuple[int, int]) -> str:
    done, total = pair
    return "–" if total == 0 else f"{100.0 * done / total:.1f} % ({done}/{total})"


def _subset(score: MethodScore, lo_s: float, hi_s: float, steady: bool | None) -> tuple[int, int]:
    chosen = [
        b
        for b in score.bursts
        if lo_s - 1e-9 <= b.length_s <= hi_s + 1e-9
        and (steady is None or (b.since_change_s >= STEADY_S) == steady)
    ]
    return sum(b.suppressed for b in chosen), len(chosen)


def headline(name: str, score: MethodScore, reference: MethodScore) -> Row:
    """The table row of ``score`` (``reference``: no history, for avoid engagement)."""
    later, runs, lost = avoid_comparison(score.avoid, reference.avoid)
    return Row(
        method=name,
        short=score.suppression(0.0, 1.0),
        long=score.suppression(1.1, 1.6),
        short_early=_subset(score, 0.0, 1.0, steady=False),
        short_steady=_subset(score, 0.0, 1.0, steady=True),
        follow_median_s=score.follow_quantile(0.5),
        follow_p90_s=score.follow_quantile(0.9),
        follow_p90_driving_s=score.follow_quantile(0.9, driving_only=True),
        not_followed=score.not_followed(),
        avoid_later=(later, runs),
        avoid_lost_m=lost,
        episodes=(score.episodes, score.episodes_on_bursts),
    )


def summary_table(rows: Sequence[Row]) -> str:
    """The headline Markdown table."""
    lines = [
        "| method | bursts ≤ 1.0 s suppressed | bursts 1.2–1.6 s | ≤ 1.0 s, < 6 s after a change"
        " | ≤ 1.0 s, steady ≥ 6 s | follow median [s] | follow p90 [s] | p90 move↔arm [s]"
        " | not followed | avoid later than no history | median distance lost [m]"
        " | episodes (on bursts) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.method} | {_share(r.short)} | {_share(r.long)} | {_share(r.short_early)}"
            f" | {_share(r.short_steady)} | {r.follow_median_s:.1f} | {r.follow_p90_s:.1f}"
            f" | {r.follow_p90_driving_s:.1f} | {r.not_followed}"
            f" | {r.avoid_later[0]}/{r.avoid_later[1]} | {r.avoid_lost_m:.2f}"
            f" | {r.episodes[0]} ({r.episodes[1]}) |"
        )
    return "\n".join(lines) + "\n"


def by_length_table(scores: dict[str, MethodScore]) -> str:
    """Suppression per burst length, split at 6 s since the last change."""
    names = list(scores)
    head = "| burst [s] | " + " | ".join(f"{n}: < 6 s / ≥ 6 s" for n in names) + " |"
    lines = [head, "|---" * (len(names) + 1) + "|"]
    for length in BURST_LENGTHS_S:
        cells = []
        for name in names:
            early = _subset(scores[name], length, length, steady=False)
            steady = _subset(scores[name], length, length, steady=True)
            cells.append(f"{_pct(early)} / {_pct(steady)}")
        lines.append(f"| {length:.1f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pct(pair: tuple[int, int]) -> str:
    done, total = pair
    return "–" if total == 0 else f"{100.0 * done / total:.0f} % (n={total})"


def since_shares(score: MethodScore, max_length_s: float) -> list[tuple[int, int]]:
    """Suppression of bursts up to ``max_length_s`` per bin of time since the last change."""
    shares = []
    for lo, hi in SINCE_BINS_S:
        chosen = [
            b
            for b in score.bursts
            if b.length_s <= max_length_s + 1e-9 and lo <= b.since_change_s < hi
        ]
        shares.append((sum(b.suppressed for b in chosen), len(chosen)))
    return shares


def by_since_table(scores: dict[str, MethodScore]) -> str:
    """Suppression of bursts ≤ 1.0 s and of all bursts per bin of time since the change."""
    names = list(scores)
    head = "| since change [s] | " + " | ".join(f"{n}: ≤ 1.0 s / all" for n in names) + " |"
    lines = [head, "|---" * (len(names) + 1) + "|"]
    short = {n: since_shares(scores[n], 1.0) for n in names}
    every = {n: since_shares(scores[n], float("inf")) for n in names}
    for k, (lo, hi) in enumerate(SINCE_BINS_S):
        label = f"{lo:.0f}–{hi:.0f}" if hi != float("inf") else f"≥ {lo:.0f}"
        cells = [f"{_pct(short[n][k])} / {_pct(every[n][k])}" for n in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sim_table(scores: dict[str, SimScore]) -> str:
    """The ``--sim`` tables: obstacle runs, then what the bursts physically did."""
    return sim_obstacle_table(scores) + "\n" + sim_burst_table(scores)


def sim_obstacle_table(scores: dict[str, SimScore]) -> str:
    """Collisions, near misses and clearance over the obstacle runs, per method."""
    lines = [
        "| method | obstacle runs | runs with a collision (contacts) | near misses < 0.10 m"
        " | collisions or near misses off the sensor axes"
        " | median min clearance [m] | fixed: collisions / near misses"
        " | moving: collisions / near misses |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in scores.items():
        kinds = []
        for kind in ("fixed", "moving"):
            runs = [o for o in s.obstacles if o.kind == kind]
            hits = sum(o.collisions > 0 for o in runs)
            kinds.append(f"{hits} / {sum(o.near_miss for o in runs)} (of {len(runs)})")
        lines.append(
            f"| {name} | {len(s.obstacles)} | {s.runs_with_collision()} ({s.collisions()})"
            f" | {s.near_misses()} | {s.off_axis()} | {s.median_clearance_m():.2f}"
            f" | {kinds[0]} | {kinds[1]} |"
        )
    return "\n".join(lines) + "\n"


# The burst table's quantities: column heading and decimals.
_EFFECT_COLUMNS = (
    ("driven_m", "driven [m]", 3),
    ("turned_deg", "turned [°]", 1),
    ("arm_mm", "arm [mm]", 0),
    ("lift_mm", "lift [mm]", 0),
    ("outrigger_strokes", "outriggers [strokes]", 2),
)
_BURST_GROUPS = ((OPERATE_ARM, "arm work"), (MOVE, "moving"))


def _summary_cell(
    s: SimScore, quantity: str, intention: int, decimals: int, median: bool = True
) -> str:
    """``median / p90 / max`` of one quantity (``p90 / max`` without ``median``)."""
    if quantity not in UNINTENDED[intention]:
        return "–"  # an axis the operator is working: its motion is not the burst's
    q = s.effect_quantiles(quantity, intention)
    values = (q.median, q.p90, q.max) if median else (q.p90, q.max)
    return " / ".join(f"{v:.{decimals}f}" for v in values)


def sim_burst_table(scores: dict[str, SimScore]) -> str:
    """What the bursts physically did, per method and intention (median / p90 / max)."""
    heads = " | ".join(f"{head} median / p90 / max" for _, head, _ in _EFFECT_COLUMNS)
    lines = [
        f"| method | bursts during | with a physical effect | {heads} |",
        "|---" * (3 + len(_EFFECT_COLUMNS)) + "|",
    ]
    for name, s in scores.items():
        for intention, label in _BURST_GROUPS:
            cells = " | ".join(
                _summary_cell(s, quantity, intention, decimals)
                for quantity, _, decimals in _EFFECT_COLUMNS
            )
            lines.append(f"| {name} | {label} | {_share(s.with_effect(intention))} | {cells} |")
    return "\n".join(lines) + "\n"


# The per-family table's quantity columns: (quantity, intention) in the order of
# ``_EFFECT_COLUMNS``, each axis under the intention for which it is unintended.
_FAMILY_COLUMNS = tuple(
    (quantity, head, decimals, intention, label)
    for quantity, head, decimals in _EFFECT_COLUMNS
    for intention, label in _BURST_GROUPS
    if quantity in UNINTENDED[intention]
)


def sim_families_table(scores: Mapping[FamilyName, Mapping[str, SimScore]]) -> str:
    """What the bursts physically did per family and method (share with effect, p90 / max)."""
    groups = " | ".join(f"{label}: with a physical effect" for _, label in _BURST_GROUPS)
    heads = " | ".join(f"{label}: {head} p90 / max" for _, head, _, _, label in _FAMILY_COLUMNS)
    lines = [
        f"| family | method | {groups} | {heads} |",
        "|---" * (2 + len(_BURST_GROUPS) + len(_FAMILY_COLUMNS)) + "|",
    ]
    for family, methods in scores.items():
        for name, s in methods.items():
            shares = " | ".join(_share(s.with_effect(intention)) for intention, _ in _BURST_GROUPS)
            cells = " | ".join(
                _summary_cell(s, quantity, intention, decimals, median=False)
                for quantity, _, decimals, intention, _ in _FAMILY_COLUMNS
            )
            lines.append(f"| {family} | {name} | {shares} | {cells} |")
    return "\n".join(lines) + "\n"


def _finish(ax: Any, title: str) -> None:
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _plot_by_length(ax: Any, scores: dict[str, MethodScore]) -> None:
    for name, score in scores.items():
        shares = [score.suppression(length, length) for length in BURST_LENGTHS_S]
        values = [100.0 * d / max(t, 1) for d, t in shares]
        ax.plot(BURST_LENGTHS_S, values, _STYLE.get(name, "o-"), label=name)
    ax.set(xlabel="burst length [s]", ylabel="suppressed [%]", ylim=(-3, 103))
    _finish(ax, "Misoperation bursts suppressed, by length")


def _plot_by_since(ax: Any, scores: dict[str, MethodScore]) -> None:
    centres = [1.5, 3.0, 5.0, 7.0]
    for name, score in scores.items():
        shares = since_shares(score, 1.0)
        values = [100.0 * d / max(t, 1) for d, t in shares]
        ax.plot(centres, values, _STYLE.get(name, "o-"), label=name)
    ax.set_xticks(centres, ["1–2", "2–4", "4–6", "≥ 6"])
    ax.set(xlabel="time since the last genuine change [s]", ylabel="suppressed [%]")
    ax.set_ylim(-3, 103)
    _finish(ax, "Bursts ≤ 1.0 s suppressed, by time since the last change")


def _plot_follow_delay(ax: Any, scores: dict[str, MethodScore]) -> None:
    import numpy as np

    for name, score in scores.items():
        delays = np.sort([np.inf if f.delay_s is None else f.delay_s for f in score.follows])
        share = np.arange(1, delays.shape[0] + 1) / max(delays.shape[0], 1)
        ax.step(delays, 100.0 * share, where="post", label=name)
    ax.set(xlabel="follow delay [s]", ylabel="changes followed [%]", xlim=(0, 4))
    _finish(ax, "Genuine changes followed (new behavior held 1 s)")


# One PNG per figure: file name and what draws it.
_PLOTS: tuple[tuple[str, Callable[[Any, dict[str, MethodScore]], None]], ...] = (
    ("quality_suppression_length.png", _plot_by_length),
    ("quality_suppression_since.png", _plot_by_since),
    ("quality_follow_delay.png", _plot_follow_delay),
)


def write_plots(scores: dict[str, MethodScore], directory: Path) -> list[Path]:
    """Suppression by length, by time since change, and the follow-delay CDF, as PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for file_name, draw in _PLOTS:
        fig, ax = plt.subplots(figsize=(7, 4))
        draw(ax, scores)
        paths.append(_save(fig, directory / file_name))
    return paths


def _save(fig: object, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110, bbox_inches="tight")  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return path
