"""Straightforward per-pair reference implementation of the clique former (for tests and benchmarks).

Loops over agents, time steps, pairs, lanes and map segments in plain Python, with no spatial
index, no candidate pruning and no closed forms for the distance: each agent is stepped forward
with its dynamics, every pair of valid agents is compared at every step, barriers are tested
against every separator segment, lanes are assigned by brute force over every lane segment,
reachable lanes come from a heap-based Dijkstra, lane conflicts and crosswalk use from shapely
predicates on single geometries. It implements the same definitions as the fast path
(:mod:`simmf.cliques.former`) and shares only the partition step, so equality of the two checks
the vectorisation, the candidate search and the sparse products.
"""

from __future__ import annotations

import heapq
import math
import weakref

import numpy as np
import scipy.sparse as sp
import shapely
from numpy.typing import ArrayLike, NDArray

from simmf.cliques.combine import (
    REASON_BARRIER,
    REASON_BELOW_THRESHOLD,
    REASON_DIRECTION,
    REASON_NO_LANE_OVERLAP,
)
from simmf.cliques.config import CliqueConfig
from simmf.cliques.former import CliqueResult
from simmf.cliques.partition import partition
from simmf.maps.vector_map import VectorMap
from simmf.scene.types import AgentType

Pt = tuple[float, float]
_CONFLICT_CACHE: weakref.WeakKeyDictionary[VectorMap, tuple[set[tuple[int, int]], list[set[int]]]] = (
    weakref.WeakKeyDictionary()
)


# ---------------------------------------------------------------------------------------- geometry
def _orient(a: Pt, b: Pt, c: Pt) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def _on_segment(a: Pt, b: Pt, c: Pt) -> bool:
    return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])


def segments_cross(p1: Pt, p2: Pt, q1: Pt, q2: Pt) -> bool:
    """Scalar orientation test: proper crossing or touching (collinear overlap counts)."""
    o1, o2 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    o3, o4 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    if _sign(o1) * _sign(o2) < 0 and _sign(o3) * _sign(o4) < 0:
        return True
    return (
        (o1 == 0 and _on_segment(p1, p2, q1))
        or (o2 == 0 and _on_segment(p1, p2, q2))
        or (o3 == 0 and _on_segment(q1, q2, p1))
        or (o4 == 0 and _on_segment(q1, q2, p2))
    )


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


# ---------------------------------------------------------------------------------------- lanes
def lane_of_brute_force(
    vmap: VectorMap, x: float, y: float, heading: float, max_dist: float, max_dh: float, weight: float = 2.0
) -> tuple[int, float]:
    """``(lane index or -1, arc length along it (m))`` minimising ``distance + weight * |dheading|``."""
    best: tuple[float, int, float] | None = None  # (cost, lane, s)
    for li, ln in enumerate(vmap.lanes):
        c = ln.centerline
        s0 = 0.0
        for k in range(len(c) - 1):
            ax, ay = float(c[k, 0]), float(c[k, 1])
            bx, by = float(c[k + 1, 0]), float(c[k + 1, 1])
            seg = math.hypot(bx - ax, by - ay)
            if seg > 1e-9:
                dx, dy = bx - ax, by - ay
                den = dx * dx + dy * dy
                u = ((x - ax) * dx + (y - ay) * dy) / den if den > 0 else 0.0
                u = min(max(u, 0.0), 1.0)
                dist = math.hypot(x - (ax + u * dx), y - (ay + u * dy))
                dh = _angle_diff(heading, math.atan2(dy, dx))
                if dist <= max_dist and dh <= max_dh:
                    cost = dist + weight * dh
                    if best is None or cost < best[0]:
                        best = (cost, li, s0 + u * seg)
            s0 += seg
    return (-1, 0.0) if best is None else (best[1], best[2])


def lane_graph(vmap: VectorMap, neighbors: bool) -> list[dict[int, float]]:
    """Adjacency lists: successor edges weighted by the lane's length (m), lane changes by 1e-6 m
    (parallel edges add up, as in a sparse matrix built from duplicate entries)."""
    li = vmap.lane_index
    lengths = [float(np.linalg.norm(np.diff(ln.centerline, axis=0), axis=1).sum()) for ln in vmap.lanes]
    adj: list[dict[int, float]] = [{} for _ in vmap.lanes]
    for a, ln in enumerate(vmap.lanes):
        for sid in ln.successors:
            b = li[sid]
            adj[a][b] = adj[a].get(b, 0.0) + max(lengths[a], 1e-6)
        if neighbors:
            for sid in (*ln.left_neighbors, *ln.right_neighbors):
                b = li[sid]
                adj[a][b] = adj[a].get(b, 0.0) + 1e-6
    return adj


