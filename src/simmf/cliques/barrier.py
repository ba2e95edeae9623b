"""Barrier criterion: a physical separator between two agents removes their distance edge.

The segment between the two agents' current positions is tested against every divider segment of
the barrier kinds (default :data:`simmf.maps.BARRIER_KINDS_DEFAULT`: road divider / median, guard
rail, curb, double solid line) with the orientation test
(:func:`simmf.maps.geometry.segments_intersect`: ``A, B`` on opposite sides of ``CD`` and ``C, D``
on opposite sides of ``AB``; touching counts). Candidates come from the map's STRtree over divider
segments (:meth:`simmf.maps.MapIndex.divider_candidates`), so only the separators near a pair are
tested, never all pairs x all lines. The gate removes the distance term (see
:mod:`simmf.cliques.combine`); a lane relation, being a path in the lane graph, is not cut by it.

Without a map, or with no separator of the chosen kinds, no pair is blocked; nor is a pair of
coincident agents (a zero-length segment lying on a separator would otherwise "touch" it).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from simmf.maps.elements import DividerKind
from simmf.maps.geometry import segments_intersect
from simmf.maps.vector_map import VectorMap

F64 = NDArray[np.float64]


def blocked_by_barrier(
    vmap: VectorMap | None, p: F64, q: F64, kinds: Iterable[DividerKind]
) -> NDArray[np.bool_]:
    """Whether the segment ``p -> q`` (``[M, 2]`` each, m) crosses a divider of ``kinds``. ``[M]`` bool."""
    m = p.shape[0]
    out = np.zeros(m, dtype=bool)
    kinds = frozenset(kinds)
    if vmap is None or m == 0 or not kinds or not vmap.dividers:
        return out
    index = vmap.index
    qi, si = index.divider_candidates(p, q, kinds)
    if qi.size == 0:
        return out
    a, b, _, _ = index.divider_segments
    hit = segments_intersect(p[qi], q[qi], a[si], b[si])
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
