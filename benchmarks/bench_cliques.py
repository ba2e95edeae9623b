"""Clique formation at real-world density: a density sweep on real Lanelet2 maps, and every real scene
at its true density, against the per-pair Python reference.

Usage::

    .venv/bin/python benchmarks/bench_cliques.py [--quick] [--sizes 50 200 1000 3000] [--repeats 5]
                                                 [--maps DR_USA_Intersection_MA ...] [--data ../shared/data]

**Density sweep.** Agents on the INTERACTION Lanelet2 maps in ``<data>/interaction/maps`` (default: two
intersections, DR_USA_Intersection_MA and DR_USA_Intersection_GL, and the roundabout DR_USA_Roundabout_FT)
at N = 50, 200, 1,000, 3,000 (:func:`simmf.cliques.crowd.crowd_snapshot`: 80 % vehicles on lane
centrelines at 2-15 m/s along their lane, 20 % pedestrians on or within 2 m of crosswalks, or along the
curbs of a map without crosswalks). For every map and size: the median of ``--repeats`` calls of distance
only (the ScePT preset) and of all criteria, with the per-stage medians of the all-criteria call
(candidates, distance, lanes, direction, barrier, combine, partition; ``prepare`` is the input check),
the number of candidate pairs and edges, and peak memory under ``tracemalloc`` (a separate call). The
default configuration judges only the bounded candidates (``CliqueConfig.max_neighbours``: each agent's
nearest at every propagated step); at N <= ``--quality-max`` (1,000) the same snapshot is also formed
with every pair within reach (``max_neighbours=None``, the former behaviour, timed once), and both
partitions are scored on that all-pairs graph: the kept intra-clique share of the total alpha and the
number of cut strong edges (alpha >= 2, i.e. closest future distance within half the radius, or two
terms). The agglomeration is also compared with the previous split (Louvain + merge,
``split_method="louvain"``) on the all-pairs graph. At the ``--ref-sizes`` (default 200) the per-pair
reference runs once and must give the same edges, weights, reasons and cliques.

**Real scenes.** Every scene of the real datasets present under ``--data`` (Waymo Open Motion,
nuScenes-mini through ScenarioNet, the INTERACTION windows), each at the timestep with the most valid
agents: all criteria (median of ``--repeats``) and distance only, stages, equality with the reference,
and whether the bounded candidates give the same cliques as all pairs.

Everything runs on one thread (``OMP_NUM_THREADS`` etc. default to 1 here). Every call is timed in
wall time and in CPU time (``time.process_time``); the per-stage timings are CPU time by default
(``--stage-clock wall`` for wall time): on a machine whose cores are busy with other jobs, the wall time
of a call is mostly waiting for a core, the CPU time is the work it did. Map indices and the
reference's per-map relations are built before timing. Prints markdown tables, writes
``benchmarks/results/cliques.json`` and ``cliques_time.png`` beside it (log-log: all criteria and distance
only per map with the reference points, the stage breakdown per map, and time per candidate pair, with
linear / quadratic guides); ``--quick`` writes to ``benchmarks/results/quick/``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import datetime
import json
import platform
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from simmf.cliques import CliqueConfig, CliqueFormer, CliqueResult
from simmf.cliques.crowd import crowd_snapshot
from simmf.cliques.former import STAGES
from simmf.cliques.partition import partition
from simmf.cliques.reference import reference_form_cliques_from_states
from simmf.maps import VectorMap

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DATA = HERE.parent.parent / "shared" / "data"
MAPS = ("DR_USA_Intersection_MA", "DR_USA_Intersection_GL", "DR_USA_Roundabout_FT")
STRONG_ALPHA = 2.0
TARGETS_MS = {200: 10.0, 1000: 100.0, 3000: 500.0}
MAX_EXPONENT = 1.2  # growth of the all-criteria time from 200 agents up
MIN_REFERENCE_SPEEDUP = 50.0  # fast path against the per-pair reference ...
REFERENCE_TARGET_AGENTS = 200  # ... at this many agents
CONFIGS: dict[str, CliqueConfig] = {"distance": CliqueConfig.preset("scept"), "all": CliqueConfig()}
#: (adapter, folder under --data, splits or None for all)
Args = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, VectorMap | None, float]
REAL: tuple[tuple[str, str], ...] = (("waymo", "waymo-open-motion"), ("scenarionet", "nuscenes-mini-scenarionet"),
                                     ("interaction", "interaction"))


# ---------------------------------------------------------------------------------------- timing
def time_call(fn: Callable[[], Any], repeats: int) -> tuple[float, float, list[Any]]:
    """Median wall time and median CPU time (s, ``time.process_time``: one thread, so the work done and not
    the waits for a busy core) of ``repeats`` calls, and every call's result."""
    times, cpus, results = [], [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        results.append(fn())
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpus), results