def reachable_brute_force(adj: list[dict[int, float]], lane: int, s: float, budget: float) -> set[int]:
    """Lanes whose start is within ``budget`` m of travel from arc length ``s`` on ``lane`` (heap
    Dijkstra over :func:`lane_graph`); the own lane is always included."""
    if lane < 0:
        return set()
    dist = {lane: 0.0}
    heap = [(0.0, lane)]
    done: set[int] = set()
    while heap:
        dcur, a = heapq.heappop(heap)
        if a in done:
            continue
        done.add(a)
        for b, wgt in adj[a].items():
            nd = dcur + wgt
            if nd < dist.get(b, math.inf):
                dist[b] = nd
                heapq.heappush(heap, (nd, b))
    out = {b for b, db in dist.items() if db - s < budget}
    out.add(lane)
    return out


def _map_relations(vmap: VectorMap) -> tuple[set[tuple[int, int]], list[set[int]]]:
    """(conflicting lane pairs (a, b) both orders, lanes crossing each crosswalk), cached per map."""
    hit = _CONFLICT_CACHE.get(vmap)
    if hit is not None:
        return hit
    lines = [shapely.LineString(ln.centerline) for ln in vmap.lanes]
    conf: set[tuple[int, int]] = set()
    for a in range(len(lines)):
        for b in range(a + 1, len(lines)):
            if lines[a].intersects(lines[b]):
                conf.add((a, b))
                conf.add((b, a))
    cw = []
    for e in vmap.crosswalks:
        poly = shapely.Polygon(e.polygon)
        cw.append({k for k, ln in enumerate(lines) if ln.intersects(poly)})
    _CONFLICT_CACHE[vmap] = (conf, cw)
    return conf, cw


# ---------------------------------------------------------------------------------------- pairs
def _table(m: NDArray[np.float64], a: int, b: int) -> float:
    return float(m[a, b])


def _term(d: float, radius: float, cap: float) -> float:
    if not d < radius:
        return 0.0
    if d * cap <= radius:
        return cap
    return radius / d


def _reference_propagation(act: list[int], P: np.ndarray, H: np.ndarray, V: np.ndarray, T: np.ndarray,
                           cfg: CliqueConfig, dt: float) -> tuple[dict[int, list[Pt]], dict[int, Pt]]:
    """Each valid agent's positions over the distance horizon, step by step with its type's dynamics
    (unicycle / double integrator, zero control), and the velocity it is propagated with."""
    ped = int(AgentType.PEDESTRIAN)
    k0 = 0 if cfg.include_current_step else 1
    traj: dict[int, list[Pt]] = {}
    uvel: dict[int, Pt] = {}
    for i in act:
        x, y = float(P[i, 0]), float(P[i, 1])
        vx, vy = float(V[i, 0]), float(V[i, 1])
        if T[i] == ped:
            ux, uy = vx, vy
        else:
            th = float(H[i])
            sp_ = math.hypot(vx, vy)
            if vx * math.cos(th) + vy * math.sin(th) < 0:
                sp_ = -sp_
            ux, uy = sp_ * math.cos(th), sp_ * math.sin(th)
        uvel[i] = (ux, uy)
        pts: list[Pt] = []
        cx, cy = x, y
        for k in range(cfg.horizon_steps + 1):
            if k >= k0:
                pts.append((cx, cy))
            cx, cy = cx + dt * ux, cy + dt * uy
        traj[i] = pts
    return traj, uvel


def reference_neighbour_pairs(act: list[int], P: np.ndarray, uvel: dict[int, Pt], cfg: CliqueConfig,
                              dt: float) -> set[tuple[int, int]] | None:
    """The candidate pairs ``(i, j)``, ``i < j``, under ``cfg.max_neighbours = m``: at each step ``k``
    of the distance horizon every agent sorts the others by squared distance between ``p + k dt u``
    (ties by index) and keeps the first ``m``; a pair is a candidate when either kept the other at some
    step. None when there is no cap (every pair is a candidate)."""
    if cfg.max_neighbours is None:
        return None
    k0 = 0 if cfg.include_current_step else 1
    out: set[tuple[int, int]] = set()
    for k in range(k0, cfg.horizon_steps + 1):
        pos = {i: (float(P[i, 0]) + (k * dt) * uvel[i][0], float(P[i, 1]) + (k * dt) * uvel[i][1]) for i in act}
        for i in act:
            xi, yi = pos[i]
            ranked = sorted(((xi - pos[j][0]) * (xi - pos[j][0]) + (yi - pos[j][1]) * (yi - pos[j][1]), j)
                            for j in act if j != i)
            for _, j in ranked[: cfg.max_neighbours]:
                out.add((min(i, j), max(i, j)))
    return out


