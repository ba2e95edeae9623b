"""Multimodal predictions over the map (the paper's Fig. 4): ground truth, history, and each agent's modes
coloured by rank, drawn by probability; metre axes and a legend of what the picture shows."""

from __future__ import annotations

import os
from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from simmf.scene.scene import Scene
from simmf.scene.types import AgentType
from simmf.viz.scene import agent_legend_handles, agents_in_view, draw_agents, draw_map, save_figure

#: Colour of each agent's modes by rank (most likely first; cycled beyond 8 modes): ColorBrewer Dark2,
#: reordered so the first modes differ from the agent-type colours.
MODE_COLORS = ("#7570b3", "#d95f02", "#1b9e77", "#e7298a", "#e6ab02", "#a6761d", "#66a61e", "#666666")


def draw_predictions(ax: plt.Axes, traj: NDArray[np.float64], prob: NDArray[np.float64],
                     min_prob: float = 0.01) -> dict[int, list[float]]:
    """Draw ``traj [A, K, T, 2]``: each agent's modes coloured by rank (:data:`MODE_COLORS`, most likely first),
    width and opacity by probability relative to the agent's most likely mode (``prob [A, K]``), the most likely
    drawn last (on top); modes below ``min_prob`` are left out. Returns ``{rank: [probability of that rank's
    mode of each agent drawn]}`` (rank 0 = most likely) for the legend."""
    drawn: dict[int, list[float]] = {}
    for a in range(traj.shape[0]):
        top = float(prob[a].max()) if prob.shape[1] else 0.0
        if top <= 0:
            continue
        order = np.argsort(-prob[a], kind="stable")
        for rank in range(len(order) - 1, -1, -1):
            k = order[rank]
            p = float(prob[a, k])
            if p < min_prob:
                continue
            r = p / top
            c = MODE_COLORS[rank % len(MODE_COLORS)]
            ax.plot(traj[a, k, :, 0], traj[a, k, :, 1], "-", color=c, lw=0.6 + 1.6 * r, alpha=0.35 + 0.65 * r,
                    zorder=5)
            ax.plot(traj[a, k, -1, 0], traj[a, k, -1, 1], "o", color=c, ms=2 + 3 * r, alpha=0.35 + 0.65 * r, zorder=5)
            drawn.setdefault(rank, []).append(p)
    return drawn


def mode_legend_handles(drawn: Mapping[int, list[float]]) -> list[Line2D]:
    """One legend entry per mode rank drawn (:func:`draw_predictions`): ``mode k (p 0.42)`` for one agent,
    ``mode k (mean p 0.42)`` for several (the mean over the agents drawn)."""
    out = []
    for rank in sorted(drawn):
        ps = drawn[rank]
        what = f"p {ps[0]:.2f}" if len(ps) == 1 else f"mean p {float(np.mean(ps)):.2f}"
        out.append(Line2D([], [], color=MODE_COLORS[rank % len(MODE_COLORS)], lw=1.6, marker="o", ms=3,
                          label=f"mode {rank + 1} ({what})"))
    return out


def focus_window(scene: Scene, t: int, idx: NDArray[np.int64], half_size_m: float = 35.0
                 ) -> tuple[float, float, float, float]:
    """A square view (m) centred on the ego when it is among ``idx``, else on the agent with the most
    other agents of ``idx`` within ``half_size_m``."""
    if len(idx) == 0:
        return (-half_size_m, -half_size_m, half_size_m, half_size_m)
    p = scene.positions[idx, t].astype(np.float64)
    ego = np.flatnonzero(scene.is_ego[idx])
    if ego.size:
        c = p[ego[0]]
    else:
        d = np.abs(p[:, None] - p[None]).max(-1)
        c = p[int(np.argmax((d < half_size_m).sum(1)))]
    return (float(c[0] - half_size_m), float(c[1] - half_size_m), float(c[0] + half_size_m),
            float(c[1] + half_size_m))


