"""Drawing the locus of the estimate on the behavior map, as in the paper's Figures 14–19.

Two panels side by side, without and with historical values (equation 2); the quadrants are
shaded and labelled with their behaviors (Table 2) and the path is coloured by time. The
plane is (movement, arm) with risk omitted (assumed < 0, as the paper does for Scenarios 1
and 2) or (movement, risk) with arm omitted (assumed < 0, Scenario 3). The first named index
is the horizontal axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from tools.estimate.locus import AXES_CHOICES, Locus

FloatArray = npt.NDArray[np.float64]

# Quadrant (sign of x, sign of y) -> (label, colour), per plane.
_QUADRANTS: dict[str, dict[tuple[int, int], tuple[str, str]]] = {
    "movement,arm": {
        (1, -1): ("move\n(avoid during movement if R' ≥ 0)", "#b7e4c7"),
        (-1, 1): ("operate arm\n(avoid during arm operation if R' ≥ 0)", "#bde0fe"),
        (1, 1): ("stop", "#e5e5e5"),
        (-1, -1): ("stop", "#e5e5e5"),
    },
    "movement,risk": {
        (1, -1): ("move", "#b7e4c7"),
        (1, 1): ("avoid during movement", "#ffd6a5"),
        (-1, 1): ("stop", "#e5e5e5"),
        (-1, -1): ("stop", "#e5e5e5"),
    },
}
_OMITTED = {
    "movement,arm": "risk omitted (assumed < 0)",
    "movement,risk": "arm omitted (assumed < 0)",
}


class PlotError(ValueError):
    """Base of the errors of this module."""


class UnknownAxesError(PlotError):
    """An axes choice other than those in ``AXES_CHOICES``."""


def _limit(*series: FloatArray) -> float:
    peak = max((float(np.max(np.abs(s))) for s in series if s.size), default=1.0)
    return max(1.1, 1.08 * peak)


def _shade(ax: Axes, axes: str, xlim: float, ylim: float) -> None:
    for (sx, sy), (label, colour) in _QUADRANTS[axes].items():
        x0, x1 = (0.0, xlim) if sx > 0 else (-xlim, 0.0)
        y0, y1 = (0.0, ylim) if sy > 0 else (-ylim, 0.0)
        ax.fill_between([x0, x1], y0, y1, color=colour, zorder=0)
        ax.text(
            sx * xlim / 2,
            sy * ylim / 2,
            label,
            ha="center",
            va="center",
            fontsize=8,
            color="#333333",
            zorder=1,
        )
    ax.axhline(0.0, color="black", linewidth=0.8, zorder=2)
    ax.axvline(0.0, color="black", linewidth=0.8, zorder=2)


def _path(
    ax: Axes, x: FloatArray, y: FloatArray, t_s: FloatArray, norm: Normalize
) -> LineCollection:
    points = np.column_stack((x, y)).reshape(-1, 1, 2)
    segments = np.concatenate((points[:-1], points[1:]), axis=1)
    lines = LineCollection(list(segments), cmap="viridis", norm=norm, linewidth=1.4, zorder=3)
    lines.set_array(t_s[:-1])
    ax.add_collection(lines)
    ax.scatter(x, y, c=t_s, cmap="viridis", norm=norm, s=9, zorder=4)
    ax.plot(
        x[:1],
        y[:1],
        marker="o",
        markersize=8,
        markerfacecolor="none",
        markeredgecolor="black",
        linestyle="none",
        zorder=5,
        label="start",
    )
    ax.plot(
        x[-1:],
        y[-1:],
        marker="s",
        markersize=8,
        markerfacecolor="none",
        markeredgecolor="black",
        linestyle="none",
        zorder=5,
        label="end",
    )
    return lines


def render(locus: Locus, axes: str, output: Path, title: str) -> None:
    """Draw both panels and save a PNG to ``output``."""
    if axes not in _QUADRANTS:
        raise UnknownAxesError(f"axes must be one of {', '.join(AXES_CHOICES)}, got {axes!r}")
    x_name, y_name = axes.split(",")
    panels = (("without history", locus.without_history), ("with history", locus.with_history))
    xlim = _limit(*(p[x_name] for _, p in panels))
    ylim = _limit(*(p[y_name] for _, p in panels))
    t = locus.t_s
    norm = Normalize(vmin=float(t[0]) if t.size else 0.0, vmax=float(t[-1]) if t.size else 1.0)
    # The object API with an explicit Agg canvas: no pyplot, no global backend state.
    fig = Figure(figsize=(12, 5.6), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(1, 2)
    lines = None
    for ax, (name, values) in zip(axs, panels, strict=True):
        _shade(ax, axes, xlim, ylim)
        if t.size:
            lines = _path(ax, values[x_name], values[y_name], t, norm)
        ax.set_xlim(-xlim, xlim)
        ax.set_ylim(-ylim, ylim)
        ax.set_xlabel(f"degree of {x_name}")
        ax.set_ylabel(f"degree of {y_name}")
        ax.set_title(f"{name} ({_OMITTED[axes]})", fontsize=10)
        ax.legend(loc="lower left", fontsize=8)
    if lines is not None:
        fig.colorbar(lines, ax=list(axs), label="t [s]", shrink=0.9)
    fig.suptitle(title)
    fig.savefig(output, dpi=110)
