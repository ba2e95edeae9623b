"""VectorMap validation and MapIndex queries against brute-force answers on random inputs."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
import shapely

from simmf.maps import Divider, DividerKind, Lane, MapValidationError, PolygonElement, VectorMap
from simmf.maps.geometry import project_to_segments, resample_polyline, segments_intersect
from simmf.maps.vector_map import drop_dangling_references


def random_map(seed: int, n_lanes: int = 25) -> VectorMap:
    """Random wiggly lanes on a 200 m square; lane i+1 succeeds lane i in chains of 5, some branches."""
    rng = np.random.default_rng(seed)
    lanes = []
    for i in range(n_lanes):
        start = rng.uniform(0, 200, 2)
        ang = rng.uniform(-np.pi, np.pi)
        pts = [start]
        for _ in range(int(rng.integers(2, 6))):
            ang += rng.normal(0, 0.3)
            pts.append(pts[-1] + rng.uniform(3, 15) * np.array([np.cos(ang), np.sin(ang)]))
        succ = []
        if i % 5 != 4 and i + 1 < n_lanes:
            succ.append(f"L{i + 1}")
        if i % 7 == 0 and i + 3 < n_lanes:
            succ.append(f"L{i + 3}")
        lanes.append(Lane(f"L{i}", np.array(pts), successors=tuple(succ)))
    dividers = [Divider(f"D{k}", DividerKind(k % 10), rng.uniform(0, 200, (int(rng.integers(2, 5)), 2)))
                for k in range(30)]
    cw = [PolygonElement(f"C{k}", np.array(shapely.Point(rng.uniform(0, 200, 2)).buffer(6, 2).exterior.coords))
          for k in range(6)]
    return VectorMap(f"rand{seed}", lanes=tuple(lanes), dividers=tuple(dividers), crosswalks=tuple(cw),
                     drivable_areas=(PolygonElement("da", np.array([[0, 0], [120, 0], [120, 200], [0, 200.0]])),))


def brute_lane_of(vm: VectorMap, p: np.ndarray, h: float | None, max_dist: float, max_dh: float,
                  w: float) -> tuple[int, float, float]:
    best = (np.inf, -1, np.inf, 0.0)
    for li, ln in enumerate(vm.lanes):
        c = ln.centerline
        s0 = 0.0
        for k in range(len(c) - 1):
            a, b = c[k], c[k + 1]
            seg_len = float(np.linalg.norm(b - a))
            d, u = project_to_segments(p[None], a[None], b[None])
            hd = np.arctan2(*(b - a)[::-1])
            cost = float(d[0])
            if h is not None:
                dh = abs((h - hd + np.pi) % (2 * np.pi) - np.pi)
                if dh > max_dh:
                    s0 += seg_len
                    continue
                cost += w * dh
            if d[0] <= max_dist and cost < best[0]:
                best = (cost, li, float(d[0]), s0 + float(u[0]) * seg_len)
            s0 += seg_len
    return best[1], best[2], best[3]


@pytest.mark.parametrize("seed", range(6))
def test_lane_of_matches_brute_force(seed: int) -> None:
    vm = random_map(seed)
    rng = np.random.default_rng(100 + seed)
    # points near lanes (so there are hits) and uniformly random ones
    lane_pts = np.concatenate([ln.centerline for ln in vm.lanes])
    pts = np.concatenate([lane_pts[rng.integers(0, len(lane_pts), 60)] + rng.normal(0, 1.5, (60, 2)),
                          rng.uniform(0, 200, (40, 2))])
    hd = rng.uniform(-np.pi, np.pi, len(pts))
    for heading in (hd, None):
        lane, dist, s = vm.index.lane_of(pts, heading, max_dist_m=3.0, max_heading_diff_rad=np.pi / 3)
        for k in range(len(pts)):
            bl, bd, bs = brute_lane_of(vm, pts[k], None if heading is None else float(heading[k]), 3.0, np.pi / 3, 2.0)
            assert lane[k] == bl, (k, lane[k], bl)
            if bl >= 0:
                assert dist[k] == pytest.approx(bd, abs=1e-9)
                assert s[k] == pytest.approx(bs, abs=1e-6)
    assert (vm.index.lane_of(pts, hd)[0] >= 0).sum() > 10


def brute_reachable(vm: VectorMap, lane: int, s: float, budget: float) -> set[int]:
    """BFS over successors: lane j reachable if distance from the agent to j's start < budget."""
    li = vm.lane_index
    out = {lane}
    best = {lane: -s}
    q = deque([lane])
    while q:
        i = q.popleft()
        d_end = best[i] + vm.lanes[i].length
        for sid in vm.lanes[i].successors:
            j = li[sid]
            if d_end < budget and d_end < best.get(j, np.inf):
                best[j] = d_end
                out.add(j)
                q.append(j)
    return out


