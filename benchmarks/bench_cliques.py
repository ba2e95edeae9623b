"""Speed and memory of the clique former, against the per-pair Python reference.

Usage::

    .venv/bin/python benchmarks/bench_cliques.py [--quick] [--sizes 50 200 1000 3000] [--repeats 5]

Scenes of 50 / 200 / 1,000 / 3,000 agents on the synthetic town (``simmf.sources.synthetic``:
``build_map("town")`` + ``populate_scene``, snapshot at timestep 4, i.e. 2 s into the simulation, so
a few agents may already have left); when that module is not importable a built-in grid town is used
instead (see :func:`grid_town`) and the output says so. Map indices (and the reference's per-map
relations) are built before timing. For every size it measures, per call: the median time of each
configuration (distance only = ScePT, distance + one criterion, all criteria, all criteria with the
greedy split), the per-stage breakdown (medians) of the all-criteria call, peak memory under
``tracemalloc`` (a separate call, since tracing slows Python code), and the per-pair reference at the sizes in
``--ref-sizes`` (default 50 and 200) with the speed-up ratio. Prints a markdown table, writes
``benchmarks/results/cliques.json`` and ``benchmarks/results/cliques_time.png`` (log-log, two panels:
configurations + reference, and the stage breakdown, with linear / quadratic guide lines); ``--quick``
writes to ``benchmarks/results/quick/`` instead, so the committed full-run results stay.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from simmf.cliques import CliqueConfig, CliqueFormer
from simmf.cliques.former import STAGES
from simmf.cliques.reference import reference_form_cliques_from_states
from simmf.maps import Divider, DividerKind, Lane, PolygonElement, VectorMap
from simmf.scene import AgentType

RESULTS = Path(__file__).resolve().parent / "results"

CONFIGS: dict[str, CliqueConfig] = {
    "distance": CliqueConfig.preset("scept"),
    "+direction": CliqueConfig(use_barrier=False, use_lanes=False),
    "+barrier": CliqueConfig(use_direction=False, use_lanes=False),
    "+lanes": CliqueConfig(use_direction=False, use_barrier=False),
    "all": CliqueConfig(),
    "all, greedy split": CliqueConfig(split_method="greedy"),
}


# ---------------------------------------------------------------------------------------- fallback map
def grid_town(blocks: int = 6, block_m: float = 100.0, seed: int = 0) -> VectorMap:
    """A grid town: ``(blocks+1)^2`` four-way intersections ``block_m`` apart, two-way roads with one lane
    per direction, a road divider on every other road (double solid on the rest), curbs and walkways
    on both sides, crosswalks on every intersection approach, and straight / left / right connectors."""
    half = 10.0  # intersection half-size (m)
    off = 1.75  # lane offset from the road axis
    lanes: list[Lane] = []
    divs: list[Divider] = []
    cws: list[PolygonElement] = []
    walks: list[PolygonElement] = []
    n = blocks + 1
    # incoming / outgoing lane ids per intersection and arm: arm 0=E,1=N,2=W,3=S
    inc: dict[tuple[int, int, int], str] = {}
    out: dict[tuple[int, int, int], str] = {}
    dirs = [np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), np.array([0.0, -1.0])]

    def node(i: int, j: int) -> np.ndarray:
        return np.array([i * block_m, j * block_m])

    road_id = 0
    for i in range(n):
        for j in range(n):
            for arm in (0, 1):  # roads going east and north from this node
                ii, jj = (i + 1, j) if arm == 0 else (i, j + 1)
                if ii >= n or jj >= n:
                    continue
                a, b = node(i, j), node(ii, jj)
                d = dirs[arm]
                left = np.array([-d[1], d[0]])
                pa, pb = a + half * d, b - half * d
                fwd = Lane(f"r{road_id}f", np.array([pa - off * left, pb - off * left]), speed_limit=13.9)
                bwd = Lane(f"r{road_id}b", np.array([pb + off * left, pa + off * left]), speed_limit=13.9)
                lanes += [fwd, bwd]
                out[(i, j, arm)] = fwd.lane_id
                inc[(ii, jj, arm + 2)] = fwd.lane_id
                out[(ii, jj, arm + 2)] = bwd.lane_id
                inc[(i, j, arm)] = bwd.lane_id
                kind = DividerKind.ROAD_DIVIDER if (j if arm == 0 else i) % 2 == 0 else DividerKind.DOUBLE_SOLID
                divs.append(Divider(f"r{road_id}m", kind, np.array([pa, pb])))
                for side in (-1.0, 1.0):
                    e0, e1 = pa + side * 2 * off * left, pb + side * 2 * off * left
                    divs.append(Divider(f"r{road_id}c{int(side)}", DividerKind.CURB, np.array([e0, e1])))
                    w0, w1 = pa + side * (2 * off + 3.0) * left, pb + side * (2 * off + 3.0) * left
                    walks.append(PolygonElement(f"r{road_id}w{int(side)}", np.array([e0, e1, w1, w0])))
                for k, (c, sgn) in enumerate(((pa, 1.0), (pb, -1.0))):
                    c0, c1 = c + sgn * 1.0 * d, c + sgn * 4.0 * d
                    ww = 2 * off * left
                    cws.append(PolygonElement(f"r{road_id}x{k}", np.array([c0 - ww, c1 - ww, c1 + ww, c0 + ww])))
                road_id += 1
    # connectors
    succ: dict[str, list[str]] = {ln.lane_id: [] for ln in lanes}
    conn: list[Lane] = []
    for (i, j, arm), lin in inc.items():
        by_id = {ln.lane_id: ln for ln in lanes}
        start = by_id[lin].centerline[-1]
        for turn, oarm in (("s", (arm + 2) % 4), ("l", (arm + 1) % 4), ("r", (arm + 3) % 4)):
            lout = out.get((i, j, oarm))
            if lout is None:
                continue
            end = by_id[lout].centerline[0]
            if turn == "s":
                pts = np.array([start, end])
            else:  # quadratic Bezier through the corner where the two lane directions meet
                d_in = start - by_id[lin].centerline[-2]
                d_out = by_id[lout].centerline[1] - end
                a_b = np.linalg.solve(np.stack([d_in, d_out], axis=1), end - start)
                corner = start + a_b[0] * d_in
                tt = np.linspace(0, 1, 6)[:, None]
                pts = (1 - tt) ** 2 * start + 2 * (1 - tt) * tt * corner + tt**2 * end
            cid = f"x{i}_{j}_{arm}{turn}"
            conn.append(Lane(cid, pts, successors=(lout,), predecessors=(lin,), is_intersection=True))
            succ[lin].append(cid)
    lanes = [Lane(ln.lane_id, ln.centerline, successors=tuple(succ[ln.lane_id]), speed_limit=ln.speed_limit)
             for ln in lanes]
    return VectorMap("grid_town", lanes=tuple(lanes + conn), dividers=tuple(divs), crosswalks=tuple(cws),
                     walkways=tuple(walks), source=f"bench_cliques.grid_town(seed={seed})")


def populate(vmap: VectorMap, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(xy, heading, vel, types)`` for ``n`` agents: 60 % vehicles and 10 % cyclists on lanes, 30 %
    pedestrians on walkways and crosswalks."""
    rng = np.random.default_rng(seed)
    types = rng.choice([0, 1, 2], size=n, p=[0.6, 0.3, 0.1])
    xy = np.zeros((n, 2))
    heading = np.zeros(n)
    speed = np.zeros(n)
    lanes = vmap.lanes
    areas = (*vmap.walkways, *vmap.crosswalks)
    for i in range(n):
        if types[i] == int(AgentType.PEDESTRIAN):
            poly = areas[int(rng.integers(len(areas)))].polygon
            w = rng.dirichlet(np.ones(len(poly)))
            xy[i] = w @ poly
            heading[i] = rng.uniform(-math.pi, math.pi)
            speed[i] = rng.uniform(0.0, 1.8)
        else:
            c = lanes[int(rng.integers(len(lanes)))].centerline
            k = int(rng.integers(len(c) - 1))
            u = rng.random()
            d = c[k + 1] - c[k]
            xy[i] = c[k] + u * d + rng.normal(0, 0.3, 2)
            heading[i] = math.atan2(d[1], d[0]) + rng.normal(0, 0.05)
            speed[i] = rng.uniform(0.0, 14.0) if types[i] == int(AgentType.VEHICLE) else rng.uniform(2.0, 6.0)
    vel = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=1)
    return xy, heading, vel, types.astype(np.int64)