def _reference_barrier_segments(vmap: VectorMap, cfg: CliqueConfig) -> list[tuple[Pt, Pt]]:
    """Every segment of the map's barrier-kind dividers."""
    segs: list[tuple[Pt, Pt]] = []
    for dv in vmap.dividers:
        if dv.kind in cfg.barrier_kinds:
            pl = dv.polyline
            for k in range(len(pl) - 1):
                segs.append(((float(pl[k, 0]), float(pl[k, 1])), (float(pl[k + 1, 0]), float(pl[k + 1, 1]))))
    return segs


def _reference_result(edges: list[tuple[int, int, float, float]], pruned: list[tuple[int, int, int, float]],
                      lane: dict[int, int], P: np.ndarray, T: np.ndarray, va: np.ndarray, vmap: VectorMap | None,
                      cfg: CliqueConfig) -> CliqueResult:
    """The kept edges partitioned into cliques, as a :class:`CliqueResult`."""
    n = P.shape[0]
    e = np.array([(a, b) for a, b, _, _ in edges], dtype=np.int64).reshape(-1, 2)
    w = np.array([x for _, _, x, _ in edges], dtype=np.float64)
    ed = np.array([x for _, _, _, x in edges], dtype=np.float64)
    adj = sp.csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
        shape=(n, n),
    )
    labels = partition(adj, va, cfg.max_clique_size, cfg.louvain_resolution, cfg.seed, cfg.split_method,
                           cfg.merge_small_cliques, cfg.louvain_max_level)
    agent_lane = np.full(n, -1, dtype=np.int64)
    for i, li in lane.items():
        agent_lane[i] = li
    skipped = tuple(c for c, on in (("barrier", cfg.barrier_on), ("lanes", cfg.lanes_on)) if on and vmap is None)
    return CliqueResult(
        clique_ids=labels,
        edges=e,
        weights=w,
        edge_distance=ed,
        pruned_pairs=np.array([(a, b) for a, b, _, _ in pruned], dtype=np.int64).reshape(-1, 2),
        pruned_reasons=np.array([r for _, _, r, _ in pruned], dtype=np.uint8),
        pruned_distance=np.array([x for _, _, _, x in pruned], dtype=np.float64),
        valid=va.copy(),
        xy=P.copy(),
        types=T.astype(np.int8),
        agent_lane=agent_lane,
        config=cfg,
        skipped=skipped,
    )


