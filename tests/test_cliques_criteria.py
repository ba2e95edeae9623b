"""Each clique criterion on hand-built scenes with known answers (the paper's Fig. 1 panels) and its
vectorised kernel against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simmf.cliques import CliqueConfig, form_cliques_from_states
from simmf.cliques.barrier import blocked_by_barrier, blocking_dividers
from simmf.cliques.direction import min_separation, receding
from simmf.cliques.distance import (
    candidate_pair_chunks,
    closest_future_distance,
    distance_term,
    neighbour_pairs,
    propagation_velocity,
)
from simmf.maps import BARRIER_KINDS_DEFAULT, Divider, DividerKind, Lane, VectorMap
from simmf.maps.geometry import segments_intersect
from test_cliques_builders import (
    P,
    V,
    agents,
    crosswalk_map,
    divided_road,
    merge_map,
    undivided_road,
)

SIMMF = CliqueConfig()
SCEPT = CliqueConfig.preset("scept")


def run(rows: list[tuple[int, float, float, float, float]], vmap: VectorMap | None, cfg: CliqueConfig = SIMMF):
    s = agents(rows, vmap)
    return form_cliques_from_states(*s.args(), config=cfg)


# ---------------------------------------------------------------------------------------- distance
def test_closest_future_distance_matches_stepping() -> None:
    rng = np.random.default_rng(1)
    r0 = rng.normal(0, 20, (500, 2))
    w = rng.normal(0, 8, (500, 2))
    w[:20] = 0.0
    for k0, k1, dt in ((1, 11, 0.5), (0, 11, 0.5), (1, 1, 0.4), (0, 30, 0.1)):
        d, kbest = closest_future_distance(r0, w, dt, k0, k1)
        ks = np.arange(k0, k1 + 1)
        brute = np.linalg.norm(r0[:, None] + (ks * dt)[None, :, None] * w[:, None], axis=2)
        np.testing.assert_allclose(d, brute.min(axis=1), rtol=1e-12, atol=1e-9)
        assert ((kbest >= k0) & (kbest <= k1)).all()


def test_propagation_velocity_by_type() -> None:
    heading = np.array([0.0, 0.0, np.pi / 2, 1.0])
    vel = np.array([[3.0, 4.0], [-2.0, 0.0], [1.0, 0.0], [0.3, 0.4]])
    types = np.array([V, V, P, 2])
    u = propagation_velocity(heading, vel, types)
    np.testing.assert_allclose(u[0], [5.0, 0.0])  # speed 5 along the heading
    np.testing.assert_allclose(u[1], [-2.0, 0.0])  # reversing keeps going backwards
    np.testing.assert_allclose(u[2], [1.0, 0.0])  # pedestrian: constant velocity
    np.testing.assert_allclose(np.linalg.norm(u[3]), 0.5)  # cyclist: unicycle
    np.testing.assert_allclose(u[3] / 0.5, [math.cos(1.0), math.sin(1.0)])


def test_distance_term_guard_and_cut() -> None:
    d = np.array([0.0, 1.0, 10.0, 19.999, 20.0, 50.0])
    a = distance_term(d, np.full(6, 20.0), alpha_cap=10.0)
    np.testing.assert_allclose(a, [10.0, 10.0, 2.0, 20 / 19.999, 0.0, 0.0])
    assert np.isfinite(a).all()


def test_candidates_cover_every_close_pair() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(0, 200, (300, 2))
    u = rng.normal(0, 6, (300, 2))
    radius = rng.choice([5.0, 20.0, 40.0], 300)
    got = set()
    for i, j in candidate_pair_chunks(xy, u, radius, 0.5, 1, 11, chunk_agents=37):
        assert (i < j).all()
        got |= set(zip(i.tolist(), j.tolist(), strict=True))
    ii, jj = np.triu_indices(300, 1)
    d, _ = closest_future_distance(xy[ii] - xy[jj], u[ii] - u[jj], 0.5, 1, 11)
    need = d < np.minimum(radius[ii], radius[jj])
    missing = {(int(a), int(b)) for a, b in zip(ii[need], jj[need], strict=True)} - got
    assert not missing
    assert len(got) < ii.size / 4  # the tree prunes most of the 44,850 pairs


def brute_force_neighbours(xy: np.ndarray, u: np.ndarray, dt: float, k0: int, k1: int, m: int) -> set[tuple[int, int]]:
    """The definition: at each step every agent keeps its m nearest others (squared distance, ties by
    index); a pair counts when either kept the other."""
    n = xy.shape[0]
    out: set[tuple[int, int]] = set()
    for k in range(k0, k1 + 1):
        q = xy + (k * dt) * u
        for i in range(n):
            d = q[i] - q
            d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
            d2[i] = np.inf
            for j in np.lexsort((np.arange(n), d2))[:min(m, n - 1)].tolist():
                out.add((min(i, j), max(i, j)))
    return out


@pytest.mark.parametrize("m", [1, 2, 6])
def test_neighbour_candidates_are_the_nearest_at_each_step(m: int) -> None:
    rng = np.random.default_rng(m)
    # random crowd, an integer grid at rest (exact ties everywhere), coincident agents, tiny scenes
    grid = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0)), -1).reshape(-1, 2) * 3.0
    same = np.repeat(rng.uniform(0, 20, (6, 2)), 3, axis=0)
    scenes = [(rng.uniform(0, 60, (150, 2)), rng.normal(0, 5, (150, 2))),
              (grid, np.zeros_like(grid)), (same, np.repeat(rng.normal(0, 2, (6, 2)), 3, axis=0)),
              (rng.uniform(0, 5, (2, 2)), np.zeros((2, 2))), (rng.uniform(0, 5, (3, 2)), rng.normal(0, 1, (3, 2)))]
    for xy, u in scenes:
        radius = np.full(xy.shape[0], 40.0)
        i, j = neighbour_pairs(xy, u, radius, 0.5, 1, 11, m)
        assert (i < j).all() and (np.diff(i * xy.shape[0] + j) > 0).all()  # sorted, unique
        assert set(zip(i.tolist(), j.tolist(), strict=True)) == brute_force_neighbours(xy, u, 0.5, 1, 11, m)
        # at most m per agent and step, in either direction
        assert np.bincount(np.r_[i, j], minlength=xy.shape[0]).max() <= 2 * m * 11


def test_neighbour_candidates_stay_linear_as_density_grows() -> None:
    """Bounded candidates: at most m per agent and step whatever the density (4x the agents on the same
    area), while the pairs within reach grow with the density."""
    rng = np.random.default_rng(5)
    bounded, every = [], []
    for n in (500, 2000):
        xy, u = rng.uniform(0, 100, (n, 2)), rng.normal(0, 5, (n, 2))
        i, _ = neighbour_pairs(xy, u, np.full(n, 40.0), 0.5, 1, 11, 6)
        bounded.append(i.size / n)
        every.append(sum(c.size for c, _ in candidate_pair_chunks(xy, u, np.full(n, 40.0), 0.5, 1, 11, 512)) / n)
    assert max(bounded) <= 6 * 11
    assert every[1] > 3.5 * every[0] and every[1] > 20 * bounded[1]


def test_neighbour_cap_at_n_equals_all_pairs() -> None:
    """With max_neighbours >= N - 1 every pair is a candidate: the same result as no cap."""
    rng = np.random.default_rng(11)
    rows = [(int(rng.choice([V, P])), *rng.uniform(-20, 20, 2), rng.uniform(-np.pi, np.pi), rng.uniform(0, 8))
            for _ in range(40)]
    for vmap in (None, divided_road()):
        a = run(rows, vmap, SIMMF.replace(max_neighbours=None))
        b = run(rows, vmap, SIMMF.replace(max_neighbours=39))
        c = run(rows, vmap, SIMMF.replace(max_neighbours=2))
        assert a.edges.tolist() == b.edges.tolist() and a.clique_ids.tolist() == b.clique_ids.tolist()
        assert a.pruned_pairs.tolist() == b.pruned_pairs.tolist()
        # a tight cap keeps a subset of the edges, with the same weights
        ka = {tuple(e): w for e, w in zip(a.edges.tolist(), a.weights.tolist(), strict=True)}
        assert c.edges.shape[0] < a.edges.shape[0]
        assert all(ka[tuple(e)] == w for e, w in zip(c.edges.tolist(), c.weights.tolist(), strict=True))
        status, _, _ = c.pair_status(*a.edges[~np.isin(a.edges[:, 0] * 40 + a.edges[:, 1],
                                                        c.edges[:, 0] * 40 + c.edges[:, 1])][0])
        assert status in ("none", "pruned")


def test_panel2_distance_threshold_and_scept_weight() -> None:
    """Fig. 1(2): pairs beyond d0 get no edge; within d0 ScePT's weight is d0 / d."""
    far = run([(V, 0.0, 0.0, 0.0, 0.0), (V, 50.0, 0.0, 0.0, 0.0)], None, SCEPT)
    assert far.edges.shape[0] == 0 and far.pruned_pairs.shape[0] == 0
    assert far.pair_status(0, 1)[0] == "none"
    near = run([(V, 0.0, 0.0, 0.0, 0.0), (V, 16.0, 0.0, 0.0, 0.0), (P, 0.0, 4.0, 0.0, 0.0)], None, SCEPT)
    assert near.edges.tolist() == [[0, 1], [0, 2]]
    np.testing.assert_allclose(near.weights, [20 / 16, 5 / 4])
    assert near.clique_ids[0] == near.clique_ids[1] == near.clique_ids[2]