def load_town(n: int, seed: int) -> tuple[VectorMap, tuple[np.ndarray, ...], float, str]:
    """The synthetic town with ``n`` agents, or the built-in grid town as a fallback."""
    try:
        from simmf.sources.synthetic import build_map, populate_scene
    except ImportError as e:  # the synthetic world is not there yet
        blocks = 6 if n <= 1000 else 8
        vmap = grid_town(blocks)
        return vmap, populate(vmap, n, seed), 0.5, f"built-in grid_town({blocks}) (synthetic town not importable: {e})"
    vmap = build_map("town")
    scene = populate_scene(vmap, n, seed)
    t = min(4, scene.num_timesteps - 1)  # 2 s into the simulation: realistic speeds, few agents gone
    st = scene.states[:, t]
    valid = scene.valid[:, t]
    arrays = (st[valid, 0:2].astype(np.float64), st[valid, 2].astype(np.float64), st[valid, 3:5].astype(np.float64),
              scene.types[valid].astype(np.int64))
    return vmap, arrays, float(scene.dt), f"simmf.sources.synthetic town ({len(vmap.lanes)} lanes)"


# ---------------------------------------------------------------------------------------- timing
def time_call(fn: Any, repeats: int) -> tuple[float, list[Any]]:
    """Median wall time (s) of ``repeats`` calls, and every call's result."""
    times = []
    results = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        results.append(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times), results


