"""The evaluator's metrics as a list of specs over one typed :class:`EvalArrays`.

``simmf evaluate``, the benchmarks and the validation step of training all score through this module, so
a number of one name is the same number everywhere (``val/min_ade_5`` is :data:`BEST_OF_N`'s ``min_ade``
at ``N = 5``). Definitions: ``docs/METRICS.md``; the protocol (which agents are scored, cliques as groups):
:mod:`simmf.evaluation.evaluator`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps.vector_map import VectorMap
from simmf.metrics.brier import brier_min_fde
from simmf.metrics.collision import Reduce, collision_rate, ground_truth_overlap_pairs
from simmf.metrics.common import F64, I64, B, mean_finite
from simmf.metrics.displacement import fde_at_horizons, min_ade, min_fde, scept_ade
from simmf.metrics.joint import joint_min_ade, joint_min_fde
from simmf.metrics.mac import mean_average_count
from simmf.metrics.miss_rate import miss_rate
from simmf.metrics.offroad import offroad_rate_per_agent
from simmf.scene.types import AgentType

#: The N of the best-of-N metrics always reported.
NUM_SAMPLES = (1, 2, 3, 5, 10)
#: Horizons (s) of the per-step FDE (kept where they are whole steps inside the predicted horizon).
FDE_HORIZONS_S = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)


@dataclasses.dataclass(frozen=True)
class EvalArrays:
    """One forecaster's predictions and the ground truth of ``A`` scored agents (concatenated over samples).

    ``pred [A, K, T, 2]`` world positions (m), ``headings [A, K, T]`` (rad), ``prob [A, K]`` (rows sum to 1;
    mode ``k`` of one clique is one joint world), ``gt [A, T, 2]`` (m); per agent: ``types`` (AgentType
    codes), ``sizes [A, 2]`` (length, width m), ``sample`` (collisions are counted between agents of one
    sample), ``clique`` (the clique label inside its sample: a group of the joint metrics and mAC is one
    ``(sample, clique)`` pair), ``heading0`` (rad), ``speed0`` (m/s), ``xy0 [A, 2]`` (m) at the current step,
    ``map_key`` (key into ``maps``, -1 without a map); ``dt`` (s) and ``horizon_steps`` of the protocol."""

    pred: F64
    headings: F64
    prob: F64
    gt: F64
    types: I64
    sizes: F64
    sample: I64
    clique: I64
    heading0: F64
    speed0: F64
    xy0: F64
    map_key: I64
    dt: float
    horizon_steps: int
    maps: dict[int, VectorMap] = dataclasses.field(default_factory=dict)

    @property
    def num_agents(self) -> int:
        return int(self.pred.shape[0])

    @property
    def num_modes(self) -> int:
        return int(self.pred.shape[1])

    @property
    def groups(self) -> I64:
        """Group id ``[A]`` of each agent: the index of its ``(sample, clique)`` pair, pairs sorted."""
        if self.num_agents == 0:
            return np.zeros(0, np.int64)
        pairs = np.stack([self.sample, self.clique], axis=1)
        return np.unique(pairs, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)

    def subset(self, keep: B) -> EvalArrays:
        """The agents where ``keep [A]`` is True (maps, dt and horizon kept)."""
        per_agent = {f.name: getattr(self, f.name)[keep] for f in dataclasses.fields(self)
                     if isinstance(getattr(self, f.name), np.ndarray)}
        return dataclasses.replace(self, **per_agent)

    @staticmethod
    def concatenate(parts: Sequence[EvalArrays]) -> EvalArrays:
        """Agents of all ``parts`` in order (same ``dt`` / ``horizon_steps``; their ``maps`` merged)."""
        if not parts:
            raise ValueError("EvalArrays.concatenate: no parts")
        first = parts[0]
        per_agent = {f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(first)
                     if isinstance(getattr(first, f.name), np.ndarray)}
        maps: dict[int, VectorMap] = {}
        for p in parts:
            maps.update(p.maps)
        return dataclasses.replace(first, maps=maps, **per_agent)


def scored_agents(hist_valid: B, fut_valid: B, full_history: bool = False) -> B:
    """The evaluation protocol's scored agents ``[A]`` from ``hist_valid [A, H]`` (ending at the current step)
    and ``fut_valid [A, T]``: ground truth at every future step, and valid at the current and the previous
    step (velocities defined from the past alone), or at all ``H`` history frames with ``full_history``."""
    h = hist_valid.shape[1] if full_history else 2
    if hist_valid.shape[1] < h:
        return np.zeros(hist_valid.shape[0], dtype=bool)
    return fut_valid.all(axis=1) & hist_valid[:, -h:].all(axis=1)


# ---------------------------------------------------------------------------------------- specs
BestOfN = Callable[[EvalArrays, int], float]


def _mac(e: EvalArrays, k: int) -> float:
    return float(mean_average_count(e.pred, e.gt, e.groups, e.heading0, e.speed0, e.dt, prob=e.prob, k=k))


#: ``(name, fn(arrays, k))``: reported as ``<name>_<N>`` with ``k = min(N, K)`` modes (ranked by ``prob``).
BEST_OF_N: tuple[tuple[str, BestOfN], ...] = (
    ("min_ade", lambda e, k: mean_finite(min_ade(e.pred, e.gt, prob=e.prob, k=k))),
    ("min_fde", lambda e, k: mean_finite(min_fde(e.pred, e.gt, prob=e.prob, k=k))),
    ("brier_min_fde", lambda e, k: mean_finite(brier_min_fde(e.pred, e.gt, e.prob, k=k))),  # AV2's headline metric
    ("scept_ade", lambda e, k: mean_finite(scept_ade(e.pred, e.gt, prob=e.prob, k=k))),
    ("mac", _mac),
    ("joint_min_ade", lambda e, k: mean_finite(joint_min_ade(e.pred, e.gt, e.groups, prob=e.prob, k=k).values)),
    ("joint_min_fde", lambda e, k: mean_finite(joint_min_fde(e.pred, e.gt, e.groups, prob=e.prob, k=k).values)),
    ("miss_rate_nuscenes", lambda e, k: mean_finite(miss_rate(e.pred, e.gt, prob=e.prob, k=k, mode="max_dist"))),
    ("miss_rate_av2", lambda e, k: mean_finite(miss_rate(e.pred, e.gt, prob=e.prob, k=k, mode="fde"))),
)


def best_of_n(name: str, e: EvalArrays, n: int) -> float:
    """The :data:`BEST_OF_N` metric ``name`` at ``N = n`` (``k = min(n, K)``), e.g. ``best_of_n("min_ade", e, 5)``
    is the evaluator's ``min_ade_5``."""
    fns = dict(BEST_OF_N)
    if name not in fns:
        raise KeyError(f"unknown best-of-N metric {name!r}; known {sorted(fns)}")
    return fns[name](e, min(n, e.num_modes))