# ---------------------------------------------------------------------------------------- direction
def test_min_separation_against_dense_sampling() -> None:
    rng = np.random.default_rng(3)
    r = rng.normal(0, 15, (400, 2))
    w = rng.normal(0, 5, (400, 2))
    w[:10] = 0
    eta = 5.5
    dmin, t = min_separation(r, w, eta)
    ts = np.linspace(0, eta, 5001)
    dense = np.linalg.norm(r[:, None] + ts[None, :, None] * w[:, None], axis=2).min(axis=1)
    assert (dmin <= dense + 1e-9).all()
    np.testing.assert_allclose(dmin, dense, atol=5e-3)
    assert ((t >= 0) & (t <= eta)).all()


def test_direction_is_symmetric_and_receding_sign() -> None:
    r = np.array([[10.0, 0.0], [10.0, 0.0], [10.0, 0.0]])
    w = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    d1, _ = min_separation(r, w, 5.0)
    d2, _ = min_separation(-r, -w, 5.0)
    np.testing.assert_allclose(d1, d2)
    assert receding(r, w, 0.1).tolist() == [True, False, False]


def test_panel1_moving_apart_pruned_by_direction() -> None:
    """Fig. 1(1): agents within d0 that move away from each other are pruned by direction."""
    rows = [(V, 0.0, 0.0, math.pi, 2.0), (V, 12.0, 0.0, 0.0, 2.0),  # vehicles separating, 12 m apart
            (P, 100.0, 0.0, math.pi, 0.4), (P, 102.2, 0.0, 0.0, 0.4)]  # pedestrians separating, 2.2 m
    r = run(rows, None)
    assert r.edges.shape[0] == 0
    assert r.pruned_pairs.tolist() == [[0, 1], [2, 3]]
    assert [set(x) for x in r.pruned_reason_names()] == [{"direction"}, {"direction"}]
    assert len(set(r.clique_ids.tolist())) == 4
    wo_d = run(rows, None, CliqueConfig.preset("wo_D"))
    assert wo_d.edges.tolist() == [[0, 1], [2, 3]]