def peak_memory(fn: Any) -> float:
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def run(sizes: list[int], ref_sizes: list[int], repeats: int, seed: int) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    source = ""
    for n in sizes:
        vmap, (xy, hd, vel, ty), dt, source = load_town(n, seed)
        _ = vmap.index.lane_conflicts, vmap.index.divider_tree, vmap.index.crosswalk_tree  # build indices once
        CliqueFormer(CliqueConfig()).from_states(xy, hd, vel, ty, vmap, dt)  # warm caches
        row: dict[str, Any] = {"agents": int(xy.shape[0]), "time_s": {}, "peak_mib": {}}
        res_all = None
        for name, cfg in CONFIGS.items():
            former = CliqueFormer(cfg)

            def call(former: CliqueFormer = former, args: tuple[Any, ...] = (xy, hd, vel, ty, vmap, dt)) -> Any:
                return former.from_states(*args)

            t, results = time_call(call, repeats)
            row["time_s"][name] = t
            row["peak_mib"][name] = peak_memory(call)
            if name == "all":
                res_all = results[-1]
                row["stages_all_s"] = {k: statistics.median(r.timings[k] for r in results) for k in STAGES}
                row["criteria_all_s"] = statistics.median(
                    sum(v for k, v in r.timings.items() if k != "partition") for r in results)
        assert res_all is not None
        row["edges"] = int(res_all.edges.shape[0])
        row["pruned"] = int(res_all.pruned_pairs.shape[0])
        row["cliques"] = int(res_all.num_cliques)
        row["max_clique"] = int(res_all.clique_sizes().max()) if res_all.num_cliques else 0
        if n in ref_sizes:
            # the reference caches per-map relations (lane conflicts, crosswalk lanes) like the fast path's
            # map index: build them before timing
            reference_form_cliques_from_states(xy[:2], hd[:2], vel[:2], ty[:2], vmap, dt, CliqueConfig())
            t0 = time.perf_counter()
            ref = reference_form_cliques_from_states(xy, hd, vel, ty, vmap, dt, CliqueConfig())
            t_ref = time.perf_counter() - t0
            same = (ref.edges.shape == res_all.edges.shape and bool((ref.edges == res_all.edges).all())
                    and bool(np.allclose(ref.weights, res_all.weights)))
            row["reference_s"] = t_ref
            row["speedup_vs_reference"] = t_ref / row["time_s"]["all"]
            row["reference_equal"] = same
        rows.append(row)
        print(f"[bench_cliques] {row['agents']} agents: all={row['time_s']['all'] * 1e3:.1f} ms", file=sys.stderr)
    return {
        "benchmark": "cliques",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "map": source,
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                    "numpy": np.__version__, "platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
        "repeats": repeats,
        "seed": seed,
        "rows": rows,
    }


