"""Builders for the clique tests: hand-made maps of the paper's Fig. 1 panels and seeded random maps /
snapshots (imported by the other ``test_cliques*`` modules; also sanity-checks the builders)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps import Divider, DividerKind, Lane, PolygonElement, VectorMap
from simmf.scene import AgentType, Scene

V, P, C = int(AgentType.VEHICLE), int(AgentType.PEDESTRIAN), int(AgentType.CYCLIST)


@dataclass
class Snapshot:
    """Arrays for ``form_cliques_from_states``: xy [N,2] m, heading [N] rad, vel [N,2] m/s, types [N]."""

    xy: NDArray[np.float64]
    heading: NDArray[np.float64]
    vel: NDArray[np.float64]
    types: NDArray[np.int64]
    vmap: VectorMap | None
    dt: float = 0.5
    valid: NDArray[np.bool_] | None = None

    def args(self) -> tuple[Any, ...]:
        return (self.xy, self.heading, self.vel, self.types, self.vmap, self.dt)


def agents(rows: list[tuple[int, float, float, float, float]], vmap: VectorMap | None, dt: float = 0.5) -> Snapshot:
    """``rows`` of ``(type, x, y, heading_rad, speed_mps)``; velocity along the heading."""
    a = np.array([r[1:] for r in rows], dtype=np.float64).reshape(-1, 4)
    vel = np.stack([a[:, 3] * np.cos(a[:, 2]), a[:, 3] * np.sin(a[:, 2])], axis=1)
    return Snapshot(a[:, :2].copy(), a[:, 2].copy(), vel, np.array([r[0] for r in rows], np.int64), vmap, dt)


def to_scene(s: Snapshot, steps: int = 3, scene_id: str = "test") -> Scene:
    """A scene whose every timestep holds the snapshot (all agents valid unless ``s.valid``)."""
    n = s.xy.shape[0]
    st = np.zeros((n, steps, 5), dtype=np.float32)
    st[:, :, 0:2] = s.xy[:, None]
    st[:, :, 2] = s.heading[:, None]
    st[:, :, 3:5] = s.vel[:, None]
    valid = np.ones((n, steps), bool) if s.valid is None else np.repeat(s.valid[:, None], steps, axis=1)
    st[~valid] = np.nan
    types = [int(x) for x in s.types]  # AgentType.parse takes Python ints, not numpy integers
    return Scene.from_tracks(scene_id, "unit", s.dt, [f"a{i}" for i in range(n)], types, st, valid=valid, map=s.vmap)


# ---------------------------------------------------------------------------------------- Fig. 1 maps
def divided_road() -> VectorMap:
    """East-west dual carriageway: eastbound lane at y=-2, westbound at y=+2, a road divider at y=0."""
    east = Lane("E", np.array([[-100.0, -2.0], [100.0, -2.0]]))
    west = Lane("W", np.array([[100.0, 2.0], [-100.0, 2.0]]))
    med = Divider("median", DividerKind.ROAD_DIVIDER, np.array([[-100.0, 0.0], [100.0, 0.0]]))
    return VectorMap("divided", lanes=(east, west), dividers=(med,))


def undivided_road() -> VectorMap:
    """The same road with a dashed centre line (not a barrier)."""
    m = divided_road()
    cl = Divider("centre", DividerKind.DASHED, np.array([[-100.0, 0.0], [100.0, 0.0]]))
    return VectorMap("undivided", lanes=m.lanes, dividers=(cl,))


def merge_map() -> VectorMap:
    """Lane M1 along the x axis and lane M2 at 45 degrees from the south-west merge at the origin into M3."""
    m1 = Lane("M1", np.array([[-100.0, 0.0], [0.0, 0.0]]), successors=("M3",))
    m2 = Lane("M2", np.array([[-70.0, -70.0], [0.0, 0.0]]), successors=("M3",))
    m3 = Lane("M3", np.array([[0.0, 0.0], [100.0, 0.0]]), predecessors=("M1", "M2"))
    return VectorMap("merge", lanes=(m1, m2, m3))


def crosswalk_map() -> VectorMap:
    """An eastbound lane along y=0 crossed by a crosswalk ``x in [-2, 2], y in [-7, 7]``."""
    lane = Lane("L", np.array([[-100.0, 0.0], [100.0, 0.0]]))
    cw = PolygonElement("cw", np.array([[-2.0, -7.0], [2.0, -7.0], [2.0, 7.0], [-2.0, 7.0]]))
    return VectorMap("crosswalk", lanes=(lane,), crosswalks=(cw,))


# ---------------------------------------------------------------------------------------- random
def random_map(rng: np.random.Generator, size: float = 80.0) -> VectorMap:
    """Random lanes (polylines, some with a repeated vertex) with random successor / neighbour links,
    random dividers of every kind, random crosswalks, all in a ``size`` m box."""
    nl = int(rng.integers(0, 10))
    lanes: list[Lane] = []
    for k in range(nl):
        npts = int(rng.integers(2, 5))
        start = rng.uniform(0, size, 2)
        steps = rng.normal(0, size / 4, (npts - 1, 2))
        pts = np.vstack([start, start + np.cumsum(steps, axis=0)])
        if npts > 2 and rng.random() < 0.2:
            pts = np.insert(pts, 1, pts[1], axis=0)  # zero-length segment
        lanes.append(Lane(f"l{k}", pts))
    ids = [ln.lane_id for ln in lanes]
    linked: list[Lane] = []
    for k, ln in enumerate(lanes):
        others = [x for x in ids if x != ids[k]]

        def pick(most: int, others: list[str] = others) -> tuple[str, ...]:
            size = min(len(others), int(rng.integers(0, most + 1)))
            return tuple(str(x) for x in rng.choice(others, size=size, replace=False)) if others else ()

        succ, nb = pick(2), pick(1)
        linked.append(Lane(ln.lane_id, ln.centerline, successors=succ, left_neighbors=nb))
    divs = []
    for k in range(int(rng.integers(0, 6))):
        npts = int(rng.integers(2, 4))
        start = rng.uniform(0, size, 2)
        pts = np.vstack([start, start + np.cumsum(rng.normal(0, size / 3, (npts - 1, 2)), axis=0)])
        if rng.random() < 0.2:
            pts[1, 1] = pts[0, 1]  # axis-aligned segment (degenerate bounding box)
        divs.append(Divider(f"d{k}", DividerKind(int(rng.integers(0, len(DividerKind)))), pts))
    cws = []
    for k in range(int(rng.integers(0, 4))):
        c = rng.uniform(0, size, 2)
        if linked and rng.random() < 0.7:  # across a lane
            cl = linked[int(rng.integers(0, len(linked)))].centerline
            c = cl[0] + rng.random() * (cl[1] - cl[0])
        hw = rng.uniform(1.5, 4.0, 2)
        cws.append(PolygonElement(f"c{k}", np.array([c - hw, [c[0] + hw[0], c[1] - hw[1]], c + hw,
                                                      [c[0] - hw[0], c[1] + hw[1]]])))
    return VectorMap("random", lanes=tuple(linked), dividers=tuple(divs), crosswalks=tuple(cws))


def random_snapshot(rng: np.random.Generator, vmap: VectorMap | None, n: int | None = None,
                    size: float = 80.0) -> Snapshot:
    """Agents: about half placed on lanes (heading along the lane, with noise), the rest anywhere; some
    stopped, some coincident, some not valid (NaN states)."""
    n = int(rng.integers(0, 25)) if n is None else n
    types = rng.choice([V, P, C], size=n, p=[0.5, 0.35, 0.15]).astype(np.int64)
    xy = rng.uniform(0, size, (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    lanes = vmap.lanes if vmap is not None else ()
    cws = vmap.crosswalks if vmap is not None else ()
    for i in range(n):
        if types[i] == P and cws and rng.random() < 0.5:
            poly = cws[int(rng.integers(0, len(cws)))].polygon
            xy[i] = rng.dirichlet(np.ones(len(poly))) @ poly  # inside the (convex) crosswalk
        elif lanes and rng.random() < 0.5:
            ln = lanes[int(rng.integers(0, len(lanes)))]
            c = ln.centerline
            k = int(rng.integers(0, len(c) - 1))
            u = rng.random()
            xy[i] = c[k] + u * (c[k + 1] - c[k]) + rng.normal(0, 1.0, 2)
            d = c[k + 1] - c[k]
            heading[i] = math.atan2(d[1], d[0]) + rng.normal(0, 0.2)
    speed = np.where(types == P, rng.uniform(0, 2, n), rng.uniform(0, 12, n))
    speed[rng.random(n) < 0.15] = 0.0
    slip = rng.normal(0, 0.1, n)
    vel = np.stack([speed * np.cos(heading + slip), speed * np.sin(heading + slip)], axis=1)
    if n > 2 and rng.random() < 0.3:
        xy[1] = xy[0]  # coincident agents
    valid = rng.random(n) > 0.1
    xy[~valid] = np.nan
    return Snapshot(xy, heading, vel, types, vmap, float(rng.choice([0.1, 0.4, 0.5])), valid)


def test_builders_are_consistent() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        m = random_map(rng)
        s = random_snapshot(rng, m)
        assert s.xy.shape == (s.types.size, 2)
        assert len(m.lanes) == len({ln.lane_id for ln in m.lanes})
    sc = to_scene(agents([(V, 0.0, 0.0, 0.0, 1.0), (P, 1.0, 1.0, 0.5, 1.0)], merge_map()))
    assert sc.num_agents == 2 and sc.map is not None