def test_passing_each_other_pruned_but_closing_kept() -> None:
    rows = [(V, 0.0, 0.0, 0.0, 10.0), (V, 30.0, 8.0, math.pi, 10.0),  # pass at 8 m > D = 6 m
            (V, 0.0, 100.0, 0.0, 10.0), (V, 30.0, 100.5, math.pi, 10.0)]  # head-on, 0.5 m
    r = run(rows, None)
    assert r.edges.tolist() == [[2, 3]]
    assert r.pair_status(0, 1) == ("pruned", pytest.approx(8.0), ("direction",))
    assert r.clique_ids[2] == r.clique_ids[3] != r.clique_ids[0]


# ---------------------------------------------------------------------------------------- barrier
def test_panel3_barrier_prunes_across_median() -> None:
    """Fig. 1(3): A and B approach each other, but a road divider separates them."""
    rows = [(V, 0.0, -2.0, 0.0, 10.0), (V, 30.0, 2.0, math.pi, 10.0)]
    only_bar = CliqueConfig(use_lanes=False)
    r = run(rows, divided_road(), only_bar)
    assert r.edges.shape[0] == 0
    assert r.pair_status(0, 1) == ("pruned", pytest.approx(4.0), ("barrier",))
    assert "barrier" in r.explain(0, 1)
    # full SIMMF: also no lane overlap (opposite carriageways)
    full = run(rows, divided_road())
    assert set(full.pair_status(0, 1)[2]) == {"barrier", "no_lane_overlap"}
    # a dashed centre line is not a barrier
    dashed = run(rows, undivided_road(), only_bar)
    assert dashed.edges.tolist() == [[0, 1]]
    # without the barrier criterion the median is ignored
    wo_b = run(rows, divided_road(), CliqueConfig(use_barrier=False, use_lanes=False))
    assert wo_b.edges.tolist() == [[0, 1]]
    # the barrier kinds are configurable
    no_median = CliqueConfig(use_lanes=False, barrier_kinds=frozenset({DividerKind.CURB}))
    assert run(rows, divided_road(), no_median).edges.tolist() == [[0, 1]]