def markdown(report: dict[str, Any]) -> str:
    names = list(CONFIGS)
    head = ["agents", *[f"{k} ms" for k in names], "all: criteria / partition ms", "peak MiB (all)",
            "edges", "cliques (max size)", "reference s", "speed-up"]
    lines = [f"Map: {report['map']}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in report["rows"]:
        cells = [str(r["agents"]), *[f"{r['time_s'][k] * 1e3:.1f}" for k in names],
                 f"{r['criteria_all_s'] * 1e3:.1f} / {r['stages_all_s']['partition'] * 1e3:.1f}",
                 f"{r['peak_mib']['all']:.1f}", str(r["edges"]), f"{r['cliques']} ({r['max_clique']})",
                 f"{r['reference_s']:.2f}" if "reference_s" in r else "-",
                 f"{r['speedup_vs_reference']:.0f}x" + ("" if r.get("reference_equal") else " (MISMATCH)")
                 if "reference_s" in r else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Stage breakdown of the all-criteria call (ms):", "",
              "| agents | " + " | ".join(STAGES) + " |", "|" + "---|" * (len(STAGES) + 1)]
    for r in report["rows"]:
        lines.append(f"| {r['agents']} | " + " | ".join(f"{r['stages_all_s'][s] * 1e3:.1f}" for s in STAGES) + " |")
    lines += ["", "Peak memory per configuration (MiB, tracemalloc):", "",
              "| agents | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    for r in report["rows"]:
        lines.append(f"| {r['agents']} | " + " | ".join(f"{r['peak_mib'][k]:.1f}" for k in names) + " |")
    return "\n".join(lines)


def plot(report: dict[str, Any], out: Path) -> Path:
    """Two log-log panels of time per call against agents, with linear / quadratic guide lines through
    the first all-criteria point: left, every configuration (distance only, distance + one criterion,
    all, all with the greedy split) and the per-pair reference; right, the stage breakdown of the
    all-criteria call (one line per stage: the per-criterion cost) and its total."""
    from plots import Series, loglog_figure

    rows = report["rows"]
    n = [r["agents"] for r in rows]
    configs = [Series(k, n, [r["time_s"][k] for r in rows]) for k in CONFIGS]
    ref = [(r["agents"], r["reference_s"]) for r in rows if "reference_s" in r]
    if ref:
        configs.append(Series("per-pair reference (all)", [a for a, _ in ref], [b for _, b in ref], "ks--"))
    anchor = next(s for s in configs if s.label == "all")
    stages = [Series(st, n, [r["stages_all_s"][st] for r in rows], ".-") for st in STAGES]
    total = Series("all (total)", n, [r["time_s"]["all"] for r in rows], "ko-")
    return loglog_figure(out, [
        {"series": configs, "title": "Clique formation, one snapshot: configurations", "xlabel": "agents",
         "ylabel": "time per call [s]", "anchor": anchor},
        {"series": [total, *stages], "title": "All criteria: per-stage breakdown", "xlabel": "agents",
         "ylabel": "time per call [s]", "anchor": total},
    ])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes 50 and 200, one repeat")
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 1000, 3000])
    ap.add_argument("--ref-sizes", type=int, nargs="+", default=[50, 200])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON path (default benchmarks/results/cliques.json, with --quick benchmarks/results/quick/)")
    a = ap.parse_args(argv)
    sizes, repeats = (([50, 200], 1) if a.quick else (a.sizes, a.repeats))
    if a.out is None:
        a.out = (RESULTS / "quick" if a.quick else RESULTS) / "cliques.json"
    report = run(sizes, a.ref_sizes, repeats, a.seed)
    report["quick"] = bool(a.quick)
    md = markdown(report)
    print(md)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(report, indent=2))
    png = plot(report, a.out.with_name("cliques_time.png"))
    print(f"wrote {a.out} and {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
