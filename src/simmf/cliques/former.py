"""Public API: :class:`CliqueFormer`, :func:`form_cliques`, :func:`form_cliques_over_time`,
:func:`form_cliques_from_states` and the :class:`CliqueResult` with its explanations.

Pipeline for one snapshot (all steps vectorised over pairs, in blocks of ``chunk_agents`` agents):
candidate pairs (each agent's ``max_neighbours`` nearest at every propagated step, or every pair
within reach: :func:`~simmf.cliques.distance.candidate_pair_chunks`) -> closest future distance ->
every active criterion of :data:`simmf.cliques.registry.CRITERIA` (lane relation, direction, barrier;
each one :class:`~simmf.cliques.criterion.Criterion` object, timed once here under its name) -> alpha
(:func:`simmf.cliques.combine.combine_verdicts`) -> bounded partition (:mod:`simmf.cliques.partition`).

Without a map (ETH/UCY) the barrier and lane criteria are skipped: their gates are 1 and there is
no lane term; :attr:`CliqueResult.skipped` names them. A map without dividers (or lanes) simply
blocks (or relates) nothing.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from simmf.cliques import registry
from simmf.cliques.combine import combine_verdicts, reason_names
from simmf.cliques.config import CliqueConfig
from simmf.cliques.criterion import Criterion, PairBlock, Snapshot, Verdict
from simmf.cliques.distance import (
    candidate_pair_chunks,
    closest_future_distance,
    distance_term,
    propagation_velocity,
)
from simmf.cliques.partition import partition_edges
from simmf.cliques.registry import criterion_stages
from simmf.maps.vector_map import VectorMap
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: The clock of :attr:`CliqueResult.timings` (seconds; wall time). A benchmark on a loaded machine may set
#: it to ``time.process_time`` to time the stages in CPU time (one thread: the work done, not the waits).
clock: Callable[[], float] = time.perf_counter

STAGES: tuple[str, ...] = ("prepare", "candidates", "distance", *criterion_stages(), "combine", "partition")


@dataclasses.dataclass(frozen=True, eq=False)
class CliqueResult:
    """Cliques of one snapshot of ``N`` agents, with the graph they came from.

    ``clique_ids [N]`` int64 (-1: agent not valid); ``edges [E, 2]`` (``i < j``, sorted) with
    ``weights [E]`` (alpha) and ``edge_distance [E]`` (closest future distance, m); ``pruned_pairs
    [P, 2]`` pairs that had a positive distance or lane term but lost their edge, with
    ``pruned_reasons [P]`` (bit mask, :data:`simmf.cliques.combine.REASON_NAMES`) and
    ``pruned_distance [P]`` (m). ``valid [N]``, ``xy [N, 2]`` (m), ``types [N]`` and ``agent_lane
    [N]`` (lane index, -1 none / not computed) describe the snapshot; ``t`` is the scene timestep
    (None for a bare snapshot); ``skipped`` names criteria switched on but skipped (no map);
    ``timings`` holds seconds per stage (see :data:`STAGES`).
    """

    clique_ids: I64
    edges: I64
    weights: F64
    edge_distance: F64
    pruned_pairs: I64
    pruned_reasons: NDArray[np.uint8]
    pruned_distance: F64
    valid: NDArray[np.bool_]
    xy: F64
    types: NDArray[np.int8]
    agent_lane: I64
    config: CliqueConfig
    t: int | None = None
    skipped: tuple[str, ...] = ()
    timings: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def num_agents(self) -> int:
        return int(self.clique_ids.shape[0])

    @property
    def num_cliques(self) -> int:
        return int(self.clique_ids.max()) + 1 if self.clique_ids.size and self.clique_ids.max() >= 0 else 0

    def cliques(self) -> list[I64]:
        """Members (sorted agent indices) of each clique, by clique id."""
        ids = self.clique_ids
        act = np.flatnonzero(ids >= 0)
        order = act[np.argsort(ids[act], kind="stable")]
        splits = np.flatnonzero(np.diff(ids[order])) + 1
        return [np.sort(g) for g in np.split(order, splits)] if order.size else []

    def clique_sizes(self) -> I64:
        """``[num_cliques]`` number of members per clique."""
        ids = self.clique_ids[self.clique_ids >= 0]
        return np.bincount(ids, minlength=self.num_cliques).astype(np.int64)

    def adjacency(self) -> sp.csr_matrix:
        """Symmetric ``[N, N]`` CSR of edge weights."""
        n = self.num_agents
        i, j = self.edges[:, 0], self.edges[:, 1]
        return sp.csr_matrix(
            (np.concatenate([self.weights, self.weights]), (np.concatenate([i, j]), np.concatenate([j, i]))),
            shape=(n, n),
        )

    @staticmethod
    def _find(pairs: I64, i: int, j: int) -> int:
        if pairs.shape[0] == 0:
            return -1
        n = int(max(pairs.max(), i, j)) + 1
        keys = pairs[:, 0] * n + pairs[:, 1]
        k = i * n + j
        pos = int(np.searchsorted(keys, k))
        return pos if pos < keys.size and keys[pos] == k else -1

    def pair_status(self, i: int, j: int) -> tuple[str, float, tuple[str, ...]]:
        """``("edge", alpha, ())``, ``("pruned", distance_m, reasons)`` or ``("none", nan, ())``."""
        a, b = (int(i), int(j)) if i < j else (int(j), int(i))
        if a == b:
            raise ValueError(f"pair_status needs two different agents, got {i} twice")
        k = self._find(self.edges, a, b)
        if k >= 0:
            return "edge", float(self.weights[k]), ()
        k = self._find(self.pruned_pairs, a, b)
        if k >= 0:
            return "pruned", float(self.pruned_distance[k]), reason_names(int(self.pruned_reasons[k]))
        return "none", float("nan"), ()

    def pruned_reason_names(self) -> list[tuple[str, ...]]:
        """Reason names for every row of :attr:`pruned_pairs`."""
        return [reason_names(int(r)) for r in self.pruned_reasons]

    def explain(self, i: int, j: int) -> str:
        """Why agents ``i`` and ``j`` are (not) in the same clique, in one sentence."""
        for a in (i, j):
            if not 0 <= a < self.num_agents:
                raise IndexError(f"agent index {a} outside [0, {self.num_agents})")
            if not self.valid[a]:
                return f"agent {a} is not valid at this timestep (clique -1)"
        same = self.clique_ids[i] == self.clique_ids[j]
        where = "same clique" if same else "different cliques"
        status, value, reasons = self.pair_status(i, j)
        if status == "edge":
            k = self._find(self.edges, min(i, j), max(i, j))
            return (f"edge alpha={value:.3g} (closest future distance {self.edge_distance[k]:.2f} m); "
                    f"{where}" + ("" if same else " (community split)"))
        if status == "pruned":
            return f"no edge: pruned by {', '.join(reasons)} (closest future distance {value:.2f} m); {where}"
        why = "beyond the distance radius and no lane relation"
        if self.config.max_neighbours is not None:
            why += f", or never among each other's {self.config.max_neighbours} nearest at a propagated step"
        return f"no edge: {why}; {where}"


def _as_array(name: str, value: ArrayLike, shape: tuple[int, ...], dtype: Any) -> NDArray[Any]:
    a = np.asarray(value)
    if a.shape != shape:
        raise ValueError(f"form_cliques_from_states: '{name}' must have shape {list(shape)}, got {list(a.shape)}")
    try:
        return a.astype(dtype, copy=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"form_cliques_from_states: '{name}' cannot be converted to {np.dtype(dtype)}: {e}") from e


def _validate_snapshot(
    xy: ArrayLike, heading: ArrayLike, vel: ArrayLike, types: ArrayLike, vmap: VectorMap | None, dt: float,
    valid: ArrayLike | None,
) -> tuple[F64, F64, F64, NDArray[np.int8], NDArray[np.bool_], float]:
    """Check and convert the snapshot arrays; raise naming the field and what was expected."""
    xy_a = np.asarray(xy)
    if xy_a.ndim != 2 or xy_a.shape[1] != 2:
        raise ValueError(f"form_cliques_from_states: 'xy' must have shape [N, 2], got {list(xy_a.shape)}")
    n = xy_a.shape[0]
    xy_a = _as_array("xy", xy_a, (n, 2), np.float64)
    hd = _as_array("heading", heading, (n,), np.float64)
    vl = _as_array("vel", vel, (n, 2), np.float64)
    ty_raw = np.asarray(types)
    if ty_raw.shape != (n,):
        raise ValueError(f"form_cliques_from_states: 'types' must have shape [{n}], got {list(ty_raw.shape)}")
    if ty_raw.size and not np.issubdtype(ty_raw.dtype, np.integer):
        raise ValueError(f"form_cliques_from_states: 'types' must be integer AgentType codes, got {ty_raw.dtype}")
    known = [int(a) for a in AgentType]
    if ty_raw.size and not np.isin(ty_raw, known).all():
        bad = sorted({int(v) for v in ty_raw[~np.isin(ty_raw, known)]})
        raise ValueError(f"form_cliques_from_states: 'types' has unknown AgentType codes {bad}; known {known}")
    ty = ty_raw.astype(np.int8)
    va = np.ones(n, dtype=bool) if valid is None else np.asarray(valid)
    if va.shape != (n,) or va.dtype != np.bool_:
        raise ValueError(
            f"form_cliques_from_states: 'valid' must be a boolean array of shape [{n}], "
            f"got {va.dtype} {list(va.shape)}"
        )
    if not isinstance(dt, (int, float, np.floating)) or not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"form_cliques_from_states: 'dt' must be a positive number of seconds, got {dt!r}")
    if vmap is not None and not isinstance(vmap, VectorMap):
        raise TypeError(f"form_cliques_from_states: 'vmap' must be a VectorMap or None, got {type(vmap).__name__}")
    for name, arr in (("xy", xy_a), ("heading", hd), ("vel", vl)):
        fin = np.isfinite(arr)
        bad_rows = va & ~(fin.all(axis=1) if fin.ndim == 2 else fin)
        if bad_rows.any():
            raise ValueError(
                f"form_cliques_from_states: '{name}' is NaN/inf for {int(bad_rows.sum())} valid agents "
                f"(first index {int(np.flatnonzero(bad_rows)[0])})"
            )
    return xy_a, hd, vl, ty, va, float(dt)


class CliqueFormer:
    """Forms cliques with one :class:`CliqueConfig` (default: the ``"simmf"`` preset)."""

    def __init__(self, config: CliqueConfig | None = None) -> None:
        if config is not None and not isinstance(config, CliqueConfig):
            raise TypeError(f"config must be a CliqueConfig or None, got {type(config).__name__}")
        self.config = config if config is not None else CliqueConfig()

    # ------------------------------------------------------------------ scenes
    def __call__(self, scene: Scene, t: int) -> CliqueResult:
        return self.form(scene, t)

    def form(self, scene: Scene, t: int) -> CliqueResult:
        """Cliques of ``scene`` at timestep ``t`` (``0 <= t < T``)."""
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)):
            raise TypeError(f"timestep t must be an integer, got {t!r}")
        if not 0 <= int(t) < scene.num_timesteps:
            raise IndexError(f"timestep {t} outside [0, {scene.num_timesteps}) of scene {scene.scene_id!r}")
        t = int(t)
        st = scene.states[:, t]
        return self.from_states(
            st[:, 0:2], st[:, 2], st[:, 3:5], scene.types, scene.map, scene.dt, valid=scene.valid[:, t], t=t
        )

    def over_time(self, scene: Scene, timesteps: Iterable[int] | None = None) -> list[CliqueResult]:
        """One result per timestep (default: every timestep of the scene)."""
        ts = range(scene.num_timesteps) if timesteps is None else timesteps
        return [self.form(scene, int(t)) for t in ts]

    # ------------------------------------------------------------------ snapshots
    def from_states(
        self,
        xy: ArrayLike,
        heading: ArrayLike,
        vel: ArrayLike,
        types: ArrayLike,
        vmap: VectorMap | None,
        dt: float,
        valid: ArrayLike | None = None,
        t: int | None = None,
    ) -> CliqueResult:
        """Cliques of a snapshot: ``xy [N, 2]`` (m), ``heading [N]`` (rad), ``vel [N, 2]`` (m/s),
        AgentType codes ``types [N]``, the map (or None), the step ``dt`` (s) used for propagation,
        and optionally ``valid [N]`` (agents not valid get clique -1 and need not be finite)."""
        cfg = self.config
        criteria = registry.CRITERIA
        timings = dict.fromkeys((*STAGES[:-2], *(c.name for c in criteria), *STAGES[-2:]), 0.0)
        t0 = clock()
        xy_a, hd, vl, ty, va, dt = _validate_snapshot(xy, heading, vel, types, vmap, dt, valid)
        n = xy_a.shape[0]

        on = [c for c in criteria if c.enabled(cfg)]
        skipped = sorted(c.name for c in on if c.needs_map and vmap is None)
        active: list[Criterion] = [c for c in on if not (c.needs_map and vmap is None)]

        idx = np.flatnonzero(va)
        tcode = ty[idx].astype(np.int64)
        snap = Snapshot(p=xy_a[idx], heading=hd[idx], u=propagation_velocity(hd[idx], vl[idx], tcode), types=tcode,
                        vmap=vmap, dt=dt, horizon_s=cfg.horizon_s(dt), eta_s=cfg.eta_s(dt), config=cfg)
        p, u = snap.p, snap.u
        k0 = 0 if cfg.include_current_step else 1
        k1 = cfg.horizon_steps
        d0m = cfg.d0
        cm = np.zeros_like(d0m)  # how far beyond d0 the criteria's own terms reach
        for c in active:
            r = c.reach(cfg)
            if r is not None:
                cm = np.maximum(cm, r)
        reach_m = np.maximum(d0m, cm).max(axis=1)
        radius = reach_m[tcode] if idx.size else np.zeros(0)
        agent_lane = np.full(n, -1, dtype=np.int64)
        timings["prepare"] += clock() - t0
        states: list[Any] = []
        for c in active:
            t1 = clock()
            st = c.prepare(snap)
            lanes = c.agent_lanes(st)
            if lanes is not None:
                agent_lane[idx] = lanes
            states.append(st)
            timings[c.name] += clock() - t1
        terms = [(c, st) for c, st in zip(active, states, strict=True) if c.adds_term]
        gates = [(c, st) for c, st in zip(active, states, strict=True) if not c.adds_term]

        e_i: list[I64] = []
        e_j: list[I64] = []
        e_w: list[NDArray[Any]] = []
        e_d: list[NDArray[Any]] = []
        p_i: list[I64] = []
        p_j: list[I64] = []
        p_r: list[NDArray[Any]] = []
        p_d: list[NDArray[Any]] = []
        t1 = clock()
        for ci, cj in candidate_pair_chunks(p, u, radius, dt, k0, k1, cfg.chunk_agents, cfg.max_neighbours):
            t2 = clock()
            timings["candidates"] += t2 - t1
            ti, tj = tcode[ci], tcode[cj]
            r0 = p[ci] - p[cj]
            w = u[ci] - u[cj]
            d, _ = closest_future_distance(r0, w, dt, k0, k1)
            a_dist = distance_term(d, d0m[ti, tj], cfg.alpha_cap)
            keep = (a_dist > 0) | (d < cm[ti, tj])
            block = PairBlock(ci, cj, ti, tj, r0, w, d, a_dist).take(keep)
            t3 = clock()
            timings["distance"] += t3 - t2
            block, verdicts = _block_verdicts(snap, block, terms, gates, timings)
            t3 = clock()
            alpha, edge, reasons = combine_verdicts(block.a_dist, [(c.reason, v) for c, v in verdicts],
                                                    cfg.edge_threshold)
            gi, gj = idx[block.i], idx[block.j]
            e_i.append(gi[edge])
            e_j.append(gj[edge])
            e_w.append(alpha[edge])
            e_d.append(block.d[edge])
            pr = reasons > 0
            p_i.append(gi[pr])
            p_j.append(gj[pr])
            p_r.append(reasons[pr])
            p_d.append(block.d[pr])
            t1 = clock()
            timings["combine"] += t1 - t3
        timings["candidates"] += clock() - t1
        t7 = clock()
        edges, (weights, edist) = _gather(e_i, e_j, [e_w, e_d], [np.float64, np.float64])
        pruned, (prs, pdist) = _gather(p_i, p_j, [p_r, p_d], [np.uint8, np.float64])
        labels = partition_edges(n, edges, weights, va, cfg.max_clique_size, cfg.louvain_resolution, cfg.seed,
                                 cfg.split_method, cfg.merge_small_cliques, cfg.louvain_max_level)
        timings["partition"] += clock() - t7
        return CliqueResult(
            clique_ids=labels,
            edges=edges,
            weights=weights,
            edge_distance=edist,
            pruned_pairs=pruned,
            pruned_reasons=prs.astype(np.uint8),
            pruned_distance=pdist,
            valid=va.copy(),
            xy=xy_a.copy(),
            types=ty,
            agent_lane=agent_lane,
            config=cfg,
            t=t,
            skipped=tuple(skipped),
            timings=timings,
        )


def _block_verdicts(snap: Snapshot, block: PairBlock, terms: list[tuple[Criterion, Any]],
                    gates: list[tuple[Criterion, Any]], timings: dict[str, float]
                    ) -> tuple[PairBlock, list[tuple[Criterion, Verdict]]]:
    """Every active criterion's verdict on one block of candidate pairs, each timed into ``timings``: the
    criteria that add a term first; only pairs with a positive term go on to the gates (which can only
    remove). Returns the (possibly reduced) block and the verdicts on it."""
    def timed(items: list[tuple[Criterion, Any]], on: PairBlock) -> list[tuple[Criterion, Verdict]]:
        out = []
        for c, st in items:
            t3 = clock()
            out.append((c, c.evaluate(st, snap, on)))
            timings[c.name] += clock() - t3
        return out

    verdicts = timed(terms, block)
    had = block.a_dist > 0
    for _, v in verdicts:
        if v.term is not None:
            had = had | (v.term > 0)
    if not had.all():
        block = block.take(had)
        verdicts = [(c, v.take(had)) for c, v in verdicts]
    return block, verdicts + timed(gates, block)


def _gather(ii: list[I64], jj: list[I64], cols: list[list[NDArray[Any]]],
            dtypes: list[Any]) -> tuple[I64, list[NDArray[Any]]]:
    """Concatenate per-block pair lists, sorted by ``(i, j)``: ``(pairs [K, 2], columns [K] each)``."""
    i = np.concatenate(ii) if ii else np.zeros(0, np.int64)
    j = np.concatenate(jj) if jj else np.zeros(0, np.int64)
    order = np.lexsort((j, i))
    out = [(np.concatenate(c) if c else np.zeros(0))[order].astype(dt) for c, dt in zip(cols, dtypes, strict=True)]
    return np.stack([i[order], j[order]], axis=1).astype(np.int64).reshape(-1, 2), out


def _former(config: CliqueConfig | None) -> CliqueFormer:
    return CliqueFormer(config)


def form_cliques(scene: Scene, t: int, config: CliqueConfig | None = None) -> CliqueResult:
    """Cliques of ``scene`` at timestep ``t`` (see :class:`CliqueFormer`)."""
    return _former(config).form(scene, t)


def form_cliques_over_time(
    scene: Scene, timesteps: Iterable[int] | None = None, config: CliqueConfig | None = None
) -> list[CliqueResult]:
    """One :class:`CliqueResult` per timestep of ``timesteps`` (default: all)."""
    return _former(config).over_time(scene, timesteps)


def form_cliques_from_states(
    xy: ArrayLike,
    heading: ArrayLike,
    vel: ArrayLike,
    types: ArrayLike,
    vmap: VectorMap | None,
    dt: float,
    config: CliqueConfig | None = None,
    valid: ArrayLike | None = None,
) -> CliqueResult:
    """Cliques of one snapshot (for the online predictor); see :meth:`CliqueFormer.from_states`."""
    return _former(config).from_states(xy, heading, vel, types, vmap, dt, valid=valid)