def peak_memory(fn: Callable[[], Any]) -> float:
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def stage_medians(results: list[CliqueResult]) -> dict[str, float]:
    return {k: statistics.median(r.timings[k] for r in results) for k in STAGES}


def quality(res: CliqueResult, labels: np.ndarray) -> dict[str, float]:
    """Kept intra-clique share of the total alpha and cut strong edges (alpha >= STRONG_ALPHA)."""
    e, w = res.edges, res.weights
    inside = labels[e[:, 0]] == labels[e[:, 1]]
    strong = w >= STRONG_ALPHA
    return {"kept_share": float(w[inside].sum() / w.sum()) if w.size else 1.0,
            "cut_strong": int((strong & ~inside).sum()), "strong": int(strong.sum())}


def same_result(a: CliqueResult, b: CliqueResult) -> bool:
    return bool(a.edges.shape == b.edges.shape and (a.edges == b.edges).all()
                and np.allclose(a.weights, b.weights, rtol=1e-9)
                and a.pruned_pairs.shape == b.pruned_pairs.shape and (a.pruned_pairs == b.pruned_pairs).all()
                and (a.pruned_reasons == b.pruned_reasons).all() and (a.clique_ids == b.clique_ids).all())


def measure(args: Args, repeats: int, valid: np.ndarray | None = None,
            memory: bool = True) -> dict[str, Any]:
    """Timings of both configurations on one snapshot (``args`` of ``from_states``)."""
    row: dict[str, Any] = {"time_s": {}, "cpu_s": {}, "peak_mib": {}}
    res_all: CliqueResult | None = None
    for name, cfg in CONFIGS.items():
        former = CliqueFormer(cfg)

        def call(former: CliqueFormer = former) -> CliqueResult:
            return former.from_states(*args, valid=valid)

        call()  # warm the per-map caches
        t, c, results = time_call(call, repeats)
        row["time_s"][name], row["cpu_s"][name] = t, c
        if memory:
            row["peak_mib"][name] = peak_memory(call)
        if name == "all":
            res_all = results[-1]
            row["stages_all_s"] = stage_medians(results)
            row["criteria_all_s"] = statistics.median(
                sum(v for k, v in r.timings.items() if k != "partition") for r in results)
    assert res_all is not None
    row |= {"edges": int(res_all.edges.shape[0]), "pruned": int(res_all.pruned_pairs.shape[0]),
            "cliques": int(res_all.num_cliques),
            "max_clique": int(res_all.clique_sizes().max()) if res_all.num_cliques else 0}
    row["_result"] = res_all
    return row


def candidate_pairs(args: Args, cfg: CliqueConfig) -> int:
    """Number of candidate pairs the candidate search of ``cfg`` hands to the distance stage."""
    from simmf.cliques.distance import candidate_pair_chunks, propagation_velocity

    xy, hd, vel, ty, vmap, dt = args
    u = propagation_velocity(hd, vel, ty)
    cm = cfg.lane_c if (cfg.lanes_on and vmap is not None) else np.zeros_like(cfg.lane_c)
    radius = np.maximum(cfg.d0, cm).max(axis=1)[ty]
    k0 = 0 if cfg.include_current_step else 1
    return sum(i.size for i, _ in candidate_pair_chunks(xy, u, radius, dt, k0, cfg.horizon_steps, cfg.chunk_agents,
                                                        cfg.max_neighbours))


