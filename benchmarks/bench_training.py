"""Training throughput and peak memory of the SIMMF model against the ScePT-like preset, on one CPU
(or a GPU).

Scenes of 16 / 64 / 256 agents on the synthetic ``town`` map (``populate_scene``, long enough for the
samples below; a built-in fallback generator when the synthetic world is not importable). One
training batch is ``--samples`` samples (default: ``data.batch_size`` of the train preset
``--train-config``, 8 for ``synthetic``) of the scene at timesteps ``history_frames - 1``,
``+ sample_stride``, ... (the preset's ``data.sample_stride``), each with all its cliques as targets,
exactly as :class:`simmf.training.data.CliqueSampleDataset` builds them. Per preset (model preset +
clique preset of the same name, ``simmf`` and ``scept``) and repetition it measures:

* batch building: clique formation (:class:`~simmf.cliques.CliqueFormer` ``.form`` per sample) and
  :func:`~simmf.model.batch.build_clique_batch` (rasters, edges, collation), timed separately;
* one optimisation step: ``zero_grad`` + ``SIMMF.loss`` (forward + loss) + ``backward`` + gradient
  clipping (``optim.grad_clip_norm``, as the Lightning trainer does) + ``Adam.step`` (``optim.lr``,
  ``optim.weight_decay``), model in training mode (dropout on).

Presets are interleaved repetition by repetition so machine load affects both alike; medians are
reported, with cliques/s and agents/s (predicted agents) of the step alone and of batch building
plus step (a single-process data loader), and the simmf / scept ratios. Peak memory growth during
one step is measured separately (after the timings; Adam state already allocated) with the RSS
sampler of ``bench_inference`` (CUDA: ``max_memory_allocated``). Weights start untrained; step time
does not depend on their values.

Usage::

    python benchmarks/bench_training.py [--agents 16 64 256] [--samples 8] [--repeats 7] [--threads 1]
                                        [--device cpu] [--train-config synthetic] [--out PATH] [--quick]

Prints a markdown table, writes ``benchmarks/results/training.json`` and ``training_time.png`` beside
it (step and batch-building time vs agents, log-log, with linear / quadratic guide lines).
``--quick`` (16 and 64 agents, 2 samples, 2 repetitions) writes to ``benchmarks/results/quick/``
unless ``--out`` is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench_inference import _mmap_threshold, fallback_scene, peak_memory, timed
from simmf.cliques import CliqueConfig, CliqueFormer
from simmf.model import SIMMF, build_clique_batch, load_model_config
from simmf.model.batch import CliqueBatch
from simmf.scene import Scene
from simmf.training.config import OptimConfig, load_train_config

PRESETS = ("simmf", "scept")
RESULTS = Path(__file__).resolve().parent / "results"


# --------------------------------------------------------------------------------------------- scenes
def sample_times(num_timesteps: int, history_frames: int, horizon_steps: int, stride: int, count: int) -> list[int]:
    """The first ``count`` sample timesteps ``history_frames - 1 + k * stride`` that leave a full
    ``horizon_steps`` future inside ``num_timesteps`` frames."""
    if count < 1 or stride < 1:
        raise ValueError(f"sample_times: count ({count}) and stride ({stride}) must be >= 1")
    ts = [history_frames - 1 + k * stride for k in range(count)]
    ts = [t for t in ts if t + horizon_steps <= num_timesteps - 1]
    if not ts:
        raise ValueError(f"sample_times: a scene of {num_timesteps} frames has no timestep with {history_frames} "
                         f"history frames and {horizon_steps} future steps")
    return ts


def make_scene(n: int, seed: int, num_timesteps: int, dt: float) -> tuple[Scene, str]:
    """A scene of ``n`` agents and ``num_timesteps`` frames ``dt`` s apart on the synthetic town, or the
    fallback grid of ``bench_inference`` (20 frames at 0.5 s) when the synthetic world is missing."""
    try:
        from simmf.sources.synthetic import build_map, populate_scene
    except ImportError:
        return fallback_scene(n, seed), "fallback grid (simmf.sources.synthetic not importable)"
    return (populate_scene(build_map("town"), n, seed, num_timesteps=num_timesteps, dt=dt),
            f"synthetic town (populate_scene, {num_timesteps} frames)")


# --------------------------------------------------------------------------------------------- measuring
@dataclasses.dataclass
class Trainee:
    """One preset's model, optimizer and clique former."""

    preset: str
    model: SIMMF
    optimizer: torch.optim.Optimizer
    former: CliqueFormer
    grad_clip_norm: float
    steps: int = 0


