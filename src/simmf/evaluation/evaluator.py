"""Evaluate forecasters on a dataset split with the field's metrics, on exactly the same agents.

Protocol (printed into every report): samples are (scene, t) every ``stride`` steps with a full
``history_steps`` window behind ``t``; the *scored agents* are those valid at ``t`` with at least two
valid history steps (so velocities are defined from the past alone) and ground truth at every one of
the ``horizon_steps`` future steps. Every forecaster is scored on the same agents. Groups for mAC and
the joint metrics are the cliques of the full SIMMF clique former at ``t`` (the same for all
forecasters, so numbers are comparable); collisions are counted between all scored agents of a sample
(the whole scene, across cliques) in the same mode.

Metrics (definitions in docs/METRICS.md): minADE_N / minFDE_N (best of the N most probable modes),
FDE at horizons (per-step min over the best-of-3 modes, ScePT/paper Table 2), ScePT's ADE variant,
mAC (% misses, per clique then over cliques), miss rates (nuScenes max-distance and AV2 FDE, 2 m),
joint minADE/minFDE per clique, collision rate (most likely world, and probability-weighted), off-road
rate (vehicles, when a map exists), each also per agent type where it is per agent.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm.auto import tqdm

from simmf.cliques.config import CliqueConfig
from simmf.cliques.former import CliqueFormer
from simmf.evaluation.forecasters import Forecaster, SamplePrediction
from simmf.metrics.suite import FDE_HORIZONS_S, NUM_SAMPLES, EvalArrays, agents_by_type, score, scored_agents
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import SampleIndex

__all__ = ["FDE_HORIZONS_S", "NUM_SAMPLES", "EvalArrays", "Protocol", "evaluate", "merge_per_n", "per_n_name",
           "score"]

#: Separates a forecaster's name from the N of its own N-mode decode (``"simmf/5"``; see :func:`merge_per_n`).
PER_N_SEP = "/"
#: Metrics of the single most likely world, read from the one-mode decode by :func:`merge_per_n`.
_TOP1_METRICS = ("collision_rate", "collision_rate_excl_gt", "collision_rate_gt")


def per_n_name(name: str, n: int) -> str:
    """The name of forecaster ``name``'s own ``n``-mode decode (merged back by :func:`merge_per_n`)."""
    return f"{name}{PER_N_SEP}{n}"


def metric_at_n(key: str, n: int) -> bool:
    """Whether the metric ``key`` of an evaluation is defined by the best ``n`` modes: ``<metric>_<n>``
    (best of N), ScePT's per-step ``fde3@<t>`` for ``n = 3`` and ``fde1@<t>`` plus the most likely world's
    collision rates for ``n = 1``."""
    base, _, tail = key.rpartition("_")
    return ((tail == str(n) and bool(base)) or (n == 3 and key.startswith("fde3@"))
            or (n == 1 and (key.startswith("fde1@") or key in _TOP1_METRICS)))


def merge_per_n(results: dict[str, dict[str, Any]]) -> None:
    """Fold each ``name/N`` entry of ``results`` (a forecaster's own N-mode decode, :func:`per_n_name`) into
    ``results[name]``: every metric defined by its best ``N`` modes (:func:`metric_at_n`, per agent type too)
    is replaced by the N-mode decode's value, and the entry is dropped. That is ScePT's evaluation, which
    repeats its run per N; a mode selection whose best of N is not the N most probable of a larger decode
    (``latent.eval_selection: endpoints`` or ``medoids``) needs it."""
    for name in [k for k in results if PER_N_SEP in k]:
        base, _, tail = name.rpartition(PER_N_SEP)
        if base not in results or not tail.isdigit():
            raise ValueError(f"merge_per_n: {name!r} has no base forecaster {base!r} or no N")
        n, extra, into = int(tail), results.pop(name), results[base]
        into.update({k: v for k, v in extra.items() if metric_at_n(k, n)})
        for typ, vals in (extra.get("by_type") or {}).items():
            into.setdefault("by_type", {}).setdefault(typ, {}).update(
                {k: v for k, v in vals.items() if metric_at_n(k, n)})


@dataclasses.dataclass
class Protocol:
    dataset: str
    split: str
    dt: float
    history_steps: int
    horizon_steps: int
    stride: int
    samples: int = 0
    scored_agents: int = 0
    agents_by_type: dict[str, int] = dataclasses.field(default_factory=dict)

    def describe(self) -> str:
        return (f"{self.dataset} / {self.split}: {self.samples} samples (every {self.stride} steps), "
                f"{self.scored_agents} scored agents {self.agents_by_type}; dt {self.dt} s, "
                f"{self.history_steps} history frames, {self.horizon_steps} future steps "
                f"({self.horizon_steps * self.dt:g} s)")


def _scored_agents(scene: Scene, t: int, horizon: int, full_history: int = 0) -> NDArray[np.int64]:
    """Agents valid at ``t`` and ``t - 1`` (or over the last ``full_history`` frames) with ground truth at
    every one of the ``horizon`` future steps (:func:`~simmf.metrics.suite.scored_agents`)."""
    h = max(full_history, 2)
    if t + horizon >= scene.num_timesteps or t < h - 1:
        return np.zeros(0, np.int64)
    fut = scene.valid[:, t + 1:t + 1 + horizon]
    hist = scene.valid[:, t - h + 1:t + 1]
    return np.flatnonzero(scored_agents(hist, fut, full_history=True))


