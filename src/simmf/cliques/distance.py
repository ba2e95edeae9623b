"""Distance criterion (ScePT): closest future distance under constant-control propagation.

Every agent is propagated with its type's dynamics under zero control: vehicles and cyclists as a
unicycle (constant speed and heading), pedestrians as a double integrator (constant velocity).
Both are straight lines, ``p_i(k) = p_i + k dt u_i``, with the propagation velocity

* vehicle / cyclist: ``u = s (cos theta, sin theta)``, signed speed ``s = ||v|| sign(v . heading)``
  (a reversing vehicle keeps going backwards);
* pedestrian: ``u = v``.

The closest future distance of a pair is ``d_ij = min_k ||p_i(k) - p_j(k)||`` over steps
``k = k0 .. K`` (``K = horizon_steps``; ``k0 = 1`` as in ScePT, or 0 with
``include_current_step``). Since ``||r0 + k dt w||^2`` is a convex quadratic in ``k``, its minimum
over the integers is at the floor or the ceiling of the continuous minimiser, clipped to
``[k0, K]``: exact, with no loop over time steps.

Candidate pairs (:func:`candidate_pair_chunks`) come in one of two ways:

* *bounded* (``CliqueConfig.max_neighbours = m``, the default): at every propagated step ``k = k0 .. K``
  each agent takes the ``m`` agents nearest to it at that step (Euclidean distance between the
  positions ``p(k)``, ties to the lower index); a pair is a candidate when, at some step, one of the two
  is among the other's ``m`` nearest (:func:`neighbour_pairs`). A clique holds a handful of agents, and
  its members are the agents that come closest, so the few nearest at each step are the ones that
  matter; the candidates are at most ``2 m (K - k0 + 1)`` per agent whatever the density, so the
  pairs grow as ``O(N m)``. Found with one ``cKDTree`` over all steps (k nearest within a bound beyond which
  no pair can have a term), exact: ties at the ``m``-th neighbour are resolved by index, on recomputed
  distances, as the reference does;
* *all pairs within reach* (``max_neighbours = None``): an STRtree over each agent's swept box (its
  positions over the horizon) expanded by half of the largest radius the agent's type can take part
  in, so no pair with ``d_ij < radius`` is missed and far-apart pairs are never formed. At a fixed
  map area the number of such pairs grows as ``N^2``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simmf.scene.types import AgentType

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def propagation_velocity(heading: F64, vel: F64, types: NDArray[np.integer]) -> F64:
    """Constant-control velocity ``[N, 2]`` (m/s) from headings ``[N]`` (rad), velocities ``[N, 2]``
    (m/s) and AgentType codes ``[N]`` (see module docstring)."""
    h = np.asarray(heading, dtype=np.float64)
    v = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    ch, sh = np.cos(h), np.sin(h)
    speed = np.hypot(v[:, 0], v[:, 1])
    sign = np.where(v[:, 0] * ch + v[:, 1] * sh < 0, -1.0, 1.0)
    uni = np.stack([sign * speed * ch, sign * speed * sh], axis=1)
    ped = np.asarray(types) == int(AgentType.PEDESTRIAN)
    return np.where(ped[:, None], v, uni)


def closest_future_distance(r0: F64, w: F64, dt: float, k0: int, k1: int) -> tuple[F64, F64]:
    """Exact ``min_{k in [k0, k1]} ||r0 + k dt w||`` for relative positions ``r0 [M, 2]`` (m) and
    relative velocities ``w [M, 2]`` (m/s). Returns ``(distance [M] (m), argmin step [M])``."""
    ww = np.einsum("ij,ij->i", w, w)
    rw = np.einsum("ij,ij->i", r0, w)
    moving = ww > 0
    kstar = np.where(moving, -rw / (dt * np.where(moving, ww, 1.0)), float(k0))
    kstar = np.clip(kstar, k0, k1)
    ka = np.floor(kstar)
    kb = np.ceil(kstar)
    da = np.linalg.norm(r0 + (ka * dt)[:, None] * w, axis=1)
    db = np.linalg.norm(r0 + (kb * dt)[:, None] * w, axis=1)
    use_b = db < da
    return np.where(use_b, db, da), np.where(use_b, kb, ka)


def swept_boxes(xy: F64, u: F64, dt: float, k0: int, k1: int, expand: F64) -> NDArray[np.object_]:
    """Shapely boxes ``[N]`` around each agent's positions over steps ``k0..k1``, grown by ``expand
    [N]`` (m) on every side."""
    a = xy + (k0 * dt) * u
    b = xy + (k1 * dt) * u
    lo = np.minimum(a, b) - expand[:, None]
    hi = np.maximum(a, b) + expand[:, None]
    return np.asarray(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))


def _nearest(q: F64, n: int, m: int, bound_m: float) -> tuple[I64, I64]:
    """Each point's ``m`` nearest other points of its own group, for ``q [S * n, 2]`` (m) holding ``S``
    groups (steps) of ``n`` points: ``(i [K], j [K])`` (indices within the group) with ``j`` among the
    ``m`` nearest to ``i`` by squared distance ``dx*dx + dy*dy``, ties to the lower index. Points beyond
    ``bound_m`` may be left out (they are never needed: see :func:`neighbour_pairs`).

    One ``cKDTree`` over all groups, each group shifted along x by more than ``bound_m`` past the previous
    one, so that a query bounded by ``bound_m`` never reaches another group, gives the ``m + 2`` nearest
    (self included) of every point in one call. Where self comes first and the ``(m + 1)``-th other point
    is clearly farther than the ``m``-th (relative gap 1e-9, plus the rounding of the shifted coordinates)
    the tree's ``m`` nearest are the exact set; the other rows (ties, coincident points) are redone by brute
    force over their group with the exact order."""
    total = q.shape[0]
    kq = min(m + 2, n)
    groups = total // n
    span = float(q[:, 0].max() - q[:, 0].min()) if total else 0.0
    shift = np.repeat(np.arange(groups, dtype=np.float64) * (span + 2.0 * bound_m + 1.0), n)
    shifted = np.column_stack([q[:, 0] + shift, q[:, 1]])
    d_all, nb_all = cKDTree(shifted).query(shifted, k=kq, distance_upper_bound=bound_m)
    dist = d_all.reshape(total, kq)
    nb = nb_all.reshape(total, kq)
    group0 = (np.arange(total) // n * n)[:, None]
    nb = np.where(nb < total, nb - group0, n)  # index within the group; n: no neighbour within the bound
    slack = 8.0 * np.finfo(np.float64).eps * float(np.abs(shifted).max() + 1.0)  # rounding of the shift
    own = np.arange(total) % n
    j = nb[:, 1:m + 1]
    sure = (nb[:, 0] == own) & (dist[:, 1] > 0)
    if kq == m + 2:  # else (n <= m + 1) the tree returned every point
        sure &= ~np.isfinite(dist[:, m]) | (dist[:, m + 1] > dist[:, m] * (1.0 + 1e-9) + slack)
    j = np.where(j < n, j, n)
    for r in np.flatnonzero(~sure).tolist():
        g0 = r - r % n
        ax, ay = q[r, 0] - q[g0:g0 + n, 0], q[r, 1] - q[g0:g0 + n, 1]
        e2 = ax * ax + ay * ay
        e2[r - g0] = np.inf
        best = np.lexsort((np.arange(n), e2))[:m]
        j[r, : best.size] = best
        j[r, best.size:] = n
    i = np.broadcast_to(own[:, None], j.shape)
    keep = j < n
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


def neighbour_pairs(xy: F64, u: F64, radius_per_agent: F64, dt: float, k0: int, k1: int,
                    max_neighbours: int) -> tuple[I64, I64]:
    """Bounded candidates (module docstring): sorted unique pairs ``(i [M], j [M])``, ``i < j``, such
    that at some step ``k0 <= k <= k1`` one agent is among the other's ``max_neighbours`` nearest
    (positions ``xy + k dt u``, ``[N, 2]`` m and m/s). ``radius_per_agent [N]`` (m) only bounds the search:
    a pair farther apart at a step than the largest radius plus ``(k1 - k0) dt`` times twice the top speed
    cannot come within the radius, so it is never needed."""
    n = xy.shape[0]
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    m = min(int(max_neighbours), n - 1)
    if m == n - 1:  # every agent keeps every other one: all pairs, no search
        i, j = np.triu_indices(n, 1)
        return i.astype(np.int64), j.astype(np.int64)
    top = float(np.hypot(u[:, 0], u[:, 1]).max())
    bound = float(radius_per_agent.max()) + 2.0 * (k1 - k0) * dt * top + 1.0
    steps = np.arange(k0, k1 + 1)
    q = (xy[None, :, :] + (steps * dt)[:, None, None] * u[None, :, :]).reshape(-1, 2)
    i, j = _nearest(q, n, m, bound)
    key = np.unique(np.minimum(i, j) * n + np.maximum(i, j))
    return key // n, key % n


def candidate_pair_chunks(
    xy: F64, u: F64, radius_per_agent: F64, dt: float, k0: int, k1: int, chunk_agents: int,
    max_neighbours: int | None = None,
) -> Iterator[tuple[I64, I64]]:
    """Yield blocks of candidate pairs ``(i [M], j [M])`` with ``i < j`` (indices into ``xy``), sorted.

    ``max_neighbours`` None: a pair is a candidate when the agents' swept boxes, each grown by half its
    radius ``radius_per_agent [N]`` (m), overlap: a necessary condition for ``d_ij < r_ij`` whenever
    ``r_ij <= (r_i + r_j) / 2``. The tree is queried ``chunk_agents`` agents at a time, so each block
    holds at most ``chunk_agents`` agents' neighbourhoods. ``max_neighbours = m``: the bounded candidates
    of :func:`neighbour_pairs`, in blocks of ``chunk_agents`` first agents.
    """
    n = xy.shape[0]
    if n < 2:
        return
    if max_neighbours is not None:
        i, j = neighbour_pairs(xy, u, radius_per_agent, dt, k0, k1, max_neighbours)
        cuts = np.searchsorted(i, np.arange(0, n, chunk_agents)[1:])
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, i.size], strict=True):
            if b > a:
                yield i[a:b], j[a:b]
        return
    boxes = swept_boxes(xy, u, dt, k0, k1, 0.5 * radius_per_agent + 1e-6)
    tree = shapely.STRtree(boxes)
    for c0 in range(0, n, chunk_agents):
        qi, tj = tree.query(boxes[c0:c0 + chunk_agents])
        i = qi.astype(np.int64) + c0
        j = tj.astype(np.int64)
        keep = i < j
        i, j = i[keep], j[keep]
        order = np.lexsort((j, i))
        yield i[order], j[order]


def distance_term(d: F64, radius: F64, alpha_cap: float) -> F64:
    """ScePT weight ``radius / d`` where ``d < radius`` (else 0), capped at ``alpha_cap`` (so that
    ``d = 0`` gives ``alpha_cap``). ``d``, ``radius``: ``[M]`` metres."""
    safe = np.maximum(np.maximum(d, radius / alpha_cap), 1e-12)
    return np.where(d < radius, np.minimum(radius / safe, alpha_cap), 0.0)