@pytest.mark.parametrize("seed", range(4))
def test_reachable_lanes_matches_bfs(seed: int) -> None:
    vm = random_map(seed, 40)
    rng = np.random.default_rng(seed)
    n = 50
    lanes = rng.integers(-1, vm.index.num_lanes, n)
    s = np.array([rng.uniform(0, vm.lanes[i].length) if i >= 0 else 0.0 for i in lanes])
    budget = rng.uniform(0, 60, n)
    r = vm.index.reachable_lanes(lanes, s, budget, chunk=7).toarray()
    assert r.shape == (n, 40)
    for k in range(n):
        expect = brute_reachable(vm, int(lanes[k]), s[k], budget[k]) if lanes[k] >= 0 else set()
        assert set(np.flatnonzero(r[k])) == expect, k


def test_areas_and_conflicts_match_shapely() -> None:
    vm = random_map(7)
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 200, (400, 2))
    polys = [shapely.Polygon(c.polygon) for c in vm.crosswalks]
    cw = vm.index.crosswalk_at(pts)
    for k, p in enumerate(pts):
        inside = [i for i, pg in enumerate(polys) if pg.intersects(shapely.Point(p))]
        assert cw[k] == (inside[0] if inside else -1)
    np.testing.assert_array_equal(vm.index.on_drivable(pts), pts[:, 0] <= 120)
    assert (vm.index.walkway_at(pts) == -1).all()
    lines = [shapely.LineString(ln.centerline) for ln in vm.lanes]
    conf = vm.index.lane_conflicts.toarray()
    for i in range(len(lines)):
        for j in range(len(lines)):
            assert conf[i, j] == (i != j and lines[i].intersects(lines[j]))
    cl = vm.index.crosswalk_lanes().toarray()
    for c, pg in enumerate(polys):
        for j, ln in enumerate(lines):
            assert cl[c, j] == pg.intersects(ln)


def test_divider_candidates_cover_all_true_crossings() -> None:
    vm = random_map(3)
    rng = np.random.default_rng(0)
    p, q = rng.uniform(0, 200, (300, 2)), rng.uniform(0, 200, (300, 2))
    a, b, kind, _ = vm.index.divider_segments
    kinds = {DividerKind.ROAD_DIVIDER, DividerKind.CURB}
    qi, si = vm.index.divider_candidates(p, q, kinds)
    assert np.isin(kind[si], [int(k) for k in kinds]).all()
    fast = np.zeros(300, bool)
    hit = segments_intersect(p[qi], q[qi], a[si], b[si])
    fast[qi[hit]] = True
    for k in range(300):
        truth = any(shapely.LineString([p[k], q[k]]).intersects(shapely.LineString([a[j], b[j]]))
                    for j in range(len(a)) if kind[j] in {int(x) for x in kinds})
        assert fast[k] == truth


def test_segments_intersect_against_shapely() -> None:
    rng = np.random.default_rng(5)
    pts = rng.integers(0, 6, (2000, 4, 2)).astype(float)  # integer grid: many collinear / touching cases
    got = segments_intersect(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    for k in range(len(pts)):
        a = shapely.LineString(pts[k, :2]) if not np.array_equal(pts[k, 0], pts[k, 1]) else shapely.Point(pts[k, 0])
        b = shapely.LineString(pts[k, 2:]) if not np.array_equal(pts[k, 2], pts[k, 3]) else shapely.Point(pts[k, 2])
        assert got[k] == a.intersects(b), pts[k]


def test_map_validation_errors() -> None:
    c = np.array([[0, 0], [1, 0.0]])
    with pytest.raises(MapValidationError, match=r"lanes\[0\].*successors.*'zz'"):
        VectorMap("m", lanes=(Lane("a", c, successors=("zz",)),))
    with pytest.raises(MapValidationError, match="duplicate"):
        VectorMap("m", lanes=(Lane("a", c), Lane("a", c)))
    with pytest.raises(ValueError, match="centerline"):
        Lane("a", np.array([[0, 0.0]]))
    with pytest.raises(ValueError, match="NaN"):
        Lane("a", np.array([[0, 0], [np.nan, 1]]))
    with pytest.raises(ValueError, match="divider kind"):
        Divider("d", "wall", c)
    lanes, dropped = drop_dangling_references([Lane("a", c, successors=("b", "ghost"), left_neighbors=("x",)),
                                               Lane("b", c)])
    assert dropped == 2 and lanes[0].successors == ("b",)
    VectorMap("ok", lanes=tuple(lanes))


def test_empty_map_queries() -> None:
    vm = VectorMap("empty")
    lane, d, _ = vm.index.lane_of(np.zeros((3, 2)), np.zeros(3))
    assert (lane == -1).all() and np.isinf(d).all()
    assert vm.index.reachable_lanes(lane, np.zeros(3), 10.0).shape == (3, 0)
    assert vm.index.divider_candidates(np.zeros((2, 2)), np.ones((2, 2)))[0].size == 0
    assert (vm.index.crosswalk_at(np.zeros((2, 2))) == -1).all()


def test_resample_polyline() -> None:
    p = resample_polyline(np.array([[0, 0], [10, 0], [10, 10.0]]), 1.0)
    assert len(p) == 21 and np.allclose(p[0], [0, 0]) and np.allclose(p[-1], [10, 10])
    assert np.diff(p, axis=0).__abs__().sum(axis=1).max() <= 1.0 + 1e-9