def _align(p: SamplePrediction, agents: NDArray[np.int64], name: str) -> SamplePrediction:
    pos = {int(a): i for i, a in enumerate(p.agent_index)}
    missing = [int(a) for a in agents if int(a) not in pos]
    if missing:
        raise ValueError(f"forecaster {name!r} did not predict scored agents {missing[:5]}")
    r = np.array([pos[int(a)] for a in agents], dtype=np.int64)
    return SamplePrediction(agents, p.traj[r], p.headings[r], p.prob[r], p.group[r])


def _sample_truth(sc: Scene, t: int, agents: NDArray[np.int64], sample: int, cliques: NDArray[np.int64],
                  horizon_steps: int, map_codes: dict[str, int]) -> EvalArrays:
    """The ground-truth part of one sample's :class:`EvalArrays` (predictions still empty)."""
    n = agents.size
    maps = {}
    code = -1
    if sc.map is not None:
        code = map_codes.setdefault(sc.map.map_id, len(map_codes))
        maps[code] = sc.map
    return EvalArrays(
        pred=np.zeros((n, 0, horizon_steps, 2)), headings=np.zeros((n, 0, horizon_steps)), prob=np.zeros((n, 0)),
        gt=sc.positions[agents, t + 1:t + 1 + horizon_steps].astype(np.float64),
        types=sc.types[agents].astype(np.int64), sizes=sc.sizes[agents].astype(np.float64),
        sample=np.full(n, sample, np.int64), clique=cliques[agents].astype(np.int64),
        heading0=sc.headings[agents, t].astype(np.float64), speed0=sc.speeds[agents, t].astype(np.float64),
        xy0=sc.positions[agents, t].astype(np.float64), map_key=np.full(n, code, np.int64), dt=sc.dt,
        horizon_steps=horizon_steps, maps=maps)


def evaluate(forecasters: Sequence[Forecaster], ds: DatasetDir, split: str, history_steps: int, horizon_steps: int,
             stride: int = 4, max_samples: int | None = None, seed: int = 0, progress: bool = True,
             keep_samples: int = 0, full_history: bool = False,
             num_samples: Sequence[int] = NUM_SAMPLES) -> dict[str, Any]:
    """Run every forecaster on the same samples and agents; returns ``{"protocol", "results", "examples"}``.

    ``results[name]`` maps metric names to floats (``nan`` when undefined) plus ``by_type``;
    ``examples`` keeps the first ``keep_samples`` (scene_id, t, {name: SamplePrediction}) for pictures.
    ``full_history`` scores only agents observed at every one of the ``history_steps`` frames (the
    Social-GAN / Trajectron++ ETH/UCY protocol); ``num_samples`` are the N of the best-of-N metrics.
    """
    index = SampleIndex(ds, split, history_steps, horizon_steps, stride, horizon_steps, max_samples, seed)
    if len(index) == 0:
        raise ValueError(f"{ds.root}: split {split!r} has no samples with {history_steps} history frames and "
                         f"{horizon_steps} future steps (no valid agents to evaluate)")
    former = CliqueFormer(CliqueConfig.preset("simmf"))
    parts: dict[str, list[EvalArrays]] = {f.name: [] for f in forecasters}
    seconds = dict.fromkeys(parts, 0.0)
    examples: list[tuple[str, int, dict[str, SamplePrediction]]] = []
    map_codes: dict[str, int] = {}
    truth_types: list[NDArray[np.int64]] = []
    dt = 0.0
    for k, s in enumerate(tqdm(index.samples, desc=f"evaluate {split}", disable=not progress)):
        sc = ds.load(split, s.scene_id)
        agents = _scored_agents(sc, s.t, horizon_steps, history_steps if full_history else 0)
        if agents.size == 0:
            continue
        truth = _sample_truth(sc, s.t, agents, k, former.form(sc, s.t).clique_ids, horizon_steps, map_codes)
        truth_types.append(truth.types)
        dt = sc.dt
        ex: dict[str, SamplePrediction] = {}
        for f in forecasters:
            t0 = time.perf_counter()
            p = f.predict(sc, s.t)
            seconds[f.name] += time.perf_counter() - t0
            p = _align(p, agents, f.name)
            parts[f.name].append(dataclasses.replace(truth, pred=p.traj, headings=p.headings, prob=p.prob))
            ex[f.name] = p
        if len(examples) < keep_samples:
            examples.append((s.scene_id, s.t, ex))
    n_samples = len(truth_types)
    if n_samples == 0:
        raise ValueError(f"{ds.root}: split {split!r} has no agent with {horizon_steps} steps of future ground truth")
    results: dict[str, Any] = {}
    for f in forecasters:
        results[f.name] = score(EvalArrays.concatenate(parts[f.name]), num_samples)
        results[f.name]["seconds_per_sample"] = seconds[f.name] / n_samples
    types = np.concatenate(truth_types)
    proto = Protocol(ds.source, split, dt, history_steps, horizon_steps, stride, n_samples, int(types.shape[0]),
                     agents_by_type(types))
    return {"protocol": dataclasses.asdict(proto) | {"description": proto.describe()}, "results": results,
            "examples": examples}
