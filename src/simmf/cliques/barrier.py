"""Barrier criterion: a physical separator between two agents removes their distance edge.

The segment between the two agents' current positions is tested against every divider segment of
the barrier kinds (default :data:`simmf.maps.BARRIER_KINDS_DEFAULT`: road divider / median, guard
rail, curb, double solid line) with the orientation test
(:func:`simmf.maps.geometry.segments_intersect`: ``A, B`` on opposite sides of ``CD`` and ``C, D``
on opposite sides of ``AB``; touching counts). Candidates come from the map's STRtree over divider
segments of the barrier kinds only (built once per map and kind set, cached weakly), queried with the
bounding boxes of all pairs at once (the envelopes of the pair segments, the cheapest geometries to
build), so only the separators near a pair are tested, never all pairs x all lines. The exact test
runs in numpy passes over the (pair, segment) candidates: the sides of the separator's ends of the
pair's line (most candidates stop there), the sides of the agents of the separator's line for the
rest, and the touching cases only for the few candidates with a zero orientation or an agent inside
the separator's box (the same formulas as :func:`~simmf.maps.geometry.segments_intersect`, so the
answers are identical). The gate removes the
distance term (see :mod:`simmf.cliques.combine`); a lane relation, being a path in the
lane graph, is not cut by it.

Without a map, or with no separator of the chosen kinds, no pair is blocked; nor is a pair of
coincident agents (a zero-length segment lying on a separator would otherwise "touch" it).
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable

import numpy as np
import shapely
from numpy.typing import NDArray

from simmf.cliques.combine import REASON_BARRIER
from simmf.cliques.criterion import Criterion, PairBlock, Snapshot, Verdict
from simmf.maps.elements import DividerKind
from simmf.maps.geometry import segments_intersect
from simmf.maps.vector_map import VectorMap

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

_TREES: weakref.WeakKeyDictionary[VectorMap, dict[frozenset[DividerKind], tuple[shapely.STRtree, F64, F64]]] = (
    weakref.WeakKeyDictionary()
)


def barrier_segments(vmap: VectorMap, kinds: frozenset[DividerKind]) -> tuple[shapely.STRtree, F64, F64]:
    """``(STRtree over the segments of dividers of kinds, start [S, 2], end [S, 2])``, cached per map."""
    per_map = _TREES.setdefault(vmap, {})
    hit = per_map.get(kinds)
    if hit is None:
        a, b, kind, _ = vmap.index.divider_segments
        sel = np.isin(kind, np.array(sorted(int(k) for k in kinds), dtype=np.int8))
        a, b = np.ascontiguousarray(a[sel]), np.ascontiguousarray(b[sel])
        tree = shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)) if len(a) else [])
        hit = per_map[kinds] = (tree, a, b)
    return hit


def near_separators(vmap: VectorMap | None, xy: F64, kinds: Iterable[DividerKind]) -> NDArray[np.bool_]:
    """Points ``xy [N, 2]`` (m) that lie in (or within 1e-9 relative of) the bounding box of a divider
    segment of ``kinds`` ``[N]``: the only ones that can *touch* a separator whose two ends lie strictly
    on one side of the line through them (see :func:`_crossing`). A superset, from one STRtree query."""
    out = np.zeros(xy.shape[0], dtype=bool)
    kinds = frozenset(kinds)
    if vmap is None or xy.shape[0] == 0 or not kinds or not vmap.dividers:
        return out
    tree, a, _ = barrier_segments(vmap, kinds)
    if len(a) == 0:
        return out
    eps = 1e-9 * (1.0 + np.abs(xy).max(axis=1))
    qi, _ = tree.query(shapely.box(xy[:, 0] - eps, xy[:, 1] - eps, xy[:, 0] + eps, xy[:, 1] + eps))
    out[qi] = True
    return out


def _crossing(p: F64, q: F64, a: F64, b: F64, qi: I64, si: I64, maybe_touch: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """:func:`~simmf.maps.geometry.segments_intersect` of ``p[qi] -> q[qi]`` and ``a[si] -> b[si]`` (``[K]``
    candidates), the same answer at a fraction of the work. First the sides of ``a`` and ``b`` of the line
    through ``p, q`` (:func:`~simmf.maps.geometry.orientation` written out on the coordinate columns, same
    operations): where they lie strictly on one side there is no proper crossing, and ``p -> q`` can only
    touch ``a -> b`` with ``p`` or ``q`` inside the box of ``a -> b``: checked only where ``maybe_touch
    [K]`` (:func:`near_separators`), and the full test runs only where it holds. For the others (``a``,
    ``b`` on both sides or on the line) the sides of ``p`` and ``q`` of ``a -> b`` follow, and the touching
    tests run only where an orientation is exactly zero (elsewhere they are False)."""
    px, py, qx, qy = p[:, 0][qi], p[:, 1][qi], q[:, 0][qi], q[:, 1][qi]
    ax, ay, bx, by = a[:, 0][si], a[:, 1][si], b[:, 0][si], b[:, 1][si]
    dx, dy = qx - px, qy - py
    o12 = np.sign(dx * (ay - py) - dy * (ax - px)) * np.sign(dx * (by - py) - dy * (bx - px))
    out = np.zeros(qi.size, dtype=bool)
    k = np.flatnonzero(o12 <= 0)
    kpx, kpy, kqx, kqy, kax, kay = px[k], py[k], qx[k], qy[k], ax[k], ay[k]
    ex, ey = bx[k] - kax, by[k] - kay
    o34 = np.sign(ex * (kpy - kay) - ey * (kpx - kax)) * np.sign(ex * (kqy - kay) - ey * (kqx - kax))
    out[k] = (o12[k] < 0) & (o34 < 0)
    r = np.flatnonzero((o12 > 0) & maybe_touch)
    lo_x, hi_x = np.minimum(ax[r], bx[r]), np.maximum(ax[r], bx[r])
    lo_y, hi_y = np.minimum(ay[r], by[r]), np.maximum(ay[r], by[r])
    inside = ((lo_x <= px[r]) & (px[r] <= hi_x) & (lo_y <= py[r]) & (py[r] <= hi_y)) | (
        (lo_x <= qx[r]) & (qx[r] <= hi_x) & (lo_y <= qy[r]) & (qy[r] <= hi_y))
    z = np.concatenate([k[o12[k] * o34 == 0], r[inside]])
    if z.size:
        out[z] = segments_intersect(p[qi[z]], q[qi[z]], a[si[z]], b[si[z]])
    return out


def blocked_by_barrier(
    vmap: VectorMap | None, p: F64, q: F64, kinds: Iterable[DividerKind],
    near_p: NDArray[np.bool_] | None = None, near_q: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """Whether the segment ``p -> q`` (``[M, 2]`` each, m) crosses a divider of ``kinds``. ``[M]`` bool.
    ``near_p``, ``near_q [M]``: :func:`near_separators` of ``p`` and ``q`` where already known (the
    criterion computes it once per agent); None: computed here."""
    m = p.shape[0]
    out = np.zeros(m, dtype=bool)
    kinds = frozenset(kinds)
    if vmap is None or m == 0 or not kinds or not vmap.dividers:
        return out
    tree, a, b = barrier_segments(vmap, kinds)
    if len(a) == 0:
        return out
    qi, si = tree.query(shapely.linestrings(np.stack([p, q], axis=1)))  # by envelope: the pairs' boxes
    if qi.size == 0:
        return out
    near_p = near_separators(vmap, p, kinds) if near_p is None else near_p
    near_q = near_separators(vmap, q, kinds) if near_q is None else near_q
    hit = _crossing(p, q, a, b, qi, si, near_p[qi] | near_q[qi])
    out[qi[hit]] = True
    out &= (p != q).any(axis=1)
    return out


def blocking_dividers(
    vmap: VectorMap | None, p: F64, q: F64, kinds: Iterable[DividerKind]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(query index [K], divider index into vmap.dividers [K])`` for every crossing (unique pairs)."""
    kinds = frozenset(kinds)
    if vmap is None or p.shape[0] == 0 or not kinds or not vmap.dividers:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    index = vmap.index
    qi, si = index.divider_candidates(p, q, kinds)
    a, b, _, owner = index.divider_segments
    hit = segments_intersect(p[qi], q[qi], a[si], b[si])
    pairs = np.unique(np.stack([qi[hit], owner[si[hit]]], axis=1), axis=0)
    return pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)


class BarrierCriterion(Criterion):
    """Gates the distance term: False where :func:`blocked_by_barrier` (tested only for pairs with a
    distance term)."""

    name = "barrier"
    label = "B"
    reason = REASON_BARRIER
    reason_name = "barrier"
    switch = "use_barrier"
    needs_map = True

    def prepare(self, snap: Snapshot) -> NDArray[np.bool_] | None:
        """Per agent: whether it may touch a separator (:func:`near_separators`)."""
        return None if snap.vmap is None else near_separators(snap.vmap, snap.p, snap.config.barrier_kinds)

    def evaluate(self, state: NDArray[np.bool_] | None, snap: Snapshot, block: PairBlock) -> Verdict:
        g = np.ones(block.size, dtype=bool)
        sel = np.flatnonzero(block.a_dist > 0)
        i, j = block.i[sel], block.j[sel]
        g[sel] = ~blocked_by_barrier(snap.vmap, snap.p[i], snap.p[j], snap.config.barrier_kinds,
                                     None if state is None else state[i], None if state is None else state[j])
        return Verdict(dist_gate=g)
