"""The clique picture: agents coloured by clique, kept edges (width ~ alpha), pruned edges dashed and
labelled with the reason (labels placed clear of the agents: :func:`place_labels`), over the map (lanes
and barriers).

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
import shapely
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from simmf.cliques.combine import REASON_NAMES
from simmf.cliques.former import CliqueResult
from simmf.maps.vector_map import VectorMap
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType

#: Short label of each pruning reason bit drawn on pruned edges.
REASON_LABEL: dict[int, str] = {1: "D", 2: "B", 4: "O", 8: "T"}
SINGLETON_COLOR = "#9e9e9e"
#: Font size (pt) and white box of the reason labels; marker area (pt^2) of agent dots.
LABEL_FONTSIZE, DOT_SIZE_PT = 6.0, 30.0
LABEL_BBOX = {"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8}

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


def agent_footprints(scene: Scene | None, result: CliqueResult, dot_radius_m: float) -> list[shapely.Geometry]:
    """What the picture draws for each valid agent of ``result`` (m): the oriented box or the pedestrian circle
    of :func:`simmf.viz.scene.draw_agents` when ``scene`` is given, else a dot of ``dot_radius_m``."""
    pts = result.xy[result.valid]
    if scene is None or result.t is None or _scene_viz is None:
        return list(shapely.buffer(shapely.points(pts), dot_radius_m))
    out: list[shapely.Geometry] = []
    st = scene.states
    for i in np.flatnonzero(result.valid):
        x, y, h = (float(v) for v in st[i, result.t, :3])
        if scene.types[i] == AgentType.PEDESTRIAN:
            r = max(float(scene.sizes[i, 1]) / 2, _scene_viz.MIN_PEDESTRIAN_RADIUS_M)
            out.append(shapely.Point(x, y).buffer(r))
        else:
            out.append(shapely.Polygon(_scene_viz.agent_box(x, y, h, float(scene.sizes[i, 0]),
                                                            float(scene.sizes[i, 1]))))
    return out


def place_labels(anchors: NDArray[np.float64], directions: NDArray[np.float64], half_lengths: NDArray[np.float64],
                 sizes: NDArray[np.float64], obstacles: list[shapely.Geometry],
                 bounds: tuple[float, float, float, float]) -> NDArray[np.float64]:
    """Centres ``[L, 2]`` (m) of label boxes of ``sizes [L, 2]`` (width, height, m) that overlap neither an
    obstacle nor an earlier label and lie inside ``bounds``; NaN where none of the candidates is free.

    Deterministic first fit. Candidates of label ``l``: on its segment (``anchors [L, 2]`` midpoint,
    ``directions [L, 2]`` unit vector, ``half_lengths [L]``) at 0, +-0.2, +-0.4, +-0.6 of the half length from
    the midpoint, then off the segment along its normal at 1..8 label heights on either side (drawn with a
    leader line).
    """
    tree = shapely.STRtree(obstacles) if obstacles else None
    placed: list[shapely.Geometry] = []
    out = np.full((len(anchors), 2), np.nan)
    x0, y0, x1, y1 = bounds
    along = np.array([0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6])
    side = np.array([s * j for j in range(1, 9) for s in (1.0, -1.0)])
    for k in range(len(anchors)):
        w, h = sizes[k]
        d = directions[k]
        nrm = np.array([-d[1], d[0]])
        cand = np.concatenate([anchors[k] + (along * half_lengths[k])[:, None] * d,
                               anchors[k] + (side * 1.2 * h)[:, None] * nrm])
        for c in cand:
            if not (x0 + w / 2 <= c[0] <= x1 - w / 2 and y0 + h / 2 <= c[1] <= y1 - h / 2):
                continue
            box = shapely.box(c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2)
            if tree is not None and len(tree.query(box, predicate="intersects")):
                continue
            if placed and shapely.intersects(box, placed).any():
                continue
            out[k] = c
            placed.append(box)
            break
    return out


def _label_size_px(ax: Axes, text: str, fontsize: float) -> tuple[float, float]:
    """Width and height (px) of a reason label with its white box, as the renderer draws it."""
    t = ax.text(0.0, 0.0, text, fontsize=fontsize, ha="center", va="center", bbox=LABEL_BBOX)
    renderer = ax.figure.canvas.get_renderer()  # type: ignore[attr-defined]
    t.update_bbox_position_size(renderer)
    patch = t.get_bbox_patch()
    bb = patch.get_window_extent(renderer) if patch is not None else t.get_window_extent(renderer)
    t.remove()
    return float(bb.width), float(bb.height)


def _label_pruned(ax: Axes, scene: Scene | None, result: CliqueResult, segs: NDArray[np.float64],
                  bounds: tuple[float, float, float, float], max_labels: int, fontsize: float) -> int:
    """Reason labels of the pruned pairs ``segs [P, 2, 2]``, shortest pairs first, placed off the agents
    (:func:`place_labels`) at the axes' current scale. Returns the number drawn."""
    mids = segs.mean(axis=1)
    x0, y0, x1, y1 = bounds
    shown = np.flatnonzero((mids[:, 0] >= x0) & (mids[:, 0] <= x1) & (mids[:, 1] >= y0) & (mids[:, 1] <= y1))
    order = shown[np.argsort(result.pruned_distance[shown], kind="stable")][:max_labels]
    if not order.size:
        return 0
    fig = ax.figure
    ax.apply_aspect()
    px_per_m = float(np.abs(np.diff(ax.transData.transform([[0.0, 0.0], [1.0, 0.0]]), axis=0)[0, 0]))
    labels = ["".join(s for bit, s in REASON_LABEL.items() if int(result.pruned_reasons[k]) & bit) for k in order]
    px = {lab: _label_size_px(ax, lab, fontsize) for lab in sorted(set(labels))}
    sizes = (np.array([px[lab] for lab in labels]) + 2.0) / px_per_m  # + 1 px clearance on each side
    vec = segs[order, 1] - segs[order, 0]
    half = np.linalg.norm(vec, axis=1) / 2
    direc = vec / np.maximum(2 * half, 1e-9)[:, None]
    obstacles = agent_footprints(scene, result, (DOT_SIZE_PT ** 0.5 / 2 + 0.5) * fig.dpi / 72 / px_per_m)  # + edge
    centres = place_labels(mids[order], direc, half, sizes, obstacles, bounds)
    n = 0
    for j, (k, lab, c) in enumerate(zip(order, labels, centres, strict=True)):
        if np.isnan(c).any():
            continue
        v = c - mids[k]
        off = abs(float(direc[j, 0] * v[1] - direc[j, 1] * v[0])) > 1e-6  # beside the segment: leader line
        ax.annotate(lab, mids[k], xytext=tuple(c), textcoords="data", fontsize=fontsize, color="#a00000",
                    ha="center", va="center", zorder=4,
                    bbox=LABEL_BBOX,
                    arrowprops={"arrowstyle": "-", "color": "#a00000", "lw": 0.4, "shrinkA": 0, "shrinkB": 0}
                    if off else None)
        n += 1
    return n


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
    shortest pairs first), each placed clear of every agent and of the other labels (on the dashed line
    when it is free there, else beside it with a leader line; a label with no free place is left out).
    Barrier dividers of the result's config are drawn thick. The legend lists only what is drawn. Saves
    to ``out`` (PNG/SVG) when given. ``bounds`` = ``(xmin, ymin, xmax, ymax)`` (m) zooms in (default: all
    valid agents plus ``margin_m``). Label places are computed at the axes' size when drawn: resizing the
    figure afterwards can move agents under labels. Returns the figure.
    """
    if scene is not None and scene.num_agents != result.num_agents:
        raise ValueError(f"scene has {scene.num_agents} agents but the clique result has {result.num_agents}")
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    else:
        fig = ax.figure  # type: ignore[assignment]
    ax.set_aspect("equal")
    xy, valid = result.xy, result.valid
    pts = xy[valid]
    if bounds is None and pts.size:
        bounds = (float(pts[:, 0].min() - margin_m), float(pts[:, 1].min() - margin_m),
                  float(pts[:, 0].max() + margin_m), float(pts[:, 1].max() + margin_m))
    elif bounds is None:
        bounds = (-50.0, -50.0, 50.0, 50.0)
    vmap = scene.map if scene is not None else None
    kinds = result.config.barrier_kinds
    barriers = False
    if vmap is not None:
        if _scene_viz is not None:
            _scene_viz.draw_map(ax, vmap, bounds)
        else:
            _minimal_map(ax, vmap, kinds)
        bar = [d.polyline for d in vmap.dividers if d.kind in kinds]
        if bar:
            ax.add_collection(LineCollection(bar, colors="#7f0000", linewidths=1.6, alpha=0.7, zorder=0.6))
            barriers = True
    colors = clique_colors(result.clique_ids)
    kept, cut = _draw_edges(ax, result, colors)
    ax.set_xlim(bounds[0], bounds[2])
    ax.set_ylim(bounds[1], bounds[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if result.pruned_pairs.shape[0]:
        pp = result.pruned_pairs
        segs = np.stack([xy[pp[:, 0]], xy[pp[:, 1]]], axis=1)
        ax.add_collection(LineCollection(segs, colors="#d62728", linewidths=0.7, linestyles="--", alpha=0.6,
                                         zorder=1.8))
        _label_pruned(ax, scene, result, segs, bounds, max_labels, LABEL_FONTSIZE)
    if scene is not None and result.t is not None and _scene_viz is not None:
        _scene_viz.draw_agents(ax, scene, result.t, colors=colors)
    else:
        ax.scatter(pts[:, 0], pts[:, 1], c=[colors[i] for i in np.flatnonzero(valid)], s=DOT_SIZE_PT, edgecolors="k",
                   linewidths=0.5, zorder=3)
    sizes = result.clique_sizes()
    ax.set_title(title or (
        f"cliques ({result.config.name}): {result.num_cliques} cliques, {int((sizes > 1).sum())} multi-agent, "
        f"{result.edges.shape[0]} edges, {result.pruned_pairs.shape[0]} pruned"
        + (f", t={result.t}" if result.t is not None else "")
        + (f"; skipped {', '.join(result.skipped)}" if result.skipped else "")
    ), fontsize=9)
    handles = _legend_handles(result, kept, cut, barriers)
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=6, borderaxespad=0.0)
    if out is not None:
        _save(fig, out)
    return fig


def _draw_edges(ax: Axes, result: CliqueResult, colors: list[Any]) -> tuple[bool, bool]:
    """Kept edges: inside a clique solid (width ~ alpha), cut by the split grey dotted. Returns which kinds exist."""
    e = result.edges
    if not e.shape[0]:
        return False, False
    ids, xy = result.clique_ids, result.xy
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
    return bool(same.any()), bool((~same).any())


def _legend_handles(result: CliqueResult, kept: bool, cut: bool, barriers: bool) -> list[Line2D]:
    """Legend entries for what is drawn only: the edge kinds present, the prune reasons present, barriers."""
    handles = []
    if kept:
        handles.append(Line2D([], [], color="#1f77b4", lw=2.5, label="edge (width ~ alpha)"))
    if cut:
        handles.append(Line2D([], [], color="#555555", lw=0.8, ls=":", label="edge cut by community split"))
    if result.pruned_pairs.shape[0]:
        present = int(np.bitwise_or.reduce(result.pruned_reasons.astype(np.int64)))
        names = [f"{REASON_LABEL[b]}={n}" for b, n in REASON_NAMES.items() if present & b]
        handles.append(Line2D([], [], color="#d62728", lw=0.8, ls="--", label="pruned: " + ", ".join(names)))
    if barriers:
        handles.append(Line2D([], [], color="#7f0000", lw=1.6, label="barrier"))
    return handles


def _save(fig: Figure, out: str | os.PathLike[str]) -> Path:
    if _scene_viz is not None:
        return _scene_viz.save_figure(fig, out)
    path = Path(out)  # pragma: no cover - fallback without viz.scene
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