def test_barrier_kernel_against_brute_force() -> None:
    rng = np.random.default_rng(4)
    divs = []
    for k in range(30):
        pts = rng.uniform(0, 100, (int(rng.integers(2, 5)), 2))
        if k % 5 == 0:
            pts[:, 1] = pts[0, 1]  # horizontal polyline
        divs.append(Divider(f"d{k}", DividerKind(k % len(DividerKind)), pts))
    vmap = VectorMap("bar", dividers=tuple(divs))
    p = rng.uniform(0, 100, (2000, 2))
    q = p + rng.normal(0, 15, (2000, 2))
    q[:50] = p[:50]  # zero-length query segments
    p[50] = divs[0].polyline[0]
    q[50] = divs[0].polyline[0] + np.array([0.0, 5.0])  # touches a divider end point
    kinds = BARRIER_KINDS_DEFAULT
    got = blocked_by_barrier(vmap, p, q, kinds)
    segs = [(d.polyline[k], d.polyline[k + 1]) for d in divs if d.kind in kinds for k in range(len(d.polyline) - 1)]
    a = np.array([s[0] for s in segs])
    b = np.array([s[1] for s in segs])
    brute = segments_intersect(p[:, None], q[:, None], a[None], b[None]).any(axis=1)
    assert got.tolist() == brute.tolist()
    assert got.sum() > 100
    assert got[50] == (divs[0].kind in kinds)
    qi, di = blocking_dividers(vmap, p, q, kinds)
    assert set(qi.tolist()) == set(np.flatnonzero(got).tolist())
    assert all(divs[d].kind in kinds for d in di.tolist())
    assert not blocked_by_barrier(None, p, q, kinds).any()
    assert not blocked_by_barrier(vmap, p, q, frozenset()).any()


def test_crossing_kernel_equals_segments_intersect_on_degenerate_grids() -> None:
    """The phased kernel (sides of the separator first, touching tests only where they can hold) gives
    segments_intersect's answers, on integer grids full of collinear and touching cases, whether the
    touching hint is exact or all True, and with agents on separator vertices through the criterion's
    per-agent hint."""
    from simmf.cliques.barrier import _crossing, near_separators

    rng = np.random.default_rng(12)
    for _ in range(30):
        p, q, a, b = (rng.integers(-3, 4, (3000, 2)).astype(float) for _ in range(4))
        idx = np.arange(3000)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        inside = (((lo <= p) & (p <= hi)).all(axis=1)) | (((lo <= q) & (q <= hi)).all(axis=1))
        want = segments_intersect(p, q, a, b)
        assert _crossing(p, q, a, b, idx, idx, inside).tolist() == want.tolist()
        assert _crossing(p, q, a, b, idx, idx, np.ones(3000, dtype=bool)).tolist() == want.tolist()
    vmap = VectorMap("grid", dividers=tuple(Divider(f"d{k}", DividerKind.CURB, rng.integers(0, 6, (3, 2)).astype(float))
                                            for k in range(8)))
    xy = rng.integers(0, 6, (60, 2)).astype(float)
    near = near_separators(vmap, xy, BARRIER_KINDS_DEFAULT)
    i, j = np.triu_indices(60, 1)
    got = blocked_by_barrier(vmap, xy[i], xy[j], BARRIER_KINDS_DEFAULT, near[i], near[j])
    assert got.tolist() == blocked_by_barrier(vmap, xy[i], xy[j], BARRIER_KINDS_DEFAULT).tolist()
    segs = [(d.polyline[k], d.polyline[k + 1]) for d in vmap.dividers for k in range(2)]
    a, b = np.array([s[0] for s in segs]), np.array([s[1] for s in segs])
    brute = segments_intersect(xy[i][:, None], xy[j][:, None], a[None], b[None]).any(axis=1)
    assert got.tolist() == (brute & (xy[i] != xy[j]).any(axis=1)).tolist() and near.any()


