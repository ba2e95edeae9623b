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

Candidate pairs come from an STRtree over each agent's swept box (its positions over the horizon)
expanded by half of the largest radius the agent's type can take part in, so no pair with
``d_ij < radius`` is missed and far-apart pairs are never formed.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import shapely
from numpy.typing import NDArray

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


def candidate_pair_chunks(
    xy: F64, u: F64, radius_per_agent: F64, dt: float, k0: int, k1: int, chunk_agents: int
) -> Iterator[tuple[I64, I64]]:
    """Yield blocks of candidate pairs ``(i [M], j [M])`` with ``i < j`` (indices into ``xy``).

    A pair is a candidate when the agents' swept boxes, each grown by half its radius
    ``radius_per_agent [N]`` (m), overlap: a necessary condition for ``d_ij < r_ij`` whenever
    ``r_ij <= (r_i + r_j) / 2``. The tree is queried ``chunk_agents`` agents at a time, so each block
    holds at most ``chunk_agents`` agents' neighbourhoods.
    """
    n = xy.shape[0]
    if n < 2:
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
