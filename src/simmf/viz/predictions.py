"""Multimodal predictions over the map (the paper's Fig. 4): ground truth, history, and each mode
coloured by its probability."""

from __future__ import annotations

import os
from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from simmf.scene.scene import Scene
from simmf.scene.types import AgentType
from simmf.viz.scene import draw_agents, draw_map, save_figure, scene_bounds


def draw_predictions(ax: plt.Axes, traj: NDArray[np.float64], prob: NDArray[np.float64],
                     cmap: str = "viridis", min_prob: float = 0.01) -> None:
    """Draw ``traj [A, K, T, 2]`` with line alpha/width and colour by ``prob [A, K]``."""
    cm = plt.get_cmap(cmap)
    for a in range(traj.shape[0]):
        order = np.argsort(prob[a])
        for k in order:
            p = float(prob[a, k])
            if p < min_prob:
                continue
            ax.plot(traj[a, k, :, 0], traj[a, k, :, 1], "-", color=cm(p), lw=0.6 + 2.0 * p,
                    alpha=0.35 + 0.65 * p, zorder=5)
            ax.plot(traj[a, k, -1, 0], traj[a, k, -1, 1], "o", color=cm(p), ms=2 + 3 * p, zorder=5)


def plot_predictions(scene: Scene, t: int, predictions: Mapping[str, tuple[NDArray[np.int64], NDArray[np.float64],
                                                                             NDArray[np.float64]]],
                     horizon_steps: int, out: str | os.PathLike[str] | None = None, history_steps: int = 8,
                     margin_m: float = 12.0) -> Figure:
    """One panel per forecaster: ``predictions[name] = (agent_index [A], traj [A, K, T, 2], prob [A, K])``.

    Ground-truth futures are black dashed lines; histories and agents at ``t`` as in :func:`plot_scene`.
    """
    names = list(predictions)
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 6.5), dpi=110, squeeze=False)
    idx_all = np.unique(np.concatenate([predictions[n][0] for n in names])) if names else np.zeros(0, int)
    pts = [scene.positions[idx_all, t]]
    for n in names:
        pts.append(predictions[n][1].reshape(-1, 2))
    p = np.concatenate(pts)
    b0 = scene_bounds(scene, t, margin_m)
    b = (max(b0[0], float(p[:, 0].min()) - margin_m), max(b0[1], float(p[:, 1].min()) - margin_m),
         min(b0[2], float(p[:, 0].max()) + margin_m), min(b0[3], float(p[:, 1].max()) + margin_m))
    for ax, n in zip(axes[0], names, strict=True):
        ax.set_aspect("equal")
        if scene.map is not None:
            draw_map(ax, scene.map, b, lane_arrows=False)
        draw_agents(ax, scene, t, history_steps=history_steps, alpha=0.7)
        idx, traj, prob = predictions[n]
        t1 = min(t + 1 + horizon_steps, scene.num_timesteps)
        for i in idx:
            m = scene.valid[i, t:t1]
            g = scene.positions[i, t:t1][m]
            ax.plot(g[:, 0], g[:, 1], "--", color="k", lw=1.0, zorder=6)
        draw_predictions(ax, traj, prob)
        ax.set_xlim(b[0], b[2])
        ax.set_ylim(b[1], b[3])
        nv = int((scene.types[idx] == AgentType.VEHICLE).sum())
        ax.set_title(f"{n}: {len(idx)} agents ({nv} vehicles), K={traj.shape[1]}", fontsize=9)
    sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=axes[0].tolist(), fraction=0.02, label="mode probability")
    fig.suptitle(f"{scene.source} / {scene.scene_id}  t={t}  (black dashed: ground truth)", fontsize=10)
    if out is not None:
        save_figure(fig, out)
    return fig
