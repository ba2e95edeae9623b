"""Pictures fit for a paper, checked on the matplotlib objects: metre axes at equal scale, legends that list
exactly the agent types (and ego, history, ground truth, modes) in the picture, and clique reason labels
that cover no agent."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
import shapely
from matplotlib.axes import Axes
from matplotlib.colors import same_color
from matplotlib.figure import Figure

from simmf.cliques import CliqueResult, form_cliques
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType
from simmf.sources.resolve import resolve_scene
from simmf.viz.cliques import place_labels, plot_cliques
from simmf.viz.predictions import MODE_COLORS, plot_predictions
from simmf.viz.scene import plot_scene
from test_cliques_builders import V, agents, divided_road, to_scene

P, C = int(AgentType.PEDESTRIAN), int(AgentType.CYCLIST)


@pytest.fixture(autouse=True)
def _close_figures() -> None:
    yield
    plt.close("all")


def straight_scene(rows: list[tuple[int, float, float, float]], ego: str | None = None, steps: int = 12,
                   dt: float = 0.5) -> Scene:
    """Agents ``(type, x0, y0, speed along +x m/s)`` moving straight, ids ``a0, a1, ...``."""
    n = len(rows)
    st = np.zeros((n, steps, 5), np.float32)
    for i, (_, x, y, v) in enumerate(rows):
        st[i, :, 0] = x + v * dt * np.arange(steps)
        st[i, :, 1] = y
        st[i, :, 3] = v
    return Scene.from_tracks("viz", "unit", dt, [f"a{i}" for i in range(n)], [r[0] for r in rows], st, ego_id=ego)


def legend_labels(ax: Axes) -> list[str]:
    leg = ax.get_legend()
    assert leg is not None
    return [t.get_text() for t in leg.get_texts()]


def assert_metre_axes(ax: Axes) -> None:
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_aspect() == 1.0  # "equal"


# ------------------------------------------------------------------------------------------- scene
def test_plot_scene_legend_lists_only_types_present() -> None:
    sc = straight_scene([(V, 0, 0, 5), (V, 10, 4, 5), (P, 5, 8, 1)], ego="a0")
    ax = plot_scene(sc, t=6).axes[0]
    assert_metre_axes(ax)
    assert legend_labels(ax) == ["vehicle", "pedestrian", "ego", "history"]
    ax = plot_scene(straight_scene([(C, 0, 0, 4), (P, 3, 3, 1)]), t=0).axes[0]
    assert legend_labels(ax) == ["pedestrian", "cyclist"]  # no ego; no history at t=0


# ------------------------------------------------------------------------------------------- predictions
def fake_predictions(sc: Scene, idx: list[int], t: int, prob: np.ndarray, horizon: int = 8
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Straight modes fanning out from each agent's position at ``t``: mode k bends by k m per step."""
    k = prob.shape[1]
    p0 = sc.positions[idx, t].astype(np.float64)
    s = np.arange(1, horizon + 1, dtype=np.float64)
    traj = np.zeros((len(idx), k, horizon, 2))
    traj[..., 0] = p0[:, None, None, 0] + 2.0 * s
    traj[..., 1] = p0[:, None, None, 1] + np.arange(k)[None, :, None] * 0.3 * s
    return np.array(idx), traj, prob