def _fde_at_horizons(e: EvalArrays) -> dict[str, float]:
    dt = e.dt
    hz = [h for h in FDE_HORIZONS_S if abs(h / dt - round(h / dt)) < 1e-6 and round(h / dt) <= e.horizon_steps]
    out: dict[str, float] = {}
    if not hz:
        return out
    for label, k in (("fde3", min(3, e.num_modes)), ("fde1", 1)):
        fde = fde_at_horizons(e.pred, e.gt, dt=dt, horizons_s=hz, prob=e.prob, k=k)
        out.update({f"{label}@{h:g}s": mean_finite(fde[:, j]) for j, h in enumerate(hz)})
    return out


def _collisions(e: EvalArrays) -> dict[str, float]:
    """``collision_rate`` (most likely world), ``collision_rate_weighted`` (probability-weighted), the ground
    truth's own rate ``collision_rate_gt`` (the floor of the first) and ``collision_rate_excl_gt`` (most likely
    world, pairs that overlap in the ground truth not counted)."""
    reductions: tuple[tuple[str, Reduce], ...] = (("", "most_likely"), ("_weighted", "mean"))
    out = {f"collision_rate{suffix}": collision_rate(e.pred, e.types, e.sizes, e.sample, prob=e.prob, reduce=reduce,
                                                     headings=e.headings)
           for suffix, reduce in reductions}
    gt_pairs = ground_truth_overlap_pairs(e.gt, e.types, e.sizes, e.sample, init_heading=e.heading0, init_xy=e.xy0)
    in_gt_overlap = np.zeros(e.num_agents)
    in_gt_overlap[gt_pairs.reshape(-1)] = 1.0
    out["collision_rate_gt"] = mean_finite(in_gt_overlap)
    out["collision_rate_excl_gt"] = collision_rate(e.pred, e.types, e.sizes, e.sample, prob=e.prob,
                                                   reduce="most_likely", headings=e.headings, exclude_pairs=gt_pairs)
    return out