def compare_all_pairs(args: Args, res: CliqueResult, valid: np.ndarray | None = None) -> dict[str, Any]:
    """The same snapshot with every pair within reach (``max_neighbours=None``, timed once): the bounded
    result's cliques and the all-pairs cliques scored on the all-pairs graph, and the agglomeration against
    Louvain + merge on that graph."""
    cfg = CONFIGS["all"]
    former = CliqueFormer(cfg.replace(max_neighbours=None))
    former.from_states(*args, valid=valid)  # warm
    t_full, c_full, (full,) = time_call(lambda: former.from_states(*args, valid=valid), 1)
    q_bounded, q_full = quality(full, res.clique_ids), quality(full, full.clique_ids)
    t0 = time.perf_counter()
    old = partition(full.adjacency(), full.valid, cfg.max_clique_size, method="louvain")
    t_old = time.perf_counter() - t0
    q_old = quality(full, old)
    return {
        "all_pairs": {"time_s": t_full, "cpu_s": c_full, "edges": int(full.edges.shape[0]),
                      "candidate_pairs": candidate_pairs(args, former.config) if valid is None else None,
                      "bounded": q_bounded, "all_pairs": q_full,
                      "kept_share_ratio": q_bounded["kept_share"] / max(q_full["kept_share"], 1e-12),
                      "cut_strong_ratio": q_bounded["cut_strong"] / max(q_full["cut_strong"], 1)},
        "partition_quality": {"agglomerate": q_full, "louvain": q_old, "louvain_partition_s": t_old,
                              "agglomerate_partition_s": full.timings["partition"],
                              "kept_share_ratio": q_full["kept_share"] / max(q_old["kept_share"], 1e-12),
                              "cut_strong_ratio": q_full["cut_strong"] / max(q_old["cut_strong"], 1)},
    }


# ---------------------------------------------------------------------------------------- density sweep
def load_map(data: Path, location: str) -> VectorMap:
    from simmf.sources.interaction import read_lanelet_map

    return read_lanelet_map(data / "interaction" / "maps" / f"{location}.osm", location)


def sweep(data: Path, maps: list[str], sizes: list[int], ref_sizes: list[int], quality_max: int,
          repeats: int, seed: int) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for loc in maps:
        vmap = load_map(data, loc)
        _ = vmap.index.lane_conflicts, vmap.index.divider_tree, vmap.index.crosswalk_tree
        for n in sizes:
            snap = crowd_snapshot(vmap, n, seed)
            args = snap.args()
            row = measure(args, repeats)
            res: CliqueResult = row.pop("_result")
            row |= {"map": loc, "lanes": len(vmap.lanes), "crosswalks": len(vmap.crosswalks), "agents": n,
                    "candidate_pairs": candidate_pairs(args, CONFIGS["all"])}
            row["us_per_candidate_pair"] = 1e6 * row["cpu_s"]["all"] / max(row["candidate_pairs"], 1)
            if n <= quality_max:
                row |= compare_all_pairs(args, res)
            if n in ref_sizes:
                xy, hd, vel, ty, vm, dt = args  # build the per-map relations first, like the map index
                reference_form_cliques_from_states(xy[:2], hd[:2], vel[:2], ty[:2], vm, dt, config=CONFIGS["all"])
                t_ref, c_ref, (ref,) = time_call(
                    lambda a=args: reference_form_cliques_from_states(*a, config=CONFIGS["all"]), 1)
                row["reference_s"], row["reference_cpu_s"] = t_ref, c_ref
                row["speedup_vs_reference"] = row["reference_s"] / row["time_s"]["all"]
                row["speedup_vs_reference_cpu"] = c_ref / row["cpu_s"]["all"]
                row["reference_equal"] = same_result(res, ref)
            rows.append(row)
            print(f"[bench_cliques] {loc} {n} agents: all {row['time_s']['all'] * 1e3:.1f} ms "
                  f"({row['candidate_pairs']} candidate pairs, {row['edges']} edges)", file=sys.stderr, flush=True)
    return rows


