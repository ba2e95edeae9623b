"""Collision rate between predicted agents of the same scene in the same mode (scene consistency).

Shapes (``method="shapes"``, default): vehicles and cyclists are oriented boxes (``sizes [A, 2]`` =
length, width in metres, optionally enlarged by ``vehicle_margin``) with the predicted heading;
pedestrians are discs of radius ``max(length, width) / 2``. Two agents collide at a step when their
shapes' interiors overlap (touching does not count): box-box by the separating-axis theorem (4 axes),
box-disc by the distance from the disc centre to the box, disc-disc by centre distance.
``method="centre"`` reproduces Argoverse 2's ``compute_world_collisions``: centres closer than
``centre_threshold`` (default 1.0 m).

Mode ``k`` of every agent in one scene (``scene_ids``) is treated as one joint world, and an agent
*collides in mode k* when it overlaps any other agent of its scene in mode ``k`` at some step where
both are present (``mask``). Rates:

* per agent (``unit="agent"``): ``sum_k w[a, k] * collided[a, k]`` with ``w`` the agent's normalised
  ``prob`` row (uniform ``1/K`` without probabilities), averaged over present agents;
  ``reduce="most_likely"`` instead scores only the scene's most likely world (highest mean member
  probability; mode 0 without probabilities);
* per pair (``unit="pair"``): colliding ``(pair, mode)`` mass over the number of same-scene pairs.

Ground-truth boxes overlap now and then (annotation noise, people walking shoulder to shoulder), so a
forecaster that predicts the ground truth exactly scores above 0. ``exclude_pairs`` drops given pairs from
the count (their overlaps are not collisions, and in ``unit="pair"`` they leave the denominator);
:func:`ground_truth_overlap_pairs` gives the pairs that overlap in the ground truth (the evaluator reports
``collision_rate_excl_gt`` with those pairs excluded, and ``collision_rate_gt``, the ground truth's own rate).

Headings come from ``headings [A, K, T]`` or are derived from the path (:func:`path_headings`).
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from simmf.metrics.common import (
    F64,
    I64,
    B,
    _to_numpy,
    check_per_agent,
    check_positive,
    check_pred,
    check_prob,
    mean_finite,
)
from simmf.scene.types import AgentType

CollisionMethod = Literal["shapes", "centre"]
Reduce = Literal["mean", "most_likely"]
Unit = Literal["agent", "pair"]

#: Maximum number of pair-step-mode evaluations held in memory at once.
_CHUNK_ELEMS = 2_000_000


class CollisionFlags(NamedTuple):
    """Result of :func:`collision_flags`.

    ``agent [A, K]`` bool: the agent collides in that mode; ``pairs [P, 2]`` candidate same-scene pairs
    (``i < j``; pairs not listed cannot collide); ``pair [P, K]`` bool; ``num_pairs``: number of
    same-scene pairs of present agents; ``present [A]``: agents with at least one present step."""

    agent: B
    pairs: I64
    pair: B
    num_pairs: int
    present: B


# ---------------------------------------------------------------------------------------- geometry
def path_headings(
    pred: ArrayLike, init_heading: ArrayLike, init_xy: ArrayLike | None = None, min_step: float = 0.1
) -> F64:
    """Headings ``[A, K, T]`` (rad) along predicted paths ``[A, K, T, 2]``: the direction of the step
    ``p[t-1] -> p[t]`` (``p[-1] = init_xy`` when given), carried forward from the previous step (from
    ``init_heading [A]`` at the start) while the step is shorter than ``min_step`` metres."""
    p = check_pred(pred)
    a, k, t, _ = p.shape
    h0 = check_per_agent(init_heading, a, "init_heading")
    if init_xy is None:
        prev = np.concatenate([p[:, :, :1], p[:, :, :-1]], axis=2)
    else:
        xy = _to_numpy(init_xy).astype(np.float64)
        if xy.shape != (a, 2):
            raise ValueError(f"'init_xy' must have shape [A={a}, 2], got {list(xy.shape)}")
        prev = np.concatenate([np.broadcast_to(xy[:, None, None], (a, k, 1, 2)), p[:, :, :-1]], axis=2)
    d = p - prev
    ok = np.hypot(d[..., 0], d[..., 1]) >= min_step
    ang = np.arctan2(d[..., 1], d[..., 0])
    idx = np.where(ok, np.arange(t), -1)
    last = np.maximum.accumulate(idx, axis=-1)
    carried = np.take_along_axis(ang, np.maximum(last, 0), axis=-1)
    return np.where(last >= 0, carried, h0[:, None, None])


def _overlap_np(
    ca: F64, ha: F64, half_a: F64, disc_a: B, cb: F64, hb: F64, half_b: F64, disc_b: B
) -> B:
    """Interior overlap of shape a and shape b (broadcast over leading dims; half extents ``[..., 2]``)."""
    d = cb - ca
    # disc-disc
    ra, rb = half_a.max(axis=-1), half_b.max(axis=-1)
    dd = (d**2).sum(axis=-1) < (ra + rb) ** 2
    # box-box (SAT)
    ua = np.stack([np.cos(ha), np.sin(ha)], axis=-1)
    va = np.stack([-ua[..., 1], ua[..., 0]], axis=-1)
    ub = np.stack([np.cos(hb), np.sin(hb)], axis=-1)
    vb = np.stack([-ub[..., 1], ub[..., 0]], axis=-1)
    sep = np.zeros(np.broadcast_shapes(d.shape[:-1], ha.shape, hb.shape), dtype=bool)
    for n in (ua, va, ub, vb):
        pa = half_a[..., 0] * np.abs((ua * n).sum(-1)) + half_a[..., 1] * np.abs((va * n).sum(-1))
        pb = half_b[..., 0] * np.abs((ub * n).sum(-1)) + half_b[..., 1] * np.abs((vb * n).sum(-1))
        sep |= np.abs((d * n).sum(-1)) >= pa + pb
    bb = ~sep

    # box-disc: box is the non-disc one
    def box_disc(cbox: F64, ubox: F64, vbox: F64, half: F64, cdisc: F64, r: F64) -> B:
        rel = cdisc - cbox
        lx, ly = (rel * ubox).sum(-1), (rel * vbox).sum(-1)
        qx = lx - np.clip(lx, -half[..., 0], half[..., 0])
        qy = ly - np.clip(ly, -half[..., 1], half[..., 1])
        return qx**2 + qy**2 < r**2

    bd = box_disc(ca, ua, va, half_a, cb, rb)  # a box, b disc
    db = box_disc(cb, ub, vb, half_b, ca, ra)  # b box, a disc
    return np.where(disc_a & disc_b, dd, np.where(disc_a, db, np.where(disc_b, bd, bb)))


def _check_sizes(sizes: ArrayLike, a: int) -> F64:
    s = _to_numpy(sizes).astype(np.float64, copy=False)
    if s.shape != (a, 2):
        raise ValueError(f"'sizes' must have shape [A={a}, 2] (length, width in m), got {list(s.shape)}")
    if not (np.isfinite(s).all() and (s > 0).all()):
        raise ValueError("'sizes' must be positive finite metres")
    return s


def _scene_ids(scene_ids: ArrayLike | None, a: int) -> I64:
    """Scene id per agent ``[A]`` (all zeros, one scene, when ``scene_ids`` is None)."""
    return np.zeros(a, np.int64) if scene_ids is None else check_per_agent(scene_ids, a, "scene_ids", np.int64)


def _same_scene_pairs(scene: I64, present: B) -> tuple[I64, int]:
    """All ``i < j`` pairs of present agents in the same scene ``[P, 2]`` and their number."""
    idx = np.flatnonzero(present)
    order = idx[np.argsort(scene[idx], kind="stable")]
    s_sorted = scene[order]
    out = []
    bounds = np.flatnonzero(np.diff(s_sorted)) + 1
    for members in np.split(order, bounds):
        if members.size > 1:
            i, j = np.triu_indices(members.size, 1)
            m = np.sort(members)
            out.append(np.stack([m[i], m[j]], axis=1))
    pairs = np.concatenate(out).astype(np.int64) if out else np.zeros((0, 2), dtype=np.int64)
    return pairs, int(pairs.shape[0])


def _check_pairs(pairs: ArrayLike, a: int) -> I64:
    q = _to_numpy(pairs)
    if q.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if q.ndim != 2 or q.shape[1] != 2 or not np.issubdtype(q.dtype, np.integer) or q.min() < 0 or q.max() >= a:
        raise ValueError(f"'exclude_pairs' must be integer [Q, 2] agent indices in [0, {a}), got "
                         f"{list(q.shape)} {q.dtype}")
    return q.astype(np.int64)


def _pair_codes(pairs: I64, a: int) -> I64:
    """One integer per unordered pair ``[P]``: ``min * A + max``."""
    return np.minimum(pairs[:, 0], pairs[:, 1]) * a + np.maximum(pairs[:, 0], pairs[:, 1])


def collision_flags(pred: ArrayLike, agent_types: ArrayLike, sizes: ArrayLike, scene_ids: ArrayLike | None = None,
        headings: ArrayLike | None = None, init_heading: ArrayLike | None = None, init_xy: ArrayLike | None = None,
        mask: ArrayLike | None = None, method: CollisionMethod = "shapes", centre_threshold: float = 1.0,
        vehicle_margin: tuple[float, float] = (0.0, 0.0), exclude_pairs: ArrayLike | None = None) -> CollisionFlags:
    """Which agents (and pairs) collide in each mode; see the module docstring.

    Args:
        pred: ``[A, K, T, 2]`` predicted positions (m), world frame.
        agent_types: ``[A]`` AgentType codes (PEDESTRIAN -> disc, others -> box).
        sizes: ``[A, 2]`` length, width (m).
        scene_ids: ``[A]`` ints; agents collide only with agents of the same scene (None: one scene).
        headings: ``[A, K, T]`` predicted headings (rad); else derived with :func:`path_headings` from
            ``init_heading [A]`` (and ``init_xy [A, 2]``, the current positions, if given).
        mask: ``[A, T]`` bool, steps at which an agent is present (None: all).
        method: ``"shapes"`` or ``"centre"`` (AV2, distance < ``centre_threshold`` m).
        vehicle_margin: metres added to (length, width) of boxes (ScePT's evaluation uses (1.0, 0.3)).
        exclude_pairs: ``[Q, 2]`` agent indices of pairs (either order) whose overlaps are not counted; they
            are also left out of ``pairs`` and ``num_pairs`` (e.g. :func:`ground_truth_overlap_pairs`).
    """
    p = check_pred(pred)
    a, k, t, _ = p.shape
    types = check_per_agent(agent_types, a, "agent_types", np.int64)
    scene = _scene_ids(scene_ids, a)
    if mask is None:
        m = np.ones((a, t), dtype=bool)
    else:
        m = _to_numpy(mask)
        if m.shape != (a, t) or m.dtype != np.bool_:
            raise ValueError(f"'mask' must be boolean [A={a}, T={t}], got {list(m.shape)} {m.dtype}")
    if method not in ("shapes", "centre"):
        raise ValueError(f"'method' must be 'shapes' or 'centre', got {method!r}")
    present = m.any(axis=1)
    pairs, num_pairs = _same_scene_pairs(scene, present)
    if exclude_pairs is not None:
        keep = ~np.isin(_pair_codes(pairs, a), _pair_codes(_check_pairs(exclude_pairs, a), a))
        pairs, num_pairs = pairs[keep], int(keep.sum())

    is_disc = types == int(AgentType.PEDESTRIAN)
    if method == "shapes":
        sz = _check_sizes(sizes, a).copy()
        sz[~is_disc] += np.asarray(vehicle_margin, dtype=np.float64)
        half = sz / 2.0
        if headings is not None:
            hd = _to_numpy(headings).astype(np.float64, copy=False)
            if hd.shape != (a, k, t) or not np.isfinite(hd).all():
                raise ValueError(f"'headings' must be finite [A={a}, K={k}, T={t}] radians, got {list(hd.shape)}")
        elif init_heading is not None:
            hd = path_headings(p, init_heading, init_xy)
        elif is_disc.all():
            hd = np.zeros((a, k, t))
        else:
            raise ValueError("box collisions need 'headings' [A, K, T] or 'init_heading' [A] (rad)")
        reach = np.hypot(half[:, 0], half[:, 1])  # bounding radius
    else:
        check_positive(centre_threshold, "centre_threshold", "metres")
        half = np.zeros((a, 2))
        hd = np.zeros((a, k, t))
        reach = np.full(a, centre_threshold / 2.0)

    # broad phase: axis-aligned bounds of every agent over its present steps and modes
    mm = m[:, None, :, None]
    lo = np.where(mm, p, np.inf).reshape(a, -1, 2).min(axis=1) - reach[:, None]
    hi = np.where(mm, p, -np.inf).reshape(a, -1, 2).max(axis=1) + reach[:, None]
    i, j = pairs[:, 0], pairs[:, 1]
    cand = ((lo[i] < hi[j]) & (lo[j] < hi[i])).all(axis=1)
    pairs = pairs[cand]
    pair_hit = np.zeros((pairs.shape[0], k), dtype=bool)
    step = max(1, _CHUNK_ELEMS // max(1, k * t))
    for s0 in range(0, pairs.shape[0], step):
        i, j = pairs[s0 : s0 + step, 0], pairs[s0 : s0 + step, 1]
        both = (m[i] & m[j])[:, None, :]  # [P, 1, T]
        if method == "centre":
            d = p[j] - p[i]
            hit = (d**2).sum(-1) < centre_threshold**2
        else:
            hit = _overlap_np(
                p[i], hd[i], half[i][:, None, None], is_disc[i][:, None, None],
                p[j], hd[j], half[j][:, None, None], is_disc[j][:, None, None],
            )
        pair_hit[s0 : s0 + step] = (hit & both).any(axis=2)
    agent = np.zeros((a, k), dtype=bool)
    np.logical_or.at(agent, pairs[:, 0], pair_hit)
    np.logical_or.at(agent, pairs[:, 1], pair_hit)
    return CollisionFlags(agent, pairs, pair_hit, num_pairs, present)


def _weights(prob: F64 | None, a: int, k: int) -> F64:
    if prob is None:
        return np.full((a, k), 1.0 / k)
    s = prob.sum(axis=1, keepdims=True)
    return np.where(s > 0, prob / np.where(s > 0, s, 1.0), 1.0 / k)


def _most_likely_world(prob: F64 | None, scene: I64, a: int, k: int) -> I64:
    """Per agent ``[A]``: index of its scene's most likely world (mean member probability)."""
    if prob is None:
        return np.zeros(a, dtype=np.int64)
    _, inv = np.unique(scene, return_inverse=True)
    inv = inv.reshape(a)
    s = np.zeros((int(inv.max()) + 1 if a else 0, k))
    np.add.at(s, inv, prob)
    return np.argmax(s, axis=1)[inv].astype(np.int64)


def collision_rate_per_agent(flags: CollisionFlags, prob: ArrayLike | None = None, scene_ids: ArrayLike | None = None,
        reduce: Reduce = "mean") -> F64:
    """Per-agent collision rate ``[A]`` in [0, 1] (NaN for absent agents) from :func:`collision_flags`."""
    a, k = flags.agent.shape
    pr = check_prob(prob, a, k)
    if reduce == "mean":
        val = (_weights(pr, a, k) * flags.agent).sum(axis=1)
    elif reduce == "most_likely":
        w = _most_likely_world(pr, _scene_ids(scene_ids, a), a, k)
        val = flags.agent[np.arange(a), w].astype(np.float64)
    else:
        raise ValueError(f"'reduce' must be 'mean' or 'most_likely', got {reduce!r}")
    return np.where(flags.present, val, np.nan)


def collision_rate(pred: ArrayLike, agent_types: ArrayLike, sizes: ArrayLike, scene_ids: ArrayLike | None = None,
        prob: ArrayLike | None = None, reduce: Reduce = "mean", unit: Unit = "agent", **kwargs: Any) -> float:
    """Collision rate in [0, 1] (see module docstring); ``kwargs`` go to :func:`collision_flags`."""
    fl = collision_flags(pred, agent_types, sizes, scene_ids, **kwargs)
    a, k = fl.agent.shape
    if unit == "agent":
        return mean_finite(collision_rate_per_agent(fl, prob, scene_ids, reduce))
    if unit != "pair":
        raise ValueError(f"'unit' must be 'agent' or 'pair', got {unit!r}")
    if fl.num_pairs == 0:
        return float("nan")
    pr = check_prob(prob, a, k)
    i, j = fl.pairs[:, 0], fl.pairs[:, 1]
    if reduce == "mean":
        w = _weights(pr, a, k)
        mass = (0.5 * (w[i] + w[j]) * fl.pair).sum()
    elif reduce == "most_likely":
        wl = _most_likely_world(pr, _scene_ids(scene_ids, a), a, k)
        mass = fl.pair[np.arange(fl.pairs.shape[0]), wl[i]].sum()
    else:
        raise ValueError(f"'reduce' must be 'mean' or 'most_likely', got {reduce!r}")
    return float(mass / fl.num_pairs)


def ground_truth_overlap_pairs(gt: ArrayLike, agent_types: ArrayLike, sizes: ArrayLike,
        scene_ids: ArrayLike | None = None, **kwargs: Any) -> I64:
    """The same-scene pairs ``[Q, 2]`` (``i < j``) whose ground-truth shapes ``gt [A, T, 2]`` (m) overlap at some
    step; ``kwargs`` go to :func:`collision_flags` (``init_heading`` and ``init_xy`` give box headings from
    the ground-truth path, ``mask`` the steps present)."""
    g = _to_numpy(gt)
    if g.ndim != 3 or g.shape[-1] != 2:
        raise ValueError(f"'gt' must have shape [A, T, 2] (metres), got {list(g.shape)}")
    if kwargs.get("headings") is not None:
        kwargs["headings"] = _to_numpy(kwargs["headings"])[:, None]
    fl = collision_flags(g[:, None], agent_types, sizes, scene_ids, **kwargs)
    return fl.pairs[fl.pair[:, 0]]

