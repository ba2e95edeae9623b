"""Draw a :class:`~simmf.maps.VectorMap` and the agents of a :class:`~simmf.scene.Scene`.

The building blocks (:func:`draw_map`, :func:`draw_agents`) take a matplotlib ``Axes`` so later
pictures (cliques, predictions) reuse them; :func:`plot_scene` makes a whole figure.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon
from numpy.typing import NDArray

from simmf.maps.elements import DividerKind
from simmf.maps.vector_map import VectorMap
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType

#: Line style per divider kind: (colour, line width, dash pattern or None)
DIVIDER_STYLE: dict[DividerKind, tuple[str, float, Any]] = {
    DividerKind.DASHED: ("#ffffff", 0.8, (0, (4, 4))),
    DividerKind.SOLID: ("#ffffff", 1.0, None),
    DividerKind.DOUBLE_SOLID: ("#f2c200", 1.6, None),
    DividerKind.DOUBLE_DASHED: ("#f2c200", 1.2, (0, (4, 4))),
    DividerKind.SOLID_DASHED: ("#f2c200", 1.2, (0, (6, 2))),
    DividerKind.ROAD_DIVIDER: ("#d62728", 2.2, None),
    DividerKind.CURB: ("#404040", 1.4, None),
    DividerKind.GUARD_RAIL: ("#8c564b", 2.0, None),
    DividerKind.VIRTUAL: ("#bbbbbb", 0.5, (0, (1, 3))),
    DividerKind.UNKNOWN: ("#999999", 0.6, None),
}
TYPE_COLOR = {AgentType.VEHICLE: "#1f77b4", AgentType.PEDESTRIAN: "#e377c2", AgentType.CYCLIST: "#2ca02c"}
#: Edge colour of the ego's box.
EGO_EDGE = "#ff7f0e"
#: Smallest pedestrian radius drawn (m).
MIN_PEDESTRIAN_RADIUS_M = 0.35


def draw_map(ax: Axes, vmap: VectorMap, bounds: tuple[float, float, float, float] | None = None,
             lane_arrows: bool = True) -> None:
    """Drivable area, walkways, crosswalks, lane centerlines (with direction arrows) and dividers by kind.

    ``bounds`` = ``(xmin, ymin, xmax, ymax)`` in metres limits what is drawn (None: everything).
    """

    def inside(pts: NDArray[np.float64]) -> bool:
        if bounds is None:
            return True
        x0, y0, x1, y1 = bounds
        return bool(pts[:, 0].max() >= x0 and pts[:, 0].min() <= x1 and pts[:, 1].max() >= y0 and pts[:, 1].min() <= y1)

    def polys(elems: Sequence[Any], face: str, z: float, alpha: float = 1.0) -> None:
        patches = [Polygon(e.polygon, closed=True) for e in elems if inside(e.polygon)]
        if patches:
            ax.add_collection(PatchCollection(patches, facecolor=face, edgecolor="none", alpha=alpha, zorder=z))

    ax.set_facecolor("#f4f4ef")
    polys(vmap.drivable_areas, "#9a9a9a", 0.1)
    polys(vmap.walkways, "#d9cfb8", 0.2)
    polys(vmap.crosswalks, "#fafafa", 0.3, 0.9)
    for kind, (color, lw, dash) in DIVIDER_STYLE.items():
        segs = [d.polyline for d in vmap.dividers if d.kind == kind and inside(d.polyline)]
        if segs:
            lc = LineCollection(segs, colors=color, linewidths=lw, zorder=0.5)
            if dash is not None:
                lc.set_linestyle(dash)
            ax.add_collection(lc)
    lanes = [ln for ln in vmap.lanes if inside(ln.centerline)]
    if lanes:
        ax.add_collection(LineCollection([ln.centerline for ln in lanes], colors="#5b8fd0", linewidths=0.5,
                                         alpha=0.6, zorder=0.4))
        if lane_arrows:
            mids = []
            for ln in lanes:
                c = ln.centerline
                k = len(c) // 2
                a, b = c[max(k - 1, 0)], c[min(k, len(c) - 1)]
                if np.allclose(a, b):
                    a, b = c[0], c[-1]
                mids.append((a, b))
            m = np.array(mids)
            d = m[:, 1] - m[:, 0]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
            ax.quiver(m[:, 0, 0], m[:, 0, 1], d[:, 0], d[:, 1], color="#5b8fd0", alpha=0.6, scale=60,
                      width=0.002, zorder=0.45)


def agent_box(x: float, y: float, heading: float, length: float, width: float) -> NDArray[np.float64]:
    """Corners ``[4, 2]`` of an oriented box (m, rad)."""
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = length / 2, width / 2
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def draw_agents(ax: Axes, scene: Scene, t: int, colors: Sequence[Any] | None = None, history_steps: int = 0,
                labels: bool = False, alpha: float = 0.9) -> None:
    """Agents valid at timestep ``t``: vehicles/cyclists as oriented boxes, pedestrians as circles.

    ``colors`` (one per scene agent) overrides the per-type colours; ``history_steps`` > 0 draws each
    agent's past positions over that many steps.
    """
    idx = scene.valid_at(t)
    st = scene.states
    for i in idx:
        col = colors[i] if colors is not None else TYPE_COLOR[AgentType(int(scene.types[i]))]
        x, y, h = float(st[i, t, 0]), float(st[i, t, 1]), float(st[i, t, 2])
        if history_steps > 0:
            t0 = max(0, t - history_steps)
            m = scene.valid[i, t0:t + 1]
            p = st[i, t0:t + 1, :2][m]
            if len(p) > 1:
                ax.plot(p[:, 0], p[:, 1], "-", color=col, lw=1.0, alpha=0.6, zorder=2)
        if scene.types[i] == AgentType.PEDESTRIAN:
            ax.add_patch(Circle((x, y), radius=max(float(scene.sizes[i, 1]) / 2, MIN_PEDESTRIAN_RADIUS_M), color=col,
                                alpha=alpha, zorder=3))
        else:
            ec = EGO_EDGE if scene.is_ego[i] else "k"
            ax.add_patch(Polygon(agent_box(x, y, h, float(scene.sizes[i, 0]), float(scene.sizes[i, 1])),
                                 closed=True, facecolor=col, edgecolor=ec, lw=1.2 if scene.is_ego[i] else 0.5,
                                 alpha=alpha, zorder=3))
        if labels:
            ax.annotate(str(scene.agent_ids[i]), (x, y), fontsize=5, zorder=4, ha="center", va="bottom")


def agents_in_view(scene: Scene, t: int, bounds: tuple[float, float, float, float] | None = None
                   ) -> NDArray[np.int64]:
    """Indices of the agents valid at ``t`` whose position lies inside ``bounds`` (m; None: all of them)."""
    idx = scene.valid_at(t)
    if bounds is None or not idx.size:
        return idx
    p = scene.positions[idx, t]
    x0, y0, x1, y1 = bounds
    return idx[(p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)]


def agent_legend_handles(scene: Scene, t: int, idx: NDArray[np.int64], history_steps: int = 0) -> list[Artist]:
    """Legend entries for the agents ``idx`` drawn at ``t``: one per agent type present (boxes; circles for
    pedestrians), ``ego`` when the ego is among them, ``history`` when one of them has a history drawn
    (:func:`draw_agents` with ``history_steps``)."""
    types = {int(x) for x in scene.types[idx]}
    handles: list[Artist] = []
    for k, c in TYPE_COLOR.items():
        if int(k) not in types:
            continue
        if k == AgentType.PEDESTRIAN:
            handles.append(Line2D([], [], ls="none", marker="o", ms=6, color=c, label=k.name.lower()))
        else:
            handles.append(Patch(facecolor=c, edgecolor="k", lw=0.5, label=k.name.lower()))
    if scene.is_ego[idx].any():
        handles.append(Patch(facecolor="none", edgecolor=EGO_EDGE, lw=1.2, label="ego"))
    if history_steps > 0 and t > 0 and scene.valid[idx, max(0, t - history_steps):t].any():
        handles.append(Line2D([], [], color="0.4", lw=1.0, alpha=0.6, label="history"))
    return handles


def scene_bounds(scene: Scene, t: int | None = None, margin_m: float = 10.0) -> tuple[float, float, float, float]:
    """Bounding box (m) of the agents (at ``t``, or over the whole scene) plus a margin."""
    v = scene.valid if t is None else scene.valid[:, t:t + 1]
    p = scene.positions if t is None else scene.positions[:, t:t + 1]
    pts = p[v]
    if len(pts) == 0:
        return scene.map.bounds() if scene.map is not None else (-50.0, -50.0, 50.0, 50.0)
    return (float(pts[:, 0].min() - margin_m), float(pts[:, 1].min() - margin_m),
            float(pts[:, 0].max() + margin_m), float(pts[:, 1].max() + margin_m))


def new_figure(size_in: float = 8.0) -> tuple[Figure, Axes]:
    fig, ax = plt.subplots(figsize=(size_in, size_in), dpi=120)
    ax.set_aspect("equal")
    return fig, ax


def save_figure(fig: Figure, out: str | os.PathLike[str]) -> Path:
    """Save as PNG/SVG (by suffix) through a temp file + rename; closes the figure."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, out)
    return out


def plot_scene(scene: Scene, t: int | None = None, out: str | os.PathLike[str] | None = None,
               history_steps: int = 8, title: str | None = None, margin_m: float = 15.0) -> Figure:
    """Map layers + agents at ``t`` (default: the middle timestep) with their histories."""
    t = scene.num_timesteps // 2 if t is None else t
    if not 0 <= t < scene.num_timesteps:
        raise IndexError(f"timestep {t} outside [0, {scene.num_timesteps}) of scene {scene.scene_id!r}")
    fig, ax = new_figure()
    b = scene_bounds(scene, t, margin_m)
    if scene.map is not None:
        draw_map(ax, scene.map, b)
    draw_agents(ax, scene, t, history_steps=history_steps)
    ax.set_xlim(b[0], b[2])
    ax.set_ylim(b[1], b[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    n = len(scene.valid_at(t))
    ax.set_title(title or f"{scene.source} / {scene.scene_id}  t={t} ({scene.timestamps[t]:.1f} s)  agents={n}")
    handles = agent_legend_handles(scene, t, agents_in_view(scene, t, b), history_steps)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7)
    if out is not None:
        save_figure(fig, out)
    return fig
