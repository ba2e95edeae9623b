"""Barrier criterion: a physical separator between two agents removes their distance edge.

The segment between the two agents' current positions is tested against every divider segment of
the barrier kinds (default :data:`simmf.maps.BARRIER_KINDS_DEFAULT`: road divider / median, guard
rail, curb, double solid line) with the orientation test
(:func:`simmf.maps.geometry.segments_intersect`: ``A, B`` on opposite sides of ``CD`` and ``C, D``
on opposite sides of ``AB``; touching counts). Candidates come from the map's STRtree over divider
segments of the barrier kinds only (built once per map and kind set, cached weakly), queried with the
bounding boxes of all pairs at once (the envelopes of the pair segments, the cheapest geometries to
build), so only the separators near a pair are tested, never all pairs x all lines. The exact test
runs in two numpy passes over the (pair, segment) candidates: the four orientations, then the
touching cases only for the few candidates with a zero orientation (the same formulas as
:func:`~simmf.maps.geometry.segments_intersect`, so the answers are identical). The gate removes the
distance term (see :mod:`simmf.cliques.combine`); a lane relation, being a path in the
lane graph, is not cut by it.

Without a map, or with no separator of the chosen kinds, no pair is blocked; nor is a pair of
coincident agents (a zero-length segment lying on a separator would otherwise "touch" it).
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable
from typing import Any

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


def _crossing(p: F64, q: F64, a: F64, b: F64) -> NDArray[np.bool_]:
    """:func:`~simmf.maps.geometry.segments_intersect` of ``p -> q`` and ``a -> b`` (``[K, 2]``): the
    proper-crossing test for all, the touching tests only where an orientation is exactly zero (elsewhere
    they are False), so the answer is the same, at a fraction of the work. The orientations are
    :func:`~simmf.maps.geometry.orientation` written out on the coordinate columns (same operations)."""
    px, py, qx, qy = p[:, 0], p[:, 1], q[:, 0], q[:, 1]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    dx, dy, ex, ey = qx - px, qy - py, bx - ax, by - ay
    o1 = np.sign(dx * (ay - py) - dy * (ax - px))
    o2 = np.sign(dx * (by - py) - dy * (bx - px))
    o3 = np.sign(ex * (py - ay) - ey * (px - ax))
    o4 = np.sign(ex * (qy - ay) - ey * (qx - ax))
    o12, o34 = o1 * o2, o3 * o4
    out = (o12 < 0) & (o34 < 0)
    z = np.flatnonzero(o12 * o34 == 0)
    if z.size:
        out[z] = segments_intersect(p[z], q[z], a[z], b[z])
    return out


def blocked_by_barrier(
    vmap: VectorMap | None, p: F64, q: F64, kinds: Iterable[DividerKind]
) -> NDArray[np.bool_]:
    """Whether the segment ``p -> q`` (``[M, 2]`` each, m) crosses a divider of ``kinds``. ``[M]`` bool."""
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
    hit = _crossing(p[qi], q[qi], a[si], b[si])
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

    def evaluate(self, state: Any, snap: Snapshot, block: PairBlock) -> Verdict:
        g = np.ones(block.size, dtype=bool)
        sel = np.flatnonzero(block.a_dist > 0)
        g[sel] = ~blocked_by_barrier(snap.vmap, snap.p[block.i[sel]], snap.p[block.j[sel]],
                                     snap.config.barrier_kinds)
        return Verdict(dist_gate=g)
