"""The clique picture: agents coloured by clique, kept edges (width ~ alpha), pruned edges dashed and
labelled with the reason, over the map (lanes and barriers).

Uses :func:`simmf.viz.scene.draw_map` / :func:`~simmf.viz.scene.draw_agents` when that module is
importable; otherwise it draws a minimal map itself (lane centerlines, barrier dividers, crosswalks)
and agents as dots.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from simmf.cliques.combine import REASON_NAMES
from simmf.cliques.former import CliqueResult
from simmf.maps.vector_map import VectorMap
from simmf.scene.scene import Scene

#: Short label of each pruning reason bit drawn on pruned edges.
REASON_LABEL: dict[int, str] = {1: "D", 2: "B", 4: "O", 8: "T"}
SINGLETON_COLOR = "#9e9e9e"

try:  # the lead's scene drawing (optional)
    from simmf.viz import scene as _scene_viz
except ImportError:  # pragma: no cover - exercised only when viz.scene is absent
    _scene_viz = None  # type: ignore[assignment]


def clique_colors(clique_ids: NDArray[np.int64]) -> list[Any]:
    """One matplotlib colour per agent ``[N]``: a tab20 colour per multi-agent clique, grey for
    singletons and invalid agents."""
    cmap = plt.get_cmap("tab20")
    ids = np.asarray(clique_ids)
    sizes = np.bincount(ids[ids >= 0]) if (ids >= 0).any() else np.zeros(0, np.int64)
    multi = {int(c): k for k, c in enumerate(np.flatnonzero(sizes > 1))}
    return [cmap(multi[int(c)] % 20) if int(c) in multi else SINGLETON_COLOR for c in ids]


def _minimal_map(ax: Axes, vmap: VectorMap, barrier_kinds: frozenset[Any]) -> None:
    for cw in vmap.crosswalks:
        ax.fill(cw.polygon[:, 0], cw.polygon[:, 1], color="#dddddd", zorder=0.2)
    if vmap.lanes:
        ax.add_collection(LineCollection([ln.centerline for ln in vmap.lanes], colors="#5b8fd0", linewidths=0.6,
                                         alpha=0.6, zorder=0.4))
    other = [d.polyline for d in vmap.dividers if d.kind not in barrier_kinds]
    if other:
        ax.add_collection(LineCollection(other, colors="#bbbbbb", linewidths=0.6, zorder=0.5))


def plot_cliques(
    scene: Scene | None,
    result: CliqueResult,
    ax: Axes | None = None,
    out: str | os.PathLike[str] | None = None,
    max_labels: int = 80,
    margin_m: float = 10.0,
    title: str | None = None,
    bounds: tuple[float, float, float, float] | None = None,
) -> Figure:
    """Draw ``result`` (from :func:`simmf.cliques.form_cliques` on ``scene`` at ``result.t``).

    ``scene`` gives the map and agent boxes (None: positions from ``result.xy``, no map). Kept edges
    are solid, width proportional to alpha, coloured by clique (grey dotted when a community split
    separated the two ends); pruned pairs are dashed red and labelled ``D`` (direction), ``B``
    (barrier), ``O`` (no lane overlap), ``T`` (below threshold), at most ``max_labels`` labels (the
    shortest pairs first). Barrier dividers of the result's config are drawn thick. Saves to ``out``
    (PNG/SVG) when given. ``bounds`` = ``(xmin, ymin, xmax, ymax)`` (m) zooms in (default: all valid
    agents plus ``margin_m``). Returns the figure.
    """
    if scene is not None and scene.num_agents != result.num_agents:
        raise ValueError(f"scene has {scene.num_agents} agents but the clique result has {result.num_agents}")
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    else:
        fig = ax.figure  # type: ignore[assignment]
    ax.set_aspect("equal")
    xy = result.xy
    valid = result.valid
    pts = xy[valid]
    if bounds is not None:
        pass
    elif pts.size:
        bounds = (float(pts[:, 0].min() - margin_m), float(pts[:, 1].min() - margin_m),
                  float(pts[:, 0].max() + margin_m), float(pts[:, 1].max() + margin_m))
    else:
        bounds = (-50.0, -50.0, 50.0, 50.0)
    vmap = scene.map if scene is not None else None
    kinds = result.config.barrier_kinds
    if vmap is not None:
        if _scene_viz is not None:
            _scene_viz.draw_map(ax, vmap, bounds)
        else:
            _minimal_map(ax, vmap, kinds)
        bar = [d.polyline for d in vmap.dividers if d.kind in kinds]
        if bar:
            ax.add_collection(LineCollection(bar, colors="#7f0000", linewidths=1.6, alpha=0.7, zorder=0.6))

    colors = clique_colors(result.clique_ids)
    ids = result.clique_ids
    # kept edges
    if result.edges.shape[0]:
        e = result.edges
        same = ids[e[:, 0]] == ids[e[:, 1]]
        wmax = float(result.weights.max())
        segs = np.stack([xy[e[:, 0]], xy[e[:, 1]]], axis=1)
        if same.any():
            ax.add_collection(LineCollection(
                segs[same], colors=[colors[i] for i in e[same, 0]],
                linewidths=0.6 + 3.0 * result.weights[same] / wmax, alpha=0.9, zorder=2.0,
            ))
        if (~same).any():
            ax.add_collection(LineCollection(segs[~same], colors="#555555", linewidths=0.6, linestyles=":",
                                             alpha=0.8, zorder=1.9))
    # pruned pairs
    if result.pruned_pairs.shape[0]:
        pp = result.pruned_pairs
        segs = np.stack([xy[pp[:, 0]], xy[pp[:, 1]]], axis=1)
        ax.add_collection(LineCollection(segs, colors="#d62728", linewidths=0.7, linestyles="--", alpha=0.6,
                                         zorder=1.8))
        mids = segs.mean(axis=1)
        x0, y0, x1, y1 = bounds
        shown = np.flatnonzero((mids[:, 0] >= x0) & (mids[:, 0] <= x1) & (mids[:, 1] >= y0) & (mids[:, 1] <= y1))
        order = shown[np.argsort(result.pruned_distance[shown], kind="stable")][:max_labels]
        for k in order:
            mid = mids[k]
            lab = "".join(s for bit, s in REASON_LABEL.items() if int(result.pruned_reasons[k]) & bit)
            ax.annotate(lab, mid, fontsize=6, color="#a00000", ha="center", va="center", zorder=4,
                        bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7})
    # agents
    if scene is not None and result.t is not None and _scene_viz is not None:
        _scene_viz.draw_agents(ax, scene, result.t, colors=colors)
    else:
        ax.scatter(pts[:, 0], pts[:, 1], c=[colors[i] for i in np.flatnonzero(valid)], s=30, edgecolors="k",
                   linewidths=0.5, zorder=3)
    ax.set_xlim(bounds[0], bounds[2])
    ax.set_ylim(bounds[1], bounds[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    sizes = result.clique_sizes()
    ax.set_title(title or (
        f"cliques ({result.config.name}): {result.num_cliques} cliques, {int((sizes > 1).sum())} multi-agent, "
        f"{result.edges.shape[0]} edges, {result.pruned_pairs.shape[0]} pruned"
        + (f", t={result.t}" if result.t is not None else "")
        + (f"; skipped {', '.join(result.skipped)}" if result.skipped else "")
    ), fontsize=9)
    handles = [
        Line2D([], [], color="#1f77b4", lw=2.5, label="edge (width ~ alpha)"),
        Line2D([], [], color="#555555", lw=0.8, ls=":", label="edge cut by community split"),
        Line2D([], [], color="#d62728", lw=0.8, ls="--",
               label="pruned: " + ", ".join(f"{REASON_LABEL[b]}={n}" for b, n in REASON_NAMES.items())),
        Line2D([], [], color="#7f0000", lw=1.6, label="barrier"),
    ]
    ax.legend(handles=handles, loc="upper right", fontsize=6)
    if out is not None:
        _save(fig, out)
    return fig


def _save(fig: Figure, out: str | os.PathLike[str]) -> Path:
    if _scene_viz is not None:
        return _scene_viz.save_figure(fig, out)
    path = Path(out)  # pragma: no cover - fallback without viz.scene
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
