"""Shared plotting helpers of the benchmark suite: time-vs-size plots on log-log axes with
reference-slope guide lines, so that linear or quadratic growth is visible at a glance.

On log-log axes ``y = c * x^k`` is a straight line of slope ``k``: a measured curve parallel to the
``k = 1`` guide grows linearly with the number of agents, one parallel to the ``k = 2`` guide
quadratically. :func:`loglog_slope` gives the fitted exponent for the tables.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

GUIDE_NAMES: dict[float, str] = {1.0: "linear", 2.0: "quadratic", 3.0: "cubic", 0.5: "square root"}


@dataclasses.dataclass(frozen=True)
class Series:
    """One measured curve: ``y`` (e.g. seconds) against ``x`` (e.g. agents), drawn with a matplotlib
    format string ``fmt`` and, optionally, a ``color``."""

    label: str
    x: Sequence[float]
    y: Sequence[float]
    fmt: str = "o-"
    color: str | None = None


def slope_guide(x: Sequence[float], x0: float, y0: float, slope: float) -> list[float]:
    """The guide line ``y = y0 * (x / x0) ** slope`` through ``(x0, y0)``, evaluated at ``x``."""
    if x0 <= 0 or y0 <= 0:
        raise ValueError(f"slope_guide: the anchor (x0, y0) = ({x0}, {y0}) must be positive for log axes")
    return [y0 * (float(v) / x0) ** slope for v in x]


def loglog_slope(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Least-squares slope of ``log y`` against ``log x`` (the growth exponent: 1 linear, 2 quadratic);
    ``None`` with fewer than two distinct positive ``x`` (non-positive points are ignored)."""
    pts = [(math.log(float(a)), math.log(float(b))) for a, b in zip(x, y, strict=True) if a > 0 and b > 0]
    if len({p[0] for p in pts}) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def guide_label(slope: float) -> str:
    name = GUIDE_NAMES.get(float(slope))
    power = "n" if slope == 1 else f"n^{slope:g}"
    return f"∝ {power}" + (f" ({name})" if name else "")


def add_slope_guides(ax: Any, series: Sequence[Series], slopes: Sequence[float] = (1.0, 2.0),
                     anchor: Series | None = None) -> None:
    """Draw grey guide lines of the given log-log ``slopes`` over the x range of ``series``, through the
    first point (smallest x) of ``anchor`` (default: the first series with a positive point)."""
    xs = sorted({float(v) for s in series for v in s.x if v > 0})
    if len(xs) < 2:
        return
    cands = [anchor] if anchor is not None else list(series)
    start: tuple[float, float] | None = None
    for s in cands:
        pts = sorted((float(a), float(b)) for a, b in zip(s.x, s.y, strict=True) if a > 0 and b > 0)
        if pts:
            start = pts[0]
            break
    if start is None:
        return
    styles = (":", "-.", (0, (5, 5)))
    for k, slope in enumerate(slopes):
        ax.plot(xs, slope_guide(xs, start[0], start[1], slope), color="0.45", linestyle=styles[k % len(styles)],
                linewidth=1.0, label=guide_label(slope), zorder=0)


def draw_loglog(ax: Any, series: Sequence[Series], title: str, xlabel: str, ylabel: str,
                slopes: Sequence[float] = (1.0, 2.0), anchor: Series | None = None) -> None:
    """Plot ``series`` on ``ax`` with log-log axes, a grid, slope guides and a legend."""
    from matplotlib.ticker import NullFormatter

    for s in series:
        if len(s.x):
            kw = {"color": s.color} if s.color is not None else {}
            ax.plot(list(s.x), list(s.y), s.fmt, label=s.label, **kw)
    add_slope_guides(ax, series, slopes, anchor)
    ax.set_xscale("log")
    ax.set_yscale("log")
    xs = sorted({float(v) for s in series for v in s.x if v > 0})
    if xs:  # label the measured sizes in plain numbers
        ax.set_xticks(xs, [f"{v:g}" for v in xs])
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def loglog_figure(out: Path, panels: Sequence[dict[str, Any]], width_in: float = 6.0) -> Path:
    """Write a figure of one or more side-by-side log-log panels to ``out`` (PNG). Each panel is a dict
    of :func:`draw_loglog` keyword arguments (``series``, ``title``, ``xlabel``, ``ylabel``, optionally
    ``slopes`` and ``anchor``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not panels:
        raise ValueError("loglog_figure: at least one panel is required")
    fig, axes = plt.subplots(1, len(panels), figsize=(width_in * len(panels), 4.5), dpi=120, squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        draw_loglog(ax, **panel)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out