# ---------------------------------------------------------------------------------------- real scenes
def real_scenes(data: Path, repeats: int, max_scenes: int | None) -> tuple[list[dict[str, Any]], list[str]]:
    from simmf.sources.registry import create_source

    rows: list[dict[str, Any]] = []
    skipped: list[str] = []
    for name, folder in REAL:
        root = data / folder
        if not root.is_dir():
            skipped.append(f"{name}: {root} not present")
            continue
        try:
            src = create_source(name, root)
            keys = [k for s in src.splits() for k in src.scene_keys(s)]
        except Exception as e:  # an adapter that cannot read the folder: say so, keep going
            skipped.append(f"{name}: {type(e).__name__}: {e}")
            continue
        for key in keys[:max_scenes]:
            sc = src.load_scene(key)
            t = int(np.argmax(sc.valid.sum(0)))
            st = sc.states[:, t].astype(np.float64)
            valid = sc.valid[:, t].copy()
            args: Args = (st[:, 0:2], st[:, 2], st[:, 3:5], sc.types.astype(np.int64), sc.map, float(sc.dt))
            row = measure(args, repeats, valid=valid, memory=False)
            res: CliqueResult = row.pop("_result")
            ref = reference_form_cliques_from_states(*args, config=CONFIGS["all"], valid=valid)
            full = CliqueFormer(CONFIGS["all"].replace(max_neighbours=None)).from_states(*args, valid=valid)
            row["same_cliques_as_all_pairs"] = bool((full.clique_ids == res.clique_ids).all())
            row["kept_share_vs_all_pairs"] = (quality(full, res.clique_ids)["kept_share"]
                                              / max(quality(full, full.clique_ids)["kept_share"], 1e-12))
            row |= {"dataset": name, "scene": key, "t": t, "agents": int(valid.sum()),
                    "lanes": len(sc.map.lanes) if sc.map is not None else 0, "reference_equal": same_result(res, ref)}
            rows.append(row)
        print(f"[bench_cliques] {name}: {len(keys[:max_scenes])} scenes", file=sys.stderr, flush=True)
    return rows, skipped


# ---------------------------------------------------------------------------------------- report
def exponents(rows: list[dict[str, Any]], n_min: int = 200) -> dict[str, dict[str, float | None]]:
    """Fitted log-log slope of time against agents per map (sizes >= ``n_min``): all criteria, distance
    only, each stage, and the candidate-pair count."""
    sys.path.insert(0, str(HERE))
    from plots import loglog_slope

    out: dict[str, dict[str, float | None]] = {}
    for loc in dict.fromkeys(r["map"] for r in rows):
        rs = sorted((r for r in rows if r["map"] == loc and r["agents"] >= n_min), key=lambda r: r["agents"])
        n = [r["agents"] for r in rs]
        e: dict[str, float | None] = {"all": loglog_slope(n, [r["time_s"]["all"] for r in rs]),
                                      "all_cpu": loglog_slope(n, [r["cpu_s"]["all"] for r in rs])
                                      if all("cpu_s" in r for r in rs) else None,
                                      "distance": loglog_slope(n, [r["time_s"]["distance"] for r in rs]),
                                      "candidate_pairs": loglog_slope(n, [r["candidate_pairs"] for r in rs]),
                                      "edges": loglog_slope(n, [max(r["edges"], 1) for r in rs])}
        for s in STAGES:
            e[s] = loglog_slope(n, [max(r["stages_all_s"][s], 1e-9) for r in rs])
        out[loc] = e
    return out