def test_plot_predictions_metre_axes_and_legend_of_what_is_drawn() -> None:
    # two vehicles (one the ego) and a pedestrian in view; a cyclist 500 m away is outside the focus window
    sc = straight_scene([(V, 0, 0, 5), (V, -10, 4, 5), (P, 5, 8, 1), (C, 500, 0, 4)], ego="a0")
    t = 4
    prob = np.array([[0.6, 0.3, 0.1, 0.0], [0.1, 0.3, 0.6, 0.0], [0.5, 0.5 - 0.005, 0.0, 0.005]])
    idx, traj, pr = fake_predictions(sc, [0, 1, 2], t, prob)
    fig = plot_predictions(sc, t, {"simmf": (idx, traj, pr), "scept": (idx, traj, pr[:, [1, 0, 2, 3]])}, 8)
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == 2
    for ax in axes:
        assert_metre_axes(ax)
        x1 = ax.get_xlim()[1]
        assert x1 < 500  # the cyclist is not in the picture ...
        labels = legend_labels(ax)
        assert "cyclist" not in labels  # ... nor in the legend
        assert labels[:5] == ["vehicle", "pedestrian", "ego", "history", "ground truth"]
        # ranks by probability per agent; the 0.005 mode (< min_prob 0.01) and the zero ones are not drawn
        assert labels[5:] == [f"mode 1 (mean p {np.mean([0.6, 0.6, 0.5]):.2f})",
                              f"mode 2 (mean p {np.mean([0.3, 0.3, 0.495]):.2f})",
                              f"mode 3 (mean p {np.mean([0.1, 0.1]):.2f})"]
    # agent a1's most likely mode is its mode 2 (p 0.6): drawn in the rank-1 colour
    def drawn_as(xy: np.ndarray) -> list[str]:
        return [ln.get_color() for ln in axes[0].lines
                if ln.get_xydata().shape == xy.shape and np.allclose(ln.get_xydata(), xy)]

    assert [same_color(c, MODE_COLORS[0]) for c in drawn_as(traj[1, 2])] == [True]
    assert [same_color(c, MODE_COLORS[2]) for c in drawn_as(traj[1, 0])] == [True]


def test_plot_predictions_without_ego_or_pedestrians() -> None:
    sc = straight_scene([(V, 0, 0, 5), (V, 8, 3, 5)])
    idx, traj, pr = fake_predictions(sc, [0, 1], 0, np.array([[0.7, 0.3], [0.7, 0.3]]))
    ax = plot_predictions(sc, 0, {"m": (idx, traj, pr)}, 8, history_steps=4).axes[0]
    assert legend_labels(ax) == ["vehicle", "ground truth", "mode 1 (mean p 0.70)", "mode 2 (mean p 0.30)"]


# ------------------------------------------------------------------------------------------- cliques
def footprint(sc: Scene, i: int, t: int) -> shapely.Geometry:
    """Reference footprint of what draw_agents draws: a circle for pedestrians, else the oriented box."""
    x, y, h = (float(v) for v in sc.states[i, t, :3])
    if sc.types[i] == AgentType.PEDESTRIAN:
        return shapely.Point(x, y).buffer(max(float(sc.sizes[i, 1]) / 2, 0.35))
    hl, hw = float(sc.sizes[i, 0]) / 2, float(sc.sizes[i, 1]) / 2
    c, s = math.cos(h), math.sin(h)
    return shapely.Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in ((hl, hw), (-hl, hw), (-hl, -hw),
                                                                               (hl, -hw))])


def label_boxes(fig: Figure) -> list[shapely.Geometry]:
    """Data-coordinate boxes of the reason labels as rendered (their white bbox patch)."""
    fig.canvas.draw()
    ax = fig.axes[0]
    inv = ax.transData.inverted()
    out = []
    for t in ax.texts:
        bb = t.get_bbox_patch().get_window_extent()
        (x0, y0), (x1, y1) = inv.transform([[bb.x0, bb.y0], [bb.x1, bb.y1]])
        out.append(shapely.box(x0, y0, x1, y1))
    return out


def check_labels_clear(fig: Figure, sc: Scene, r: CliqueResult) -> list[shapely.Geometry]:
    boxes = label_boxes(fig)
    feet = [footprint(sc, i, int(r.t)) for i in np.flatnonzero(r.valid)]  # type: ignore[arg-type]
    for b in boxes:
        assert not any(b.intersects(f) for f in feet), b.bounds
    for i, a in enumerate(boxes):  # and of each other
        assert not any(a.intersects(b) for b in boxes[i + 1:])
    return boxes