# ---------------------------------------------------------------------------------------- lanes
def merge_rows() -> list[tuple[int, float, float, float, float]]:
    s = 5.0 / math.sqrt(2.0)
    return [(V, -35.0, 0.0, 0.0, 10.0), (V, -s, -s, math.pi / 4, 10.0)]


def test_panel4_merging_lanes_grouped_beyond_d0() -> None:
    """Fig. 1(4): two vehicles on lanes that merge are grouped although their straight-line futures
    stay more than d0 = 20 m apart."""
    r = run(merge_rows(), merge_map())
    assert r.agent_lane.tolist() == [0, 1]
    assert r.edges.tolist() == [[0, 1]]
    d = float(r.edge_distance[0])
    assert 20.0 < d < 40.0
    np.testing.assert_allclose(r.weights[0], 40.0 / d)
    assert r.clique_ids[0] == r.clique_ids[1]
    assert run(merge_rows(), merge_map(), CliqueConfig.preset("wo_O")).edges.shape[0] == 0
    assert run(merge_rows(), None).edges.shape[0] == 0  # no map: lanes skipped


def test_lane_overlap_gate_and_following() -> None:
    # opposite lanes of an undivided road: close, direction-relevant, but no lane overlap
    r = run([(V, 0.0, -2.0, 0.0, 10.0), (V, 30.0, 2.0, math.pi, 10.0)], undivided_road())
    assert r.pair_status(0, 1)[2] == ("no_lane_overlap",)
    # same lane, same speed, 10 m gap: not direction-relevant (gap stays 10 m > D) but same lane ahead
    r = run([(V, 0.0, -2.0, 0.0, 10.0), (V, 10.0, -2.0, 0.0, 10.0)], undivided_road())
    assert r.edges.tolist() == [[0, 1]]
    np.testing.assert_allclose(r.weights, [40.0 / 10.0])
    # the leader pulls away: moving apart, so the lane term is dropped too
    r = run([(V, 0.0, -2.0, 0.0, 10.0), (V, 10.0, -2.0, 0.0, 15.0)], undivided_road())
    assert r.pair_status(0, 1)[2] == ("direction",)


def test_curb_corner_does_not_cut_crossing_lanes() -> None:
    """Two vehicles approaching an intersection on perpendicular roads: the straight segment between
    them cuts the corner through a curb, but their lanes cross, so the lane term keeps the edge."""
    lanes = (Lane("E", np.array([[-50.0, 0.0], [50.0, 0.0]])), Lane("N", np.array([[0.0, -50.0], [0.0, 50.0]])))
    curb = Divider("corner", DividerKind.CURB, np.array([[-50.0, -5.0], [-5.0, -5.0], [-5.0, -50.0]]))
    vmap = VectorMap("crossing", lanes=lanes, dividers=(curb,))
    rows = [(V, -15.0, 0.0, 0.0, 10.0), (V, 0.0, -30.0, math.pi / 2, 8.0)]
    r = run(rows, vmap)
    assert r.edges.tolist() == [[0, 1]]
    d = float(r.edge_distance[0])
    assert d < 20.0
    np.testing.assert_allclose(r.weights, [40.0 / d])  # the lane term; the distance term is gated
    wo_o = run(rows, vmap, CliqueConfig.preset("wo_O"))
    assert set(wo_o.pair_status(0, 1)[2]) == {"direction", "barrier"}


def test_pedestrian_on_or_heading_to_crosswalk() -> None:
    car = (V, -12.0, 0.0, 0.0, 10.0)
    on_cw = run([car, (P, 0.0, 6.0, 0.0, 0.0)], crosswalk_map())
    assert on_cw.edges.tolist() == [[0, 1]]
    d = float(on_cw.edge_distance[0])
    assert 5.0 < d < 15.0  # beyond the VP distance radius, within the lane reach
    np.testing.assert_allclose(on_cw.weights, [15.0 / d])
    heading_to = run([car, (P, 6.0, 6.0, math.pi, 1.5)], crosswalk_map())
    assert heading_to.edges.tolist() == [[0, 1]]
    away = run([car, (P, 10.0, 6.0, 0.0, 0.0)], crosswalk_map())  # standing next to the road, no crosswalk
    assert away.edges.shape[0] == 0
    assert run([car, (P, 0.0, 6.0, 0.0, 0.0)], crosswalk_map(), CliqueConfig.preset("wo_O")).edges.shape[0] == 0