def make_trainees(presets: Sequence[str], optim: OptimConfig, device: torch.device, seed: int = 0) -> list[Trainee]:
    out = []
    for p in presets:
        torch.manual_seed(seed)
        model = SIMMF(load_model_config(p)).to(device).train()
        opt = torch.optim.Adam(model.parameters(), lr=optim.lr, weight_decay=optim.weight_decay)
        out.append(Trainee(p, model, opt, CliqueFormer(CliqueConfig.preset(p)), optim.grad_clip_norm))
    return out


def build_batch(scene: Scene, times: Sequence[int], tr: Trainee) -> tuple[CliqueBatch, float, float, int]:
    """The training batch of ``scene`` at ``times`` for ``tr``: ``(batch, clique formation s,
    build_clique_batch s, cliques formed)``."""
    t0 = time.perf_counter()
    labels = [tr.former.form(scene, t).clique_ids for t in times]
    t1 = time.perf_counter()
    batch = build_clique_batch([(scene, t, lab) for t, lab in zip(times, labels, strict=True)],
                               config=tr.model.config)
    t2 = time.perf_counter()
    formed = sum(int(lab.max()) + 1 if lab.size and lab.max() >= 0 else 0 for lab in labels)
    return batch, t1 - t0, t2 - t1, formed


def train_step(tr: Trainee, batch: CliqueBatch) -> float:
    """One optimisation step on ``batch``; returns the loss (before the update)."""
    tr.optimizer.zero_grad(set_to_none=True)
    out = tr.model.loss(batch, step=tr.steps)
    total = out["total"]
    total.backward()
    if tr.grad_clip_norm:
        torch.nn.utils.clip_grad_norm_(tr.model.parameters(), tr.grad_clip_norm)
    tr.optimizer.step()
    tr.steps += 1
    loss = float(total.detach())
    if not math.isfinite(loss):
        raise FloatingPointError(f"bench_training: preset {tr.preset!r} step {tr.steps} gave a non-finite loss {loss}")
    return loss