def reference_form_cliques_from_states(
    xy: ArrayLike,
    heading: ArrayLike,
    vel: ArrayLike,
    types: ArrayLike,
    vmap: VectorMap | None,
    dt: float,
    config: CliqueConfig | None = None,
    valid: ArrayLike | None = None,
) -> CliqueResult:
    """Per-pair Python version of :func:`simmf.cliques.form_cliques_from_states` (same result type)."""
    cfg = config if config is not None else CliqueConfig()
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = P.shape[0]
    H = np.asarray(heading, dtype=np.float64).reshape(n)
    V = np.asarray(vel, dtype=np.float64).reshape(n, 2)
    T = np.asarray(types).astype(np.int64).reshape(n)
    va = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool).reshape(n)
    act = [i for i in range(n) if va[i]]
    use_dir = cfg.direction_on
    use_bar = cfg.barrier_on and vmap is not None
    use_lane = cfg.lanes_on and vmap is not None
    d0m, dm, cm = cfg.d0, cfg.direction_d, cfg.lane_c
    horizon = cfg.horizon_steps * dt
    eta = cfg.eta_s(dt)
    ped = int(AgentType.PEDESTRIAN)

    traj, uvel = _reference_propagation(act, P, H, V, T, cfg, dt)

    # lanes
    lane = {i: -1 for i in act}
    reach: dict[int, set[int]] = {i: set() for i in act}
    ped_lanes: dict[int, set[int]] = {i: set() for i in act}
    conf: set[tuple[int, int]] = set()
    if use_lane and vmap is not None and len(act) > 1:
        conf, cw_lanes = _map_relations(vmap)
        graph = lane_graph(vmap, cfg.lane_include_neighbors)
        for i in act:
            ux, uy = uvel[i]
            if T[i] != ped:
                li, s = lane_of_brute_force(
                    vmap, float(P[i, 0]), float(P[i, 1]), float(H[i]),
                    cfg.lane_assign_max_dist_m, cfg.lane_assign_max_heading_rad,
                )
                lane[i] = li
                budget = max(math.hypot(ux, uy) * horizon, cfg.lane_min_reach_m)
                reach[i] = reachable_brute_force(graph, li, s, budget)
            else:
                a = (float(P[i, 0]), float(P[i, 1]))
                b = (a[0] + horizon * ux, a[1] + horizon * uy)
                geom = shapely.LineString([a, b]) if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-9 else shapely.Point(a)
                for cidx, cw in enumerate(vmap.crosswalks):
                    if shapely.Polygon(cw.polygon).distance(geom) <= cfg.crosswalk_margin_m:
                        ped_lanes[i] |= cw_lanes[cidx]
    barrier_segs = _reference_barrier_segments(vmap, cfg) if use_bar and vmap is not None else []
    candidates = reference_neighbour_pairs(act, P, uvel, cfg, dt)

    edges: list[tuple[int, int, float, float]] = []
    pruned: list[tuple[int, int, int, float]] = []
    for ai, i in enumerate(act):
        for j in act[ai + 1:]:
            if candidates is not None and (i, j) not in candidates:
                continue
            ti, tj = int(T[i]), int(T[j])
            d = min(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(traj[i], traj[j], strict=True))
            a_dist = _term(d, _table(d0m, ti, tj), cfg.alpha_cap)
            c = _table(cm, ti, tj) if use_lane else 0.0
            if a_dist == 0.0 and not d < c:
                continue
            # lanes
            interact = False
            gated = lane[i] >= 0 and lane[j] >= 0
            if gated:
                interact = any(a == b or (a, b) in conf for a in reach[i] for b in reach[j])
            elif T[i] == ped and lane[j] >= 0:
                interact = bool(ped_lanes[i] & reach[j])
            elif T[j] == ped and lane[i] >= 0:
                interact = bool(ped_lanes[j] & reach[i])
            a_lane = cfg.lane_weight * _term(d, c, cfg.alpha_cap) if (use_lane and interact) else 0.0
            g_lane = not (use_lane and gated and not interact)
            if a_dist == 0.0 and a_lane == 0.0:
                continue
            # direction
            g_dir = g_apart = True
            if use_dir:
                rx, ry = float(P[i, 0] - P[j, 0]), float(P[i, 1] - P[j, 1])
                wx, wy = uvel[i][0] - uvel[j][0], uvel[i][1] - uvel[j][1]
                ww = wx * wx + wy * wy
                rw = rx * wx + ry * wy
                tmin = min(max(-rw / ww, 0.0), eta) if ww > 0 else 0.0
                g_dir = math.hypot(rx + tmin * wx, ry + tmin * wy) < _table(dm, ti, tj)
                g_apart = g_dir or not (rw > cfg.receding_speed_mps * math.hypot(rx, ry))
            # barrier
            g_bar = True
            if use_bar:
                pa = (float(P[i, 0]), float(P[i, 1]))
                pb = (float(P[j, 0]), float(P[j, 1]))
                g_bar = pa == pb or not any(segments_cross(pa, pb, q1, q2) for q1, q2 in barrier_segs)
            alpha = (a_dist if (g_dir and g_lane and g_bar) else 0.0) + (a_lane if g_apart else 0.0)
            if alpha > cfg.edge_threshold:
                edges.append((i, j, alpha, d))
                continue
            r = 0
            if (a_dist > 0 and not g_dir) or (a_lane > 0 and not g_apart):
                r |= REASON_DIRECTION
            if a_dist > 0 and not g_bar:
                r |= REASON_BARRIER
            if a_dist > 0 and not g_lane:
                r |= REASON_NO_LANE_OVERLAP
            if r == 0:
                r = REASON_BELOW_THRESHOLD
            pruned.append((i, j, r, d))

    return _reference_result(edges, pruned, lane, P, T, va, vmap, cfg)
