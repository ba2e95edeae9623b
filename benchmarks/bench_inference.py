"""Inference speed of the SIMMF model against the ScePT-like preset, on one CPU (or a GPU).

Scenes of 16 / 64 / 256 agents on the synthetic ``town`` map (``populate_scene``; a built-in
fallback generator when the synthetic world is not importable), current timestep 7 (8 history
frames). For each scene: clique formation (``simmf.cliques.form_cliques``, preset ``simmf`` for the
SIMMF model and ``scept`` for the baseline; timed separately, skipped with a note when the module is
missing), batch building (rasters + edges), and ``model.predict(batch, N)`` for N = 1 / 5 / 10
modes. Presets are measured interleaved, repetition by repetition, so that machine load affects
both alike; the median over repetitions is reported, plus per-agent latency and the peak memory
growth during the predict call (RSS sampled every millisecond on CPU, with glibc told to map every
allocation of 128 kB or more separately so that freed tensors leave the RSS; ``max_memory_allocated``
on CUDA). Weights are untrained: latency does not depend on their values.

Targets: 64-agent scene, N = 10 below 100 ms; simmf at most 1.5x scept.

**Online latency** (``--online``, on by default): :meth:`simmf.predictor.Predictor.predict` end to end
(cliques + batch + model, N = 10 modes, ``--threads`` threads) on the busiest real snapshot we have, the
Waymo Open Motion scenario of ``<data>/waymo-open-motion`` with the most valid agents (its busiest
timestep with a full history), and on the 256-agent synthetic town scene. The model is warmed up on another
scene first; then the **first call on the new map** (map index, lane and barrier caches, raster tiles
all built inside it) is timed on its own, and the steady state is the median of ``--repeats`` calls,
each split into ``cliques_ms`` / ``batch_ms`` / ``model_ms`` (the predictor's own timings). Targets:
steady state <= 100 ms for ~250 agents, first call <= 300 ms.

Usage::

    python benchmarks/bench_inference.py [--agents 16 64 256] [--modes 1 5 10] [--repeats 15]
                                         [--threads 1] [--device cpu] [--out benchmarks/results/inference.json]
                                         [--quick]

Prints a markdown table and writes the JSON file and ``inference_time.png`` beside it (latency vs
agents, log-log, one line per preset x N, with linear / quadratic guide lines). ``--quick`` writes to
``benchmarks/results/quick/`` unless ``--out`` is given.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import platform
import resource
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from simmf.model import SIMMF, build_clique_batch, load_model_config
from simmf.scene import Scene

PRESETS = ("simmf", "scept")
T_NOW = 7


# --------------------------------------------------------------------------------------------- scenes
def fallback_scene(n: int, seed: int) -> Scene:
    """Agents on a 7 x 7 grid of straight two-lane roads (used when the synthetic world is missing)."""
    from simmf.maps import Lane, VectorMap

    lanes = []
    for k in range(-3, 4):
        lanes.append(Lane(f"h{k}", np.array([[-150.0, 40.0 * k], [150.0, 40.0 * k]])))
        lanes.append(Lane(f"v{k}", np.array([[40.0 * k, -150.0], [40.0 * k, 150.0]])))
    vm = VectorMap("bench-grid", tuple(lanes))
    rng = np.random.default_rng(seed)
    t = np.arange(20) * 0.5
    st = np.zeros((n, 20, 5), dtype=np.float32)
    for i in range(n):
        horiz = rng.random() < 0.5
        road = 40.0 * rng.integers(-3, 4)
        pos = rng.uniform(-100, 100)
        v = rng.uniform(2, 10) * rng.choice([-1, 1])
        p0 = np.array([pos, road]) if horiz else np.array([road, pos])
        vel = np.array([v, 0.0]) if horiz else np.array([0.0, v])
        st[i, :, :2] = p0 + vel * t[:, None]
        st[i, :, 2] = np.arctan2(vel[1], vel[0])
        st[i, :, 3:5] = vel
    types = rng.choice([0, 1, 2], n, p=[0.75, 0.2, 0.05]).tolist()
    return Scene.from_tracks(f"bench-{n}-{seed}", "bench", 0.5, [f"a{i}" for i in range(n)], types, st, map=vm)


def make_scene(n: int, seed: int) -> tuple[Scene, str]:
    try:
        from simmf.sources.synthetic import build_map, populate_scene
    except ImportError:
        return fallback_scene(n, seed), "fallback grid (simmf.sources.synthetic not importable)"
    return populate_scene(build_map("town"), n, seed), "synthetic town (populate_scene)"


def cliques_for(scene: Scene, preset: str) -> tuple[np.ndarray, float | None, str]:
    """Clique labels at ``T_NOW`` and the clique-formation time (s), or a fallback grouping."""
    try:
        from simmf.cliques import form_cliques
        from simmf.cliques.config import CliqueConfig
    except ImportError:
        return greedy_cliques(scene), None, "simmf.cliques not importable: greedy 20 m grouping, not timed"
    cfg = CliqueConfig.preset(preset)
    form_cliques(scene, T_NOW, cfg)  # warm caches (lane index)
    t0 = time.perf_counter()
    res = form_cliques(scene, T_NOW, cfg)
    return np.asarray(res.clique_ids), time.perf_counter() - t0, f"form_cliques preset {preset!r}"


def greedy_cliques(scene: Scene, max_size: int = 4, radius: float = 20.0) -> np.ndarray:
    p = scene.states[:, T_NOW, :2]
    valid = scene.valid[:, T_NOW]
    lab = np.full(scene.num_agents, -1, dtype=np.int64)
    c = 0
    for i in np.flatnonzero(valid):
        if lab[i] >= 0:
            continue
        d = np.linalg.norm(p - p[i], axis=1)
        cand = [j for j in np.argsort(d) if valid[j] and lab[j] < 0 and d[j] < radius][:max_size]
        lab[cand] = c
        c += 1
    return lab


# --------------------------------------------------------------------------------------------- measuring
def _rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _libc() -> Any:
    try:
        import ctypes

        return ctypes.CDLL("libc.so.6")
    except OSError:
        return None


LIBC = _libc()
M_MMAP_THRESHOLD = -3


def _mmap_threshold(nbytes: int) -> None:
    """glibc: allocations of at least ``nbytes`` get their own mapping (returned to the OS when freed)."""
    if LIBC is not None:
        LIBC.mallopt(M_MMAP_THRESHOLD, nbytes)


def peak_memory(fn: Callable[[], Any], device: torch.device) -> float:
    """Peak memory growth (MB) while ``fn`` runs (CPU: resident set size sampled every millisecond,
    after returning freed heap memory to the OS; CUDA: ``max_memory_allocated``)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
        base = torch.cuda.memory_allocated(device)
        fn()
        torch.cuda.synchronize(device)
        return (torch.cuda.max_memory_allocated(device) - base) / 2**20
    _mmap_threshold(128 * 1024)  # RSS now tracks live tensor memory
    if LIBC is not None:
        LIBC.malloc_trim(0)
    base = _rss_bytes()
    peak = [base]
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            peak[0] = max(peak[0], _rss_bytes())
            time.sleep(0.001)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    fn()
    stop.set()
    th.join()
    peak[0] = max(peak[0], _rss_bytes())
    _mmap_threshold(64 * 2**20)  # back to heap reuse for the timings (no page faults per call)
    return (peak[0] - base) / 2**20