def _offroad(e: EvalArrays) -> dict[str, float]:
    off = np.full(e.num_agents, np.nan)
    for code, vmap in e.maps.items():
        m = e.map_key == code
        if m.any():
            off[m] = offroad_rate_per_agent(e.pred[m], vmap, e.types[m], e.prob[m], 1, e.xy0[m])
    return {"offroad_rate": mean_finite(off)}


#: Whole-set metrics, each giving one or more named numbers.
WHOLE_SET: tuple[tuple[str, Callable[[EvalArrays], dict[str, float]]], ...] = (
    ("fde_at_horizons", _fde_at_horizons),
    ("collisions", _collisions),
    ("offroad", _offroad),
)

#: Per agent type: ``(name, fn(arrays of that type, K))``.
BY_TYPE: tuple[tuple[str, BestOfN], ...] = (
    ("min_ade_1", lambda e, kmax: mean_finite(min_ade(e.pred, e.gt, prob=e.prob, k=1))),
    ("min_fde_1", lambda e, kmax: mean_finite(min_fde(e.pred, e.gt, prob=e.prob, k=1))),
    ("min_ade_5", lambda e, kmax: mean_finite(min_ade(e.pred, e.gt, prob=e.prob, k=min(5, kmax)))),
    ("min_fde_5", lambda e, kmax: mean_finite(min_fde(e.pred, e.gt, prob=e.prob, k=min(5, kmax)))),
    ("scept_ade_3", lambda e, kmax: mean_finite(scept_ade(e.pred, e.gt, prob=e.prob, k=min(3, kmax)))),
)


def score(e: EvalArrays, num_samples: Sequence[int] = NUM_SAMPLES) -> dict[str, Any]:
    """Every metric of :data:`BEST_OF_N` (at each N of ``num_samples`` and :data:`NUM_SAMPLES`),
    :data:`WHOLE_SET` and, per agent type present, :data:`BY_TYPE` (under ``by_type``)."""
    kmax = e.num_modes
    out: dict[str, Any] = {"num_modes": kmax}
    for n in sorted(set(num_samples) | set(NUM_SAMPLES)):
        for name, fn in BEST_OF_N:
            out[f"{name}_{n}"] = fn(e, min(n, kmax))
    for _, whole in WHOLE_SET:
        out.update(whole(e))
    by_type: dict[str, dict[str, float]] = {}
    for at in AgentType:
        m = e.types == at
        if not m.any():
            continue
        sub = e.subset(m)
        by_type[at.name.lower()] = {"agents": int(m.sum())} | {name: fn(sub, kmax) for name, fn in BY_TYPE}
    out["by_type"] = by_type
    return out


def agents_by_type(types: NDArray[np.int64]) -> dict[str, int]:
    """Number of agents per (lower-case) type name, for the types present."""
    return {t.name.lower(): int((types == t).sum()) for t in AgentType if (types == t).any()}