def plot_predictions(scene: Scene, t: int, predictions: Mapping[str, tuple[NDArray[np.int64], NDArray[np.float64],
                                                                             NDArray[np.float64]]],
                     horizon_steps: int, out: str | os.PathLike[str] | None = None, history_steps: int = 8,
                     half_size_m: float = 35.0) -> Figure:
    """One panel per forecaster: ``predictions[name] = (agent_index [A], traj [A, K, T, 2], prob [A, K])``.

    Ground-truth futures are black dashed lines; histories and agents at ``t`` as in :func:`plot_scene`;
    modes as in :func:`draw_predictions`. The view is a ``2 * half_size_m`` square around the busiest part of
    the scene (see :func:`focus_window`), with metre axes at equal scale. Each panel's legend (right of it)
    lists the agent types in view, the ego when in view, history, ground truth and each mode rank drawn.
    """
    names = list(predictions)
    cols = min(len(names), 2)
    rows = -(-len(names) // cols) if names else 1
    fig, axes_grid = plt.subplots(rows, cols, figsize=(6.5 * cols, 6.5 * rows), dpi=110, squeeze=False,
                                 layout="compressed")
    axes = axes_grid.reshape(1, -1)
    for extra in axes[0][len(names):]:
        extra.set_visible(False)
    idx_all = np.unique(np.concatenate([predictions[n][0] for n in names])) if names else np.zeros(0, int)
    b = focus_window(scene, t, idx_all, half_size_m)
    for ax, n in zip(axes[0][:len(names)], names, strict=True):
        ax.set_aspect("equal")
        if scene.map is not None:
            draw_map(ax, scene.map, b, lane_arrows=False)
        draw_agents(ax, scene, t, history_steps=history_steps, alpha=0.7)
        idx, traj, prob = predictions[n]
        t1 = min(t + 1 + horizon_steps, scene.num_timesteps)
        gt = False
        for i in idx:
            m = scene.valid[i, t:t1]
            g = scene.positions[i, t:t1][m]
            ax.plot(g[:, 0], g[:, 1], "--", color="k", lw=1.0, zorder=6)
            gt |= len(g) > 1
        drawn = draw_predictions(ax, traj, prob)
        ax.set_xlim(b[0], b[2])
        ax.set_ylim(b[1], b[3])
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        nv = int((scene.types[idx] == AgentType.VEHICLE).sum())
        ax.set_title(f"{n}: {len(idx)} agents ({nv} vehicles), K={traj.shape[1]}", fontsize=9)
        handles = agent_legend_handles(scene, t, agents_in_view(scene, t, b), history_steps)
        if gt:
            handles.append(Line2D([], [], color="k", ls="--", lw=1.0, label="ground truth"))
        handles += mode_legend_handles(drawn)
        if handles:
            ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    fig.suptitle(f"{scene.source} / {scene.scene_id}  t={t}", fontsize=10)
    if out is not None:
        save_figure(fig, out)
    return fig


def plot_agent_modes(example: Mapping[str, object], out: str | os.PathLike[str] | None = None,
                     title: str = "") -> Figure:
    """One agent's most probable modes (``simmf.evaluation.latents.example_modes``): history, ground-truth
    future and each mode coloured by rank (legend: rank and probability), endpoints labelled with their latent
    sequence; metre axes."""
    modes = np.asarray(example["modes"], dtype=float)
    prob = np.asarray(example["probabilities"], dtype=float)
    valid = np.asarray(example["valid"], dtype=bool)
    lat = np.asarray(example["latents"])
    hist = np.asarray(example["history"], dtype=float)
    fut = np.asarray(example["future"], dtype=float)
    now = hist[-1]
    modes = np.concatenate([np.broadcast_to(now, (modes.shape[0], 1, 2)), modes], 1)  # from the current position
    fut = np.concatenate([now[None], fut], 0)
    fig, ax = plt.subplots(figsize=(5.5, 5.0), dpi=130)
    drawn = draw_predictions(ax, modes[None, valid], prob[None, valid])
    for k in np.flatnonzero(valid):
        ax.annotate("".join(str(int(z)) for z in lat[k]) + f" ({prob[k]:.2f})", modes[k, -1], fontsize=6,
                    xytext=(3, 3), textcoords="offset points", zorder=6)
    h = ax.plot(hist[:, 0], hist[:, 1], "-", color="0.3", lw=2, label="history")
    g = ax.plot(fut[:, 0], fut[:, 1], "--", color="crimson", lw=1.5, label="ground truth", zorder=7)
    ax.plot(hist[-1, 0], hist[-1, 1], "o", color="0.1", ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    name = AgentType(int(example["type"])).name.lower()  # type: ignore[call-overload]
    ax.set_title(title or f"{name} {example['agent']} at t={example['t']}: top-{int(valid.sum())} modes "
                 "(label: latent per step, probability)", fontsize=8)
    ax.legend(handles=[*h, *g, *mode_legend_handles(drawn)], fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if out is not None:
        save_figure(fig, out)
    return fig