def run(a: argparse.Namespace) -> dict[str, Any]:
    import simmf.cliques.former as former_module

    t0 = time.perf_counter()
    clock = former_module.clock
    if a.stage_clock == "cpu":
        former_module.clock = time.process_time  # stage timings in CPU time (see --stage-clock)
    try:
        rows = sweep(a.data, a.maps, a.sizes, a.ref_sizes, a.quality_max, a.repeats, a.seed)
        real, skipped = real_scenes(a.data, a.repeats, a.max_real_scenes) if not a.no_real else ([], ["--no-real"])
    finally:
        former_module.clock = clock
    return {
        "benchmark": "cliques",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "map": "INTERACTION Lanelet2 maps " + ", ".join(a.maps) + " (crowd_snapshot: 80 % vehicles on lanes, "
               "20 % pedestrians on/near crosswalks)",
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                    "numpy": np.__version__, "platform": platform.platform(), "cpus": os.cpu_count(),
                    "threads": int(os.environ.get("OMP_NUM_THREADS", "1")),
                    "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
        "repeats": a.repeats,
        "stage_clock": a.stage_clock,
        "seed": a.seed,
        "strong_alpha": STRONG_ALPHA,
        "targets_ms": {str(k): v for k, v in TARGETS_MS.items()},
        "rows": rows,
        "exponents": exponents(rows),
        "real_rows": real,
        "real_skipped": skipped,
        "wall_s": time.perf_counter() - t0,
    }


def _times(r: dict[str, Any]) -> dict[str, float]:
    """A row's call times by configuration (s): CPU time where measured, else wall time."""
    return r["cpu_s"] if "cpu_s" in r else r["time_s"]


def _ms(x: float) -> str:
    return f"{x * 1e3:,.1f}"


