"""Spatial indices of a :class:`~simmf.maps.VectorMap`, built once per map and reused.

* lane segments in a KD-tree (scipy ``cKDTree`` on the midpoints of segment pieces of at most
  ``LANE_PIECE_M``, with each segment's heading)
  for heading-aware "which lane is this agent on" queries, exact with respect to the polyline;
* the lane graph as a sparse matrix (successor edges weighted by lane length) for "lanes
  reachable within L metres";
* shapely 2 ``STRtree`` s over divider segments, crosswalks, walkways and drivable-area polygons.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from simmf.maps.elements import DividerKind, PolygonElement
from simmf.maps.geometry import project_to_segments
from simmf.scene.frames import wrap_angle

if TYPE_CHECKING:
    from simmf.maps.vector_map import VectorMap

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Longest piece (m) of a lane segment in the search tree of :meth:`MapIndex.lane_of`.
LANE_PIECE_M = 2.0


def _angle_diff(a: F64, b: F64) -> F64:
    return np.abs(wrap_angle(a - b))


class MapIndex:
    """Query structures over one map. Obtain through ``vector_map.index`` (cached)."""

    def __init__(self, vmap: VectorMap) -> None:
        self.map = vmap
        lanes = vmap.lanes
        self.num_lanes = len(lanes)
        a_list, b_list, lane_list, s0_list = [], [], [], []
        lengths = np.zeros(self.num_lanes)
        for i, ln in enumerate(lanes):
            c = ln.centerline
            seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
            keep = seg > 1e-9
            s0 = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
            a_list.append(c[:-1][keep])
            b_list.append(c[1:][keep])
            s0_list.append(s0[keep])
            lane_list.append(np.full(int(keep.sum()), i, dtype=np.int64))
            lengths[i] = seg.sum()
        empty2 = np.zeros((0, 2))
        #: lane segment start / end points ``[S, 2]``, owning lane ``[S]``, arc length at start ``[S]``
        self.seg_a: F64 = np.concatenate(a_list) if a_list else empty2
        self.seg_b: F64 = np.concatenate(b_list) if b_list else empty2
        self.seg_lane: I64 = np.concatenate(lane_list) if lane_list else np.zeros(0, np.int64)
        self.seg_s0: F64 = np.concatenate(s0_list) if s0_list else np.zeros(0)
        d = self.seg_b - self.seg_a
        self.seg_heading: F64 = np.arctan2(d[:, 1], d[:, 0])
        self.seg_len: F64 = np.linalg.norm(d, axis=1)
        self.lane_length: F64 = lengths

    # ------------------------------------------------------------------ lanes
    @functools.cached_property
    def lane_pieces(self) -> tuple[cKDTree | None, I64, float]:
        """KD-tree over the midpoints of the lane segments cut into pieces of at most
        :data:`LANE_PIECE_M` (so a short search radius finds long segments too; None without lanes), the
        segment of each piece ``[P]``, and the largest half piece length (m). Built on first use."""
        if not self.seg_len.size:
            return None, np.zeros(0, np.int64), 0.0
        pieces = np.maximum(np.ceil(self.seg_len / LANE_PIECE_M), 1).astype(np.int64)
        seg = np.repeat(np.arange(self.seg_len.size, dtype=np.int64), pieces)
        first = np.repeat(np.cumsum(pieces) - pieces, pieces)
        t = (np.arange(seg.size) - first + 0.5) / pieces[seg]
        tree = cKDTree(self.seg_a[seg] + t[:, None] * (self.seg_b - self.seg_a)[seg])
        return tree, seg, float((self.seg_len / pieces).max() / 2)

    def lane_of(
        self,
        xy: ArrayLike,
        heading: ArrayLike | None = None,
        max_dist_m: float = 3.0,
        max_heading_diff_rad: float = np.pi / 3,
        heading_weight_m_per_rad: float = 2.0,
    ) -> tuple[I64, F64, F64]:
        """Heading-aware lane assignment for points ``xy [N, 2]`` with headings ``[N]`` (rad).

        Among lane segments within ``max_dist_m`` whose heading differs from the agent's by at most
        ``max_heading_diff_rad`` (ignored when ``heading`` is None), pick the one minimising
        ``distance + heading_weight_m_per_rad * |heading difference|``.

        Returns ``(lane [N] (-1 when none), distance [N] (m, inf when none), s_along [N] (m along
        the lane's centerline))``.
        """
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = p.shape[0]
        lane = np.full(n, -1, dtype=np.int64)
        dist = np.full(n, np.inf)
        s_along = np.zeros(n)
        tree, piece_seg, half_piece = self.lane_pieces
        if n == 0 or tree is None:
            return lane, dist, s_along
        h = None if heading is None else np.asarray(heading, dtype=np.float64).reshape(-1)
        # every segment with a piece whose midpoint is within reach (a superset of the segments within
        # max_dist_m: the exact test follows; a segment met by several pieces repeats, harmlessly), found
        # by one dual-tree traversal in C
        r = (max_dist_m + half_piece) * (1.0 + 1e-9) + 1e-6
        hits = cKDTree(p).sparse_distance_matrix(tree, max_distance=r, output_type="ndarray")
        if hits.size == 0:
            return lane, dist, s_along
        q, seg = hits["i"].astype(np.int64), piece_seg[hits["j"]]
        dd, u = project_to_segments(p[q], self.seg_a[seg], self.seg_b[seg])
        ok = dd <= max_dist_m
        cost = dd.copy()
        if h is not None:
            dh = _angle_diff(h[q], self.seg_heading[seg])
            ok &= dh <= max_heading_diff_rad
            cost = cost + heading_weight_m_per_rad * dh
        q, seg, dd, u, cost = q[ok], seg[ok], dd[ok], u[ok], cost[ok]
        if q.size == 0:
            return lane, dist, s_along
        # lexicographic min of cost per query (ties -> lowest segment index, deterministic)
        order = np.lexsort((seg, cost, q))
        q, seg, dd, u = q[order], seg[order], dd[order], u[order]
        first = np.concatenate([[True], q[1:] != q[:-1]])
        qq, ss = q[first], seg[first]
        lane[qq] = self.seg_lane[ss]
        dist[qq] = dd[first]
        s_along[qq] = self.seg_s0[ss] + u[first] * self.seg_len[ss]
        return lane, dist, s_along

    @functools.cached_property
    def successor_graph(self) -> sp.csr_matrix:
        """``[L, L]`` sparse: entry ``(i, j)`` = length of lane ``i`` (m) when ``j`` succeeds ``i``."""
        li = self.map.lane_index
        rows, cols, w = [], [], []
        for i, ln in enumerate(self.map.lanes):
            for s in ln.successors:
                rows.append(i)
                cols.append(li[s])
                w.append(max(self.lane_length[i], 1e-6))
        return sp.csr_matrix((w, (rows, cols)), shape=(self.num_lanes, self.num_lanes))

    @functools.cached_property
    def neighbor_graph(self) -> sp.csr_matrix:
        """``[L, L]`` sparse lane-change edges (left/right neighbours), weight ~0 m."""
        li = self.map.lane_index
        rows, cols = [], []
        for i, ln in enumerate(self.map.lanes):
            for s in (*ln.left_neighbors, *ln.right_neighbors):
                rows.append(i)
                cols.append(li[s])
        return sp.csr_matrix((np.full(len(rows), 1e-6), (rows, cols)), shape=(self.num_lanes, self.num_lanes))

    def reachable_lanes(
        self,
        lane: ArrayLike,
        s_along: ArrayLike,
        distance_m: ArrayLike,
        include_neighbors: bool = False,
        chunk: int = 256,
    ) -> sp.csr_matrix:
        """Lanes an agent can reach within ``distance_m`` metres of travel along successors.

        ``lane [N]`` (from :meth:`lane_of`; -1 rows stay empty), ``s_along [N]`` (m) and
        ``distance_m`` (scalar or ``[N]``). Lane ``j`` is reachable when the along-lane distance from
        the agent's position to the *start* of ``j`` is below ``distance_m``; the agent's own lane
        is always included. With ``include_neighbors`` a lane change costs 0 m (the neighbour's
        start is treated as level with the current lane's start).

        Returns a boolean CSR matrix ``[N, L]``.
        """
        ln = np.asarray(lane, dtype=np.int64).reshape(-1)
        n = ln.shape[0]
        s = np.broadcast_to(np.asarray(s_along, dtype=np.float64), (n,))
        budget = np.broadcast_to(np.asarray(distance_m, dtype=np.float64), (n,))
        ok = ln >= 0
        if not ok.any() or self.num_lanes == 0:
            return sp.csr_matrix((n, self.num_lanes), dtype=bool)
        g = self.successor_graph
        if include_neighbors:
            g = (g + self.neighbor_graph).tocsr()
        starts, inv = np.unique(ln[ok], return_inverse=True)
        limit = float((budget[ok] + s[ok]).max())
        rows_out: list[I64] = []
        cols_out: list[I64] = []
        agent_idx = np.flatnonzero(ok)
        for c0 in range(0, starts.size, chunk):
            cs = starts[c0:c0 + chunk]
            dmat = dijkstra(g, directed=True, indices=cs, limit=limit)  # [c, L] from lane starts
            sel = (inv >= c0) & (inv < c0 + cs.size)
            ag = agent_idx[sel]
            d_ag = dmat[inv[sel] - c0]  # [a, L]
            reach = d_ag - s[ag, None] < budget[ag, None]
            reach[np.arange(ag.size), ln[ag]] = True
            r, cidx = np.nonzero(reach)
            rows_out.append(ag[r])
            cols_out.append(cidx)
        rows = np.concatenate(rows_out)
        cols = np.concatenate(cols_out)
        return sp.csr_matrix((np.ones(rows.size, dtype=bool), (rows, cols)), shape=(n, self.num_lanes))

    @functools.cached_property
    def lane_geometries(self) -> NDArray[Any]:
        return np.array([shapely.LineString(ln.centerline) for ln in self.map.lanes], dtype=object)

    @functools.cached_property
    def lane_conflicts(self) -> sp.csr_matrix:
        """``[L, L]`` symmetric boolean: lanes whose centerlines cross or touch (crossings, merges,
        diverges, consecutive lanes), excluding the diagonal."""
        if self.num_lanes == 0:
            return sp.csr_matrix((0, 0), dtype=bool)
        tree = shapely.STRtree(self.lane_geometries)
        i, j = tree.query(self.lane_geometries, predicate="intersects")
        keep = i != j
        m = sp.csr_matrix((np.ones(int(keep.sum()), bool), (i[keep], j[keep])), shape=(self.num_lanes,) * 2)
        return (m + m.T).astype(bool).tocsr()

    # ------------------------------------------------------------------ dividers
    @functools.cached_property
    def divider_segments(self) -> tuple[F64, F64, NDArray[np.int8], I64]:
        """All divider segments: ``(start [D, 2], end [D, 2], kind [D] int8, divider index [D])``."""
        a, b, k, idx = [], [], [], []
        for i, d in enumerate(self.map.dividers):
            pl = d.polyline
            a.append(pl[:-1])
            b.append(pl[1:])
            k.append(np.full(len(pl) - 1, int(d.kind), np.int8))
            idx.append(np.full(len(pl) - 1, i, np.int64))
        if not a:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int8), np.zeros(0, np.int64)
        return np.concatenate(a), np.concatenate(b), np.concatenate(k), np.concatenate(idx)

    @functools.cached_property
    def divider_tree(self) -> shapely.STRtree:
        """STRtree over divider *segments* (index = row of :attr:`divider_segments`)."""
        a, b, _, _ = self.divider_segments
        return shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)) if len(a) else [])

    def divider_candidates(
        self, p: ArrayLike, q: ArrayLike, kinds: Iterable[DividerKind] | None = None
    ) -> tuple[I64, I64]:
        """Bounding-box candidates between query segments ``p -> q`` (``[M, 2]`` each) and divider
        segments of the given kinds. Returns ``(query index [K], divider segment index [K])``; an exact
        test (e.g. :func:`~simmf.maps.geometry.segments_intersect`) is left to the caller."""
        pa = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        qa = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        if pa.shape[0] == 0 or len(self.divider_segments[0]) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        boxes = shapely.box(
            np.minimum(pa[:, 0], qa[:, 0]), np.minimum(pa[:, 1], qa[:, 1]),
            np.maximum(pa[:, 0], qa[:, 0]), np.maximum(pa[:, 1], qa[:, 1]),
        )
        qi, si = self.divider_tree.query(boxes)
        if kinds is not None:
            allowed = np.array(sorted(int(k) for k in kinds), dtype=np.int8)
            keep = np.isin(self.divider_segments[2][si], allowed)
            qi, si = qi[keep], si[keep]
        return qi.astype(np.int64), si.astype(np.int64)

    # ------------------------------------------------------------------ areas
    def _polygon_tree(self, elems: tuple[PolygonElement, ...]) -> shapely.STRtree:
        return shapely.STRtree(np.array([shapely.Polygon(e.polygon) for e in elems], dtype=object))

    @functools.cached_property
    def crosswalk_tree(self) -> shapely.STRtree:
        return self._polygon_tree(self.map.crosswalks)

    @functools.cached_property
    def walkway_tree(self) -> shapely.STRtree:
        return self._polygon_tree(self.map.walkways)

    @functools.cached_property
    def drivable_tree(self) -> shapely.STRtree:
        return self._polygon_tree(self.map.drivable_areas)

    @staticmethod
    def _containing(tree: shapely.STRtree, xy: ArrayLike) -> I64:
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(p.shape[0], -1, dtype=np.int64)
        if p.shape[0] == 0 or len(tree) == 0:
            return out
        qi, ti = tree.query(shapely.points(p), predicate="intersects")
        # lowest element index wins where polygons overlap (deterministic)
        order = np.lexsort((ti, qi))
        qi, ti = qi[order], ti[order]
        first = np.concatenate([[True], qi[1:] != qi[:-1]]) if qi.size else np.zeros(0, bool)
        out[qi[first]] = ti[first]
        return out

    def crosswalk_at(self, xy: ArrayLike) -> I64:
        """Index into ``map.crosswalks`` of the crosswalk containing each point ``[N, 2]``, or -1."""
        return self._containing(self.crosswalk_tree, xy)

    def walkway_at(self, xy: ArrayLike) -> I64:
        """Index into ``map.walkways`` of the walkway containing each point, or -1."""
        return self._containing(self.walkway_tree, xy)

    def on_drivable(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point ``[N, 2]`` lies in the drivable area."""
        return self._containing(self.drivable_tree, xy) >= 0

    def crosswalk_lanes(self) -> sp.csr_matrix:
        """``[C, L]`` boolean: lanes whose centerline crosses crosswalk ``c``."""
        c, nl = len(self.map.crosswalks), self.num_lanes
        if c == 0 or nl == 0:
            return sp.csr_matrix((c, nl), dtype=bool)
        tree = shapely.STRtree(self.lane_geometries)
        polys = np.array([shapely.Polygon(e.polygon) for e in self.map.crosswalks], dtype=object)
        ci, li = tree.query(polys, predicate="intersects")
        return sp.csr_matrix((np.ones(ci.size, bool), (ci, li)), shape=(c, nl))