def test_clique_labels_move_off_an_agent_on_the_pair_midpoint() -> None:
    """A (eastbound) and C (westbound, across the median) are pruned; B sits on the midpoint of A-C."""
    rows = [(V, -10.0, -2.0, 0.0, 10.0), (V, 0.0, 0.0, 0.0, 0.0), (V, 10.0, 2.0, math.pi, 10.0)]
    sc = to_scene(agents(rows, divided_road()))
    r = form_cliques(sc, 1)
    ac = np.flatnonzero((r.pruned_pairs[:, 0] == 0) & (r.pruned_pairs[:, 1] == 2))
    assert ac.size == 1
    fig = plot_cliques(sc, r, bounds=(-20.0, -20.0, 20.0, 20.0))
    boxes = check_labels_clear(fig, sc, r)
    ax = fig.axes[0]
    label = next(t for t in ax.texts if np.allclose(t.xy, [0.0, 0.0]))  # anchored at the A-C midpoint ...
    assert not np.allclose(label.get_position(), [0.0, 0.0])  # ... but drawn elsewhere
    assert len(boxes) == r.pruned_pairs.shape[0]  # every pruned pair in view is labelled
    # the legend lists what is drawn: the reasons present, the barrier; no community-split edges here
    labels = legend_labels(ax)
    present = int(np.bitwise_or.reduce(r.pruned_reasons.astype(int)))
    pruned = next(s for s in labels if s.startswith("pruned: "))
    assert pruned.startswith("pruned: ") and ("B=barrier" in pruned) == bool(present & 2)
    assert ("T=below_threshold" in pruned) == bool(present & 8)
    assert "barrier" in labels and "edge cut by community split" not in labels
    assert_metre_axes(ax)
    # without the scene, agents are dots (30 pt^2 markers): labels stay off them too
    fig = plot_cliques(None, r, bounds=(-20.0, -20.0, 20.0, 20.0))
    boxes = label_boxes(fig)
    ax = fig.axes[0]
    px_per_m = ax.transData.transform([[1.0, 0.0]])[0, 0] - ax.transData.transform([[0.0, 0.0]])[0, 0]
    dots = [shapely.Point(p).buffer(30 ** 0.5 / 2 * fig.dpi / 72 / px_per_m) for p in r.xy]
    assert len(boxes) == r.pruned_pairs.shape[0]
    assert not any(b.intersects(d) for b in boxes for d in dots)
    assert "barrier" not in legend_labels(ax)  # no map drawn


def test_clique_labels_clear_of_agents_on_a_crowded_scene() -> None:
    sc = resolve_scene("synthetic:intersection:7")
    t = 12
    r = form_cliques(sc, t)
    fig = plot_cliques(sc, r)
    boxes = check_labels_clear(fig, sc, r)
    # the scene needs the placement: some labels at their pair's midpoint would cover an agent
    feet = [footprint(sc, i, t) for i in np.flatnonzero(r.valid)]
    mids = r.xy[r.pruned_pairs].mean(axis=1)
    assert any(any(shapely.Point(m).buffer(0.8).intersects(f) for f in feet) for m in mids)
    assert len(boxes) >= 0.8 * min(80, r.pruned_pairs.shape[0])  # and nearly all labels still find a place


def test_place_labels_first_fit() -> None:
    # one obstacle on the midpoint: the label slides along its segment; a second, same label goes elsewhere
    obstacles = [shapely.box(-0.4, -0.4, 0.4, 0.4)]
    anchors = np.zeros((2, 2))
    d = np.array([[1.0, 0.0], [1.0, 0.0]])
    c = place_labels(anchors, d, np.array([5.0, 5.0]), np.array([[1.0, 0.6], [1.0, 0.6]]), obstacles,
                     (-10.0, -10.0, 10.0, 10.0))
    np.testing.assert_allclose(c[0], [1.0, 0.0])  # +0.2 of the 5 m half length
    np.testing.assert_allclose(c[1], [-1.0, 0.0])
    # nowhere free inside the bounds: NaN (the label is left out)
    c = place_labels(anchors[:1], d[:1], np.array([5.0]), np.array([[1.0, 0.6]]), [shapely.box(-9, -9, 9, 9)],
                     (-10.0, -10.0, 10.0, 10.0))
    assert np.isnan(c).all()