def timed(fn: Callable[[], Any], device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter() - t0


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(args.threads)
    _mmap_threshold(64 * 2**20)
    device = torch.device(args.device)
    torch.manual_seed(0)
    models = {p: SIMMF(load_model_config(p)).to(device).eval() for p in PRESETS}
    rows: list[dict[str, Any]] = []
    notes: set[str] = set()
    for n in args.agents:
        scene, source = make_scene(n, args.seed)
        notes.add(f"scenes: {source}")
        per_preset: dict[str, Any] = {}
        for p in PRESETS:
            labels, t_cliques, how = cliques_for(scene, p)
            notes.add(f"cliques: {how}")
            cfg = models[p].config
            build_clique_batch(scene, T_NOW, labels, cfg)  # warm the raster tiles
            builds = []
            for _ in range(max(3, args.repeats // 3)):
                t0 = time.perf_counter()
                batch = build_clique_batch(scene, T_NOW, labels, cfg)
                builds.append(time.perf_counter() - t0)
            sizes = np.bincount(labels[labels >= 0])
            per_preset[p] = {"labels": labels, "batch": batch.to(device), "t_cliques": t_cliques,
                             "t_build": statistics.median(builds), "sizes": sizes}
        for nm in args.modes:
            times: dict[str, list[float]] = {p: [] for p in PRESETS}
            for p in PRESETS:  # warm-up
                models[p].predict(per_preset[p]["batch"], nm)
            for _ in range(args.repeats):
                for p in PRESETS:
                    b = per_preset[p]["batch"]
                    times[p].append(timed(functools.partial(models[p].predict, b, nm), device))
            med = {p: statistics.median(times[p]) for p in PRESETS}
            for p in PRESETS:
                pp = per_preset[p]
                b = pp["batch"]
                targets = int((b.agent_clique >= 0).sum())
                mem = peak_memory(functools.partial(models[p].predict, b, nm), device)
                rows.append({
                    "agents": n,
                    "targets": targets,
                    "batch_agents": b.num_agents,
                    "cliques": b.num_cliques,
                    "max_clique": int(pp["sizes"].max()) if pp["sizes"].size else 0,
                    "modes": nm,
                    "preset": p,
                    "clique_ms": None if pp["t_cliques"] is None else 1e3 * pp["t_cliques"],
                    "build_ms": 1e3 * pp["t_build"],
                    "predict_ms": 1e3 * med[p],
                    "predict_ms_min": 1e3 * min(times[p]),
                    "predict_ms_per_agent": 1e3 * med[p] / max(targets, 1),
                    "peak_mb": mem,
                    "ratio_vs_scept": med[p] / med["scept"],
                })
    return {
        "benchmark": "inference",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "rows": rows,
        "notes": sorted(notes),
        "environment": {
            "torch": torch.__version__, "python": platform.python_version(), "device": str(device),
            "threads": args.threads, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "repeats": args.repeats, "seed": args.seed,
            "parameters": {p: models[p].parameter_counts()["total"] for p in PRESETS},
        },
    }


# --------------------------------------------------------------------------------------------- online
ONLINE_TARGETS_MS = {"steady": 100.0, "first": 300.0}


def _predictor_call(pred: Any, scene: Scene, t: int) -> dict[str, float]:
    t0 = time.perf_counter()
    out = pred.predict(scene, t)
    wall = 1e3 * (time.perf_counter() - t0)
    return {**{k: float(v) for k, v in out.timings.items()}, "total_ms": wall, "agents": float(len(out.agent_ids))}


def model_gflop(pred: Any, scene: Scene, t: int) -> float:
    """Floating-point operations (GFLOP) of the torch work in one ``pred.predict(scene, t)``: matrix
    products, convolutions and the recurrent cells, as counted by ``torch.utils.flop_counter`` (the
    elementwise work is not counted, so this is a lower bound)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        pred.predict(scene, t)
    return counter.get_total_flops() / 1e9


def model_op_shares(pred: Any, scene: Scene, t: int, top: int = 6) -> dict[str, float]:
    """Share of the self CPU time of one ``pred.predict(scene, t)`` per torch operator (``torch.profiler``):
    the ``top`` largest, then ``"other"``; shares sum to 1."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        pred.predict(scene, t)
    self_us = {e.key.removeprefix("aten::"): e.self_cpu_time_total for e in prof.key_averages()}
    total = sum(self_us.values()) or 1.0
    ranked = sorted(self_us.items(), key=lambda kv: -kv[1])
    shares = {k: v / total for k, v in ranked[:top]}
    shares["other"] = 1.0 - sum(shares.values())
    return shares


def gemm_gflops(rows: int = 2048, inner: int = 196, cols: int = 384, repeats: int = 50) -> float:
    """This core's measured float32 matrix-product rate (GFLOP/s) on a GRU-gate-sized product
    ``[rows, inner] x [inner, cols]`` (median of ``repeats``): the best the model's products can run at."""
    a, b = torch.randn(rows, inner), torch.randn(inner, cols)
    for _ in range(5):
        a @ b
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        ts.append(time.perf_counter() - t0)
    return 2.0 * rows * inner * cols / statistics.median(ts) / 1e9


def busiest_t(scene: Scene, history: int) -> int:
    """The timestep with the most valid agents among those with a full history window before them."""
    counts = scene.valid.sum(axis=0)
    t0 = min(history - 1, scene.num_timesteps - 1)
    return t0 + int(np.argmax(counts[t0:]))


def online_latency(args: argparse.Namespace) -> tuple[list[dict[str, Any]], list[str]]:
    """Predictor.predict latency on the busiest real snapshot and on the 256-agent synthetic scene (see the
    module docstring). Returns rows and notes."""
    from simmf.cliques.config import CliqueConfig
    from simmf.predictor import Predictor

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = SIMMF(load_model_config("simmf"))
    pred = Predictor(model, CliqueConfig.preset("simmf"), num_modes=10, device=args.device)
    hist = pred.history_steps
    notes: list[str] = []
    snapshots: list[tuple[str, Callable[[], Scene], Callable[[], Scene]]] = []
    root = args.data / "waymo-open-motion"
    if root.is_dir():
        from simmf.sources.registry import create_source

        def loader(key: str) -> Callable[[], Scene]:
            return lambda: create_source("waymo", root).load_scene(key)  # a fresh map object every time

        src = create_source("waymo", root)
        keys = [k for sp in src.splits() for k in src.scene_keys(sp)]
        peaks = {k: int(src.load_scene(k).valid.sum(axis=0).max()) for k in keys}
        big = max(keys, key=lambda k: peaks[k])
        other = min(keys, key=lambda k: peaks[k])
        snapshots.append((f"waymo {big}", loader(big), loader(other)))
    else:
        notes.append(f"online: {root} not present, no real snapshot")
    snapshots.append(("synthetic town, 256 agents", lambda: make_scene(256, args.seed)[0],
                      lambda: make_scene(16, args.seed + 1)[0]))
    rate = gemm_gflops()
    rows = []
    for name, load, load_warm in snapshots:
        warm = load_warm()
        for _ in range(2):
            pred.predict(warm, busiest_t(warm, hist))  # torch and the model warmed up on another map
        scene = load()
        t = busiest_t(scene, hist)
        first = _predictor_call(pred, scene, t)
        calls = [_predictor_call(pred, scene, t) for _ in range(args.repeats)]
        steady = {k: statistics.median(c[k] for c in calls) for k in calls[0]}
        gflop = model_gflop(pred, scene, t)
        ops = model_op_shares(pred, scene, t)
        rows.append({"snapshot": name, "tracks": scene.num_agents, "t": t, "agents": int(first["agents"]),
                     "modes": 10, "first_call": first, "steady": steady,
                     "steady_min_total_ms": min(c["total_ms"] for c in calls), "model_gflop": gflop,
                     "gemm_gflops": rate, "model_floor_ms": 1e3 * gflop / rate, "op_shares": ops})
        print(f"[bench_inference] online {name}: {int(first['agents'])} agents, first {first['total_ms']:.1f} ms, "
              f"steady {steady['total_ms']:.1f} ms", file=sys.stderr, flush=True)
    return rows, notes


def online_markdown(result: dict[str, Any]) -> str:
    rows = result.get("online", [])
    if not rows:
        return ""
    lines = ["Online latency, `Predictor.predict` end to end (N = 10 modes, "
             f"{result['environment']['threads']} thread(s); steady state: median of {result['environment']['repeats']}"
             " calls; first call: the first call on a new map, after a warm-up on another map):", "",
             "| snapshot | tracks | agents predicted | call | cliques ms | batch ms | model ms | total ms "
             "| target ms |",
             "|---|---|---|---|---|---|---|---|---|"]
    floors = []
    for r in rows:
        if "model_gflop" in r:
            floors.append(f"{r['snapshot']}: {r['model_gflop']:.2f} GFLOP per call, at least "
                          f"{r['model_floor_ms']:.0f} ms at {r['gemm_gflops']:.0f} GFLOP/s")
        for call, key, tgt in (("first call, new map", "first_call", ONLINE_TARGETS_MS["first"]),
                               ("steady state", "steady", ONLINE_TARGETS_MS["steady"])):
            c = r[key]
            lines.append(f"| {r['snapshot']} (t={r['t']}) | {r['tracks']} | {r['agents']} | {call} | "
                         f"{c['cliques_ms']:.1f} | {c['batch_ms']:.1f} | {c['model_ms']:.1f} | {c['total_ms']:.1f} | "
                         f"{tgt:g} |")
    profiles = [f"{r['snapshot']}: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["op_shares"].items())
                for r in rows if "op_shares" in r]
    if floors:
        lines += ["", "Model floor (matrix products, convolutions and recurrent cells counted by "
                  "`torch.utils.flop_counter`, at this core's measured float32 matrix-product rate): "
                  + "; ".join(floors) + "."]
    if profiles:
        lines += ["", "Where the model's CPU time goes (share of the torch operators' self CPU time, `torch.profiler`, "
                  "one call; `addmm`/`mm` are the matrix products): " + "; ".join(profiles) + "."]
    return "\n".join(lines)


def markdown(result: dict[str, Any]) -> str:
    lines = [
        "| agents | preset | targets | cliques (max) | N | cliques ms | build ms | predict ms | ms / agent | "
        "peak MB | x scept |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        cl = "n/a" if r["clique_ms"] is None else f"{r['clique_ms']:.1f}"
        lines.append(
            f"| {r['agents']} | {r['preset']} | {r['targets']} | {r['cliques']} ({r['max_clique']}) | {r['modes']} | "
            f"{cl} | {r['build_ms']:.1f} | {r['predict_ms']:.1f} | {r['predict_ms_per_agent']:.2f} | "
            f"{r['peak_mb']:.1f} | {r['ratio_vs_scept']:.2f} |"
        )
    env = result["environment"]
    lines.append("")
    lines.append(f"torch {env['torch']}, device {env['device']}, {env['threads']} thread(s), "
                 f"{env['cpu_count']} CPUs, load average at end {env['load_average_at_end']}, "
                 f"median of {env['repeats']} runs; parameters {env['parameters']}.")
    lines += [f"- {n}" for n in result["notes"]]
    if result.get("online"):
        lines += ["", online_markdown(result)]
    target = [r for r in result["rows"] if r["agents"] == 64 and r["modes"] == 10]
    for r in target:
        if r["preset"] == "simmf":
            ok_t = r["predict_ms"] < 100.0
            ok_r = r["ratio_vs_scept"] <= 1.5
            lines.append(f"- target 64 agents, N=10, simmf predict < 100 ms: {r['predict_ms']:.1f} ms "
                         f"({'met' if ok_t else 'NOT met'}); simmf <= 1.5x scept: {r['ratio_vs_scept']:.2f}x "
                         f"({'met' if ok_r else 'NOT met'})")
    return "\n".join(lines)


def plot(result: dict[str, Any], out: Path) -> Path:
    """Predict latency (median, s) against agents per scene on log-log axes, one line per preset x N
    (solid: simmf, dashed: scept; one colour per N), with linear / quadratic guide lines through the
    first simmf point."""
    from plots import Series, loglog_figure

    rows = result["rows"]
    series = []
    for p in PRESETS:
        for k, nm in enumerate(sorted({r["modes"] for r in rows})):
            pts = sorted((r["agents"], r["predict_ms"] / 1e3) for r in rows if r["preset"] == p and r["modes"] == nm)
            if pts:
                series.append(Series(f"{p}, N={nm}", [a for a, _ in pts], [b for _, b in pts],
                                     "o-" if p == "simmf" else "s--", f"C{k}"))
    if not series:
        raise ValueError("bench_inference.plot: the result has no rows to plot")
    return loglog_figure(out, [{"series": series, "title": f"Inference latency ({result['environment']['device']}, "
                                f"{result['environment']['threads']} thread(s))", "xlabel": "agents per scene",
                                "ylabel": "predict time per scene [s]", "anchor": series[0]}])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--agents", type=int, nargs="+", default=[16, 64, 256])
    ap.add_argument("--modes", type=int, nargs="+", default=[1, 5, 10])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON path (default benchmarks/results/inference.json; --quick: benchmarks/results/quick/)")
    ap.add_argument("--quick", action="store_true", help="16 and 64 agents, N = 1 and 10, 5 repetitions")
    ap.add_argument("--no-online", dest="online", action="store_false", help="skip the Predictor latency section")
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "SIMMF_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")),
        help="real data folder (for the online section's Waymo snapshot)")
    args = ap.parse_args(argv)
    if args.quick:
        args.agents, args.modes, args.repeats = [16, 64], [1, 10], 5
    if args.out is None:
        results = Path(__file__).resolve().parent / "results"
        args.out = (results / "quick" if args.quick else results) / "inference.json"
    result = run(args)
    if args.online:
        result["online"], notes = online_latency(args)
        result["notes"] = sorted({*result["notes"], *notes})
        result["online_targets_ms"] = ONLINE_TARGETS_MS
    result["quick"] = bool(args.quick)
    text = markdown(result)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)
    png = plot(result, args.out.with_name("inference_time.png"))
    print(f"\nwrote {args.out} and {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