def markdown(report: dict[str, Any]) -> str:
    """The tables of one run (also used by ``run_all.py`` for the summary and the README)."""
    rows = report["rows"]
    lines = [f"Maps: {report['map']}; median of {report['repeats']} calls, "
             f"{report['machine'].get('threads', 1)} thread.", ""]
    cpu = all("cpu_s" in r for r in rows)
    ref: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("reference s", lambda r: f"{r['reference_s']:.2f}"),
        ("speed-up", lambda r: f"{r['speedup_vs_reference']:.0f}x")]
    if cpu:
        ref += [("reference CPU s", lambda r: f"{r['reference_cpu_s']:.2f}"),
                ("speed-up CPU", lambda r: f"{r['speedup_vs_reference_cpu']:.0f}x")]
    ref += [("equal", lambda r: "yes" if r["reference_equal"] else "**NO**")]
    head = ["map", "agents", "candidate pairs", "edges", "distance only ms", "all criteria ms",
            *(["all criteria CPU ms"] if cpu else []), "target ms", "CPU µs / pair" if cpu else "µs / pair",
            "peak MiB", "cliques (max)",
            *(h for h, _ in ref)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        tgt = report.get("targets_ms", {}).get(str(r["agents"]))
        lines.append("| " + " | ".join([
            r["map"], f"{r['agents']:,}", f"{r['candidate_pairs']:,}", f"{r['edges']:,}", _ms(r["time_s"]["distance"]),
            _ms(r["time_s"]["all"]), *([_ms(r["cpu_s"]["all"])] if cpu else []), "-" if tgt is None else f"{tgt:g}",
            f"{r['us_per_candidate_pair']:.2f}", f"{r['peak_mib'].get('all', float('nan')):.1f}",
            f"{r['cliques']:,} ({r['max_clique']})", *(f(r) if "reference_s" in r else "-" for _, f in ref)]) + " |")
    clock = "CPU ms (`time.process_time`)" if report.get("stage_clock") == "cpu" else "ms"
    lines += ["", f"Stages of the all-criteria call ({clock}, medians):", "",
              "| map | agents | " + " | ".join(STAGES) + " |", "|" + "---|" * (len(STAGES) + 2)]
    for r in rows:
        cells = " | ".join(_ms(r["stages_all_s"][s]) for s in STAGES)
        lines.append(f"| {r['map']} | {r['agents']:,} | {cells} |")
    ex = report.get("exponents", {})
    if ex:
        keys = ["all", *(["all_cpu"] if any(e.get("all_cpu") is not None for e in ex.values()) else []), "distance",
                "candidate_pairs", "edges", *[s for s in STAGES if s != "prepare"]]
        lines += ["", "Growth exponents from 200 agents up (log-log slope against agents; 1 = linear, 2 = quadratic):",
                  "", "| map | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
        for loc, e in ex.items():
            lines.append(f"| {loc} | " + " | ".join("-" if e.get(k) is None else f"{e[k]:.2f}" for k in keys) + " |")
    b = [r for r in rows if "all_pairs" in r]
    if b:
        lines += ["", "Bounded candidates (default `max_neighbours`) vs every pair within reach (`max_neighbours=None`,"
                  " the former behaviour, one call), both partitions scored on the all-pairs graph (kept share: "
                  "intra-clique alpha / total alpha; cut strong: edges with alpha >= "
                  f"{report['strong_alpha']:g} between cliques):", "",
                  "| map | agents | candidate pairs bounded / all | edges bounded / all | all criteria CPU ms "
                  "bounded / all | kept share bounded / all | ratio | cut strong bounded / all | ratio |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in b:
            ap = r["all_pairs"]
            cand = "-" if ap.get("candidate_pairs") is None else f"{ap['candidate_pairs']:,}"
            lines.append(
                f"| {r['map']} | {r['agents']:,} | {r['candidate_pairs']:,} / {cand} | {r['edges']:,} / "
                f"{ap['edges']:,} | {_ms(r['cpu_s']['all'])} / {_ms(ap['cpu_s'])} | "
                f"{ap['bounded']['kept_share']:.4f} / {ap['all_pairs']['kept_share']:.4f} | "
                f"{ap['kept_share_ratio']:.3f} | {ap['bounded']['cut_strong']:,} / {ap['all_pairs']['cut_strong']:,} "
                f"of {ap['all_pairs']['strong']:,} | {ap['cut_strong_ratio']:.3f} |")
    q = [r for r in rows if "partition_quality" in r]
    if q:
        lines += ["", "Partition quality, agglomeration vs the previous Louvain + merge on the same graph (kept "
                  "share: intra-clique alpha / total alpha; cut strong: edges with alpha >= "
                  f"{report['strong_alpha']:g} between cliques):", "",
                  "| map | agents | kept share new / Louvain | ratio | cut strong new / Louvain | ratio | "
                  "partition ms new / Louvain |", "|---|---|---|---|---|---|---|"]
        for r in q:
            pq = r["partition_quality"]
            lines.append(
                f"| {r['map']} | {r['agents']:,} | {pq['agglomerate']['kept_share']:.4f} / "
                f"{pq['louvain']['kept_share']:.4f} | {pq['kept_share_ratio']:.3f} | "
                f"{pq['agglomerate']['cut_strong']:,} / {pq['louvain']['cut_strong']:,} of {pq['louvain']['strong']:,}"
                f" | {pq['cut_strong_ratio']:.3f} | "
                f"{_ms(pq.get('agglomerate_partition_s', r['stages_all_s']['partition']))} / "
                f"{_ms(pq['louvain_partition_s'])} |")
    real = report.get("real_rows", [])
    bounded = any("same_cliques_as_all_pairs" in r for r in real)
    if real:
        u = "CPU ms" if all("cpu_s" in r for r in real) else "ms"
        lines += ["", "Real scenes at their true density (busiest timestep of each scene):", "",
                  f"| dataset | scenes | agents (median / max) | all criteria {u} (median / max) | distance only {u} "
                  "(median / max) | slowest stage (busiest scene) | equal to reference |"
                  + (" same cliques as all pairs | kept share bounded / all pairs (min) |" if bounded else ""),
                  "|---|---|---|---|---|---|---|" + ("---|---|" if bounded else "")]
        for ds in dict.fromkeys(r["dataset"] for r in real):
            rs = [r for r in real if r["dataset"] == ds]
            big = max(rs, key=lambda r: r["agents"])
            slow = max(STAGES, key=lambda s: big["stages_all_s"][s])
            ag = [r["agents"] for r in rs]
            ta = [_times(r)["all"] for r in rs]
            td = [_times(r)["distance"] for r in rs]
            eq = sum(r["reference_equal"] for r in rs)
            lines.append(f"| {ds} | {len(rs)} | {statistics.median(ag):g} / {max(ag)} | {_ms(statistics.median(ta))} / "
                         f"{_ms(max(ta))} | {_ms(statistics.median(td))} / {_ms(max(td))} | {slow} "
                         f"{_ms(big['stages_all_s'][slow])} ms ({big['agents']} agents) | {eq} / {len(rs)} |"
                         + (f" {sum(r.get('same_cliques_as_all_pairs', False) for r in rs)} / {len(rs)} | "
                            f"{min(r.get('kept_share_vs_all_pairs', 1.0) for r in rs):.3f} |" if bounded else ""))
    for s in report.get("real_skipped", []):
        lines.append(f"- skipped {s}")
    verdicts = target_verdicts(report)
    if verdicts:
        lines += ["", "Targets (all criteria, 1 thread" + (", CPU time" if cpu else "") + "):", "",
                  *[f"- {v}" for v in verdicts]]
    return "\n".join(lines)


def target_verdicts(report: dict[str, Any]) -> list[str]:
    """One sentence per target of the sweep (time at 200 / 1,000 / 3,000 agents, growth exponent, speed-up
    against the per-pair reference), each with the measured range over the maps and how many maps meet it."""
    rows = report["rows"]
    cpu = all("cpu_s" in r for r in rows)
    out = []

    def met(vals: dict[str, float], ok: Callable[[float], bool]) -> str:
        n = sum(ok(v) for v in vals.values())
        return "met on every map" if n == len(vals) else ("met on no map" if n == 0 else f"met on {n} of {len(vals)}")

    for n, tgt in sorted((int(k), v) for k, v in report.get("targets_ms", {}).items()):
        vals = {r["map"]: 1e3 * (r["cpu_s"] if cpu else r["time_s"])["all"] for r in rows if r["agents"] == n}
        if vals:
            out.append(f"{n:,} agents, ≤ {tgt:g} ms: {min(vals.values()):.1f}–{max(vals.values()):.1f} ms "
                       f"({met(vals, lambda v, t=tgt: v <= t)}).")
    key = "all_cpu" if cpu else "all"
    ex = {m: e[key] for m, e in report.get("exponents", {}).items() if e.get(key) is not None}
    if ex:
        out.append(f"Growth exponent from 200 agents up, ≤ {MAX_EXPONENT:g}: {min(ex.values()):.2f}–"
                   f"{max(ex.values()):.2f} ({met(ex, lambda v: v <= MAX_EXPONENT)}).")
    sk = "speedup_vs_reference_cpu" if cpu else "speedup_vs_reference"
    sp = {r["map"]: r[sk] for r in rows if sk in r and r["agents"] == REFERENCE_TARGET_AGENTS}
    if sp:
        eq = all(r["reference_equal"] for r in rows if "reference_equal" in r)
        out.append(f"Speed-up against the per-pair reference at {REFERENCE_TARGET_AGENTS} agents, ≥ "
                   f"{MIN_REFERENCE_SPEEDUP:g}×: {min(sp.values()):.0f}–{max(sp.values()):.0f}× "
                   f"({met(sp, lambda v: v >= MIN_REFERENCE_SPEEDUP)}); results "
                   + ("equal to the reference on every map." if eq else "**not equal** to the reference."))
    return out


def plot(report: dict[str, Any], out: Path) -> Path:
    """Three log-log panels against agents: all criteria (solid) and distance only (dashed) per map with
    the per-pair reference points; the stage breakdown per map (all criteria); time per candidate pair."""
    sys.path.insert(0, str(HERE))
    from plots import Series, loglog_figure

    rows = report["rows"]
    maps = list(dict.fromkeys(r["map"] for r in rows))
    main, stages, per_pair = [], [], []
    for k, loc in enumerate(maps):
        rs = sorted((r for r in rows if r["map"] == loc), key=lambda r: r["agents"])
        n = [r["agents"] for r in rs]
        short = loc.removeprefix("DR_")
        main.append(Series(f"{short}: all", n, [_times(r)["all"] for r in rs], "o-", f"C{k}"))
        main.append(Series(f"{short}: distance only", n, [_times(r)["distance"] for r in rs], "s--", f"C{k}"))
        ref = [(r["agents"], r.get("reference_cpu_s", r["reference_s"])) for r in rs if "reference_s" in r]
        if ref:
            main.append(Series(f"{short}: per-pair reference", [a for a, _ in ref], [b for _, b in ref], "k*", f"C{k}"))
        per_pair.append(Series(short, n, [_times(r)["all"] / max(r["candidate_pairs"], 1) for r in rs], "o-",
                               f"C{k}"))
    first = sorted((r for r in rows if r["map"] == maps[0]), key=lambda r: r["agents"])
    for k, st in enumerate(s for s in STAGES if s != "prepare"):
        stages.append(Series(st, [r["agents"] for r in first], [max(r["stages_all_s"][st], 1e-7) for r in first],
                             ".-", f"C{k}"))
    total = Series("all (total)", [r["agents"] for r in first], [_times(r)["all"] for r in first], "ko-")
    unit = "CPU time" if all("cpu_s" in r for r in rows) else "time"
    return loglog_figure(out, [
        {"series": main, "title": "Clique formation on real maps at density", "xlabel": "agents",
         "ylabel": f"{unit} per call [s]", "anchor": main[0]},
        {"series": [total, *stages], "title": f"All criteria, stages ({maps[0].removeprefix('DR_')})",
         "xlabel": "agents", "ylabel": f"{unit} per call [s]", "anchor": total},
        {"series": per_pair, "title": "All criteria, time per candidate pair", "xlabel": "agents",
         "ylabel": "s per candidate pair", "slopes": (0.0, 1.0), "anchor": per_pair[0]},
    ], width_in=5.5)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes 50 and 200 on one map, one repeat, 3 real scenes each")
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 1000, 3000])
    ap.add_argument("--ref-sizes", type=int, nargs="+", default=[200])
    ap.add_argument("--quality-max", type=int, default=1000,
                    help="largest size also formed with all pairs (quality, Louvain comparison)")
    ap.add_argument("--maps", nargs="+", default=list(MAPS))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("SIMMF_SHARED_DATA", DATA)))
    ap.add_argument("--max-real-scenes", type=int, default=None, help="scenes per real dataset (default all)")
    ap.add_argument("--no-real", action="store_true", help="skip the real scenes")
    ap.add_argument("--stage-clock", choices=("cpu", "wall"), default="cpu",
                    help="clock of the per-stage timings: CPU time of this process (default; on a loaded machine the "
                         "wall time of a stage is mostly waiting for a core) or wall time")
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON path (default benchmarks/results/cliques.json, with --quick benchmarks/results/quick/)")
    a = ap.parse_args(argv)
    if a.quick:
        a.sizes, a.repeats, a.maps, a.max_real_scenes = [50, 200], 1, a.maps[:1], 3
    maps_dir = a.data / "interaction" / "maps"
    if not maps_dir.is_dir():
        print(f"bench_cliques: error: {maps_dir} not found (the density sweep needs the INTERACTION Lanelet2 maps; "
              f"pass --data or set SIMMF_SHARED_DATA)", file=sys.stderr)
        return 2
    if a.out is None:
        a.out = (RESULTS / "quick" if a.quick else RESULTS) / "cliques.json"
    report = run(a)
    report["quick"] = bool(a.quick)
    print(markdown(report))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(a.out)
    png = plot(report, a.out.with_name("cliques_time.png"))
    print(f"wrote {a.out} and {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