def measure_scene(scene: Scene, times: Sequence[int], trainees: Sequence[Trainee], repeats: int,
                  device: torch.device, memory: bool = True) -> list[dict[str, Any]]:
    """Rows (one per trainee) of medians over ``repeats`` interleaved repetitions of batch building
    and one training step on ``scene`` at ``times`` (see the module docstring)."""
    if repeats < 1:
        raise ValueError(f"measure_scene: repeats must be >= 1, got {repeats}")
    names = [tr.preset for tr in trainees]
    if "scept" not in names:
        raise ValueError(f"measure_scene: the ratios need the 'scept' preset among {names}")
    cl: dict[str, list[float]] = {p: [] for p in names}
    bu: dict[str, list[float]] = {p: [] for p in names}
    st: dict[str, list[float]] = {p: [] for p in names}
    last: dict[str, tuple[CliqueBatch, int, float]] = {}
    for tr in trainees:  # warm-up: lane / raster caches, Adam state, allocator
        batch, _, _, _ = build_batch(scene, times, tr)
        train_step(tr, batch.to(device))
    for _ in range(repeats):
        for tr in trainees:
            batch, t_cl, t_bu, formed = build_batch(scene, times, tr)
            batch = batch.to(device)
            box = [0.0]

            def step(tr: Trainee = tr, batch: CliqueBatch = batch, box: list[float] = box) -> None:
                box[0] = train_step(tr, batch)

            st[tr.preset].append(timed(step, device))
            cl[tr.preset].append(t_cl)
            bu[tr.preset].append(t_bu)
            last[tr.preset] = (batch, formed, box[0])
    med_step = {p: statistics.median(st[p]) for p in names}
    med_batch = {p: statistics.median([a + b for a, b in zip(cl[p], bu[p], strict=True)]) for p in names}
    rows = []
    for tr in trainees:
        p = tr.preset
        batch, formed, loss = last[p]
        mem = peak_memory(functools.partial(train_step, tr, batch), device) if memory else None
        cliques = batch.num_cliques
        targets = int((batch.agent_clique >= 0).sum())
        sizes = np.bincount(batch.agent_clique[batch.agent_clique >= 0].cpu().numpy(), minlength=cliques)
        s, b = med_step[p], med_batch[p]
        rows.append({
            "agents": scene.num_agents,
            "preset": p,
            "samples": len(times),
            "timesteps": list(map(int, times)),
            "cliques": cliques,
            "cliques_formed": formed,
            "max_clique": int(sizes.max()) if sizes.size else 0,
            "targets": targets,
            "batch_agents": batch.num_agents,
            "clique_ms": 1e3 * statistics.median(cl[p]),
            "build_ms": 1e3 * statistics.median(bu[p]),
            "batch_ms": 1e3 * b,
            "step_ms": 1e3 * s,
            "step_ms_min": 1e3 * min(st[p]),
            "cliques_per_s": cliques / s,
            "agents_per_s": targets / s,
            "cliques_per_s_with_batch": cliques / (s + b),
            "peak_mib": mem,
            "loss_last": loss,
            "step_ratio_vs_scept": s / med_step["scept"],
            "batch_ratio_vs_scept": b / med_batch["scept"],
        })
    return rows


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(args.threads)
    _mmap_threshold(64 * 2**20)  # heap reuse for the timings (peak_memory switches it per call)
    device = torch.device(args.device)
    tcfg = load_train_config(args.train_config)
    samples = args.samples if args.samples is not None else tcfg.data.batch_size
    stride = tcfg.data.sample_stride
    trainees = make_trainees(PRESETS, tcfg.optim, device, args.seed)
    tm = [tr.model.config.time for tr in trainees]
    if len({(x.dt, x.history_frames, x.horizon_steps) for x in tm}) != 1:
        raise ValueError(f"bench_training: the presets {PRESETS} need one time base, got {tm}")
    hist, hor, dt = tm[0].history_frames, tm[0].horizon_steps, tm[0].dt
    num_timesteps = hist + hor + stride * (samples - 1)
    rows: list[dict[str, Any]] = []
    notes: set[str] = set()
    for n in args.agents:
        scene, source = make_scene(n, args.seed, num_timesteps, dt)
        notes.add(f"scenes: {source}")
        times = sample_times(scene.num_timesteps, hist, hor, stride, samples)
        if len(times) < samples:
            notes.add(f"{n} agents: only {len(times)} of {samples} samples fit the scene's "
                      f"{scene.num_timesteps} frames")
        print(f"[bench_training] {n} agents, samples at t={times} ...", file=sys.stderr, flush=True)
        rows += measure_scene(scene, times, trainees, args.repeats, device)
    return {
        "benchmark": "training",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "rows": rows,
        "notes": sorted(notes),
        "environment": {
            "torch": torch.__version__, "python": platform.python_version(), "device": str(device),
            "threads": args.threads, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "repeats": args.repeats, "seed": args.seed, "train_config": str(args.train_config),
            "samples_per_batch": samples, "sample_stride": stride,
            "optimizer": {"name": "Adam", "lr": tcfg.optim.lr, "weight_decay": tcfg.optim.weight_decay,
                          "grad_clip_norm": tcfg.optim.grad_clip_norm},
            "parameters": {tr.preset: tr.model.parameter_counts()["total"] for tr in trainees},
        },
    }


def markdown(result: dict[str, Any]) -> str:
    from plots import loglog_slope

    lines = [
        "| agents | preset | samples | cliques (max) | targets | batch ms (cliques + build) | step ms | cliques/s | "
        "agents/s | cliques/s incl. batch | peak MiB | step x scept |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        mem = "n/a" if r["peak_mib"] is None else f"{r['peak_mib']:.1f}"
        lines.append(
            f"| {r['agents']} | {r['preset']} | {r['samples']} | {r['cliques']} ({r['max_clique']}) | {r['targets']} | "
            f"{r['batch_ms']:.1f} ({r['clique_ms']:.1f} + {r['build_ms']:.1f}) | {r['step_ms']:.1f} | "
            f"{r['cliques_per_s']:.0f} | {r['agents_per_s']:.0f} | {r['cliques_per_s_with_batch']:.0f} | {mem} | "
            f"{r['step_ratio_vs_scept']:.2f} |"
        )
    env = result["environment"]
    lines.append("")
    lines.append(f"torch {env['torch']}, device {env['device']}, {env['threads']} thread(s), {env['cpu_count']} CPUs, "
                 f"load average at end {env['load_average_at_end']}, median of {env['repeats']} steps; "
                 f"{env['samples_per_batch']} samples per batch (stride {env['sample_stride']}, train preset "
                 f"{env['train_config']!r}); Adam lr {env['optimizer']['lr']}, "
                 f"clip {env['optimizer']['grad_clip_norm']}; "
                 f"parameters {env['parameters']}.")
    for p in sorted({r["preset"] for r in result["rows"]}):
        rs = [r for r in result["rows"] if r["preset"] == p]
        k = loglog_slope([r["agents"] for r in rs], [r["step_ms"] for r in rs])
        if k is not None:
            lines.append(f"- {p}: step time grows as agents^{k:.2f} (log-log slope)")
    lines += [f"- {n}" for n in result["notes"]]
    return "\n".join(lines)


def plot(result: dict[str, Any], out: Path) -> Path:
    """Step time (solid) and batch-building time (dashed, triangles) per preset against agents per scene, log-log,
    with linear / quadratic guide lines through the first simmf step point."""
    from plots import Series, loglog_figure

    rows = result["rows"]
    series = []
    for k, p in enumerate(PRESETS):
        rs = sorted((r for r in rows if r["preset"] == p), key=lambda r: r["agents"])
        if rs:
            n = [r["agents"] for r in rs]
            mk = "o" if p == "simmf" else "s"
            series.append(Series(f"{p}: step (fwd + loss + bwd + Adam)", n, [r["step_ms"] / 1e3 for r in rs],
                                 f"{mk}-", f"C{k}"))
            series.append(Series(f"{p}: batch (cliques + build)", n, [r["batch_ms"] / 1e3 for r in rs],
                                 "^--" if p == "simmf" else "v--", f"C{k}"))
    if not series:
        raise ValueError("bench_training.plot: the result has no rows to plot")
    env = result["environment"]
    return loglog_figure(out, [{"series": series, "anchor": series[0], "xlabel": "agents per scene",
                                "ylabel": "time per training batch [s]",
                                "title": f"Training, {env['samples_per_batch']} samples per batch ({env['device']}, "
                                         f"{env['threads']} thread(s))"}])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--agents", type=int, nargs="+", default=[16, 64, 256], help="agents per scene")
    ap.add_argument("--samples", type=int, default=None,
                    help="samples (timesteps) per batch (default: data.batch_size of --train-config)")
    ap.add_argument("--repeats", type=int, default=7, help="timed steps per preset and size")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--train-config", default="synthetic", help="train preset (optimizer, batch size, stride)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON path (default benchmarks/results/training.json, with --quick benchmarks/results/quick/)")
    ap.add_argument("--quick", action="store_true", help="16 and 64 agents, 2 samples per batch, 2 repetitions")
    args = ap.parse_args(argv)
    if args.quick:
        args.agents, args.samples, args.repeats = [16, 64], 2, 2
    if args.out is None:
        args.out = (RESULTS / "quick" if args.quick else RESULTS) / "training.json"
    result = run(args)
    result["quick"] = bool(args.quick)
    print(markdown(result))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)
    png = plot(result, args.out.with_name("training_time.png"))
    print(f"\nwrote {args.out} and {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
