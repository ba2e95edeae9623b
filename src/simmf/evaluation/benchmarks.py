"""Results on real data next to published numbers, one command per benchmark (``simmf benchmark ...``).

ETH/UCY protocol (Social-GAN / Trajectron++): leave-one-out over eth, hotel, univ, zara1, zara2;
dt 0.4 s, 8 observed and 12 predicted frames; every agent window with all 8 observed and 12 future
frames is scored (the Social-GAN count: 2,356 windows on zara1); best-of-20 minADE / minFDE in metres.
Velocities come from past positions only (backward differences in the adapter), so there is no
central-difference leak (Trajectron++ issue #53).

INTERACTION and nuScenes-mini (:func:`run_dataset_benchmark`, specs in :data:`DATASET_BENCHMARKS`):
preprocess with the stated protocol, train every ablation variant on the same data and budget,
evaluate them next to the kinematic baselines on the held-out split, and write the headline table
(FDE@1/2/3 s best of 3, minADE_6 / minFDE_6, mAC_6, collision rate) plus the ablation tables.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import platform
import time
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from simmf.cliques.config import CliqueConfig
from simmf.evaluation.ablation import (
    VARIANTS,
    ablation_records,
    ablation_tables,
    check_only_seed,
    run_seeded_ablation,
    variant_config,
)
from simmf.evaluation.evaluator import evaluate, merge_per_n, per_n_name
from simmf.evaluation.forecasters import Forecaster, KinematicForecaster, ModelForecaster
from simmf.evaluation.report import fmt, markdown_table, plot_grouped_bars, write_json, write_report
from simmf.scene.cache import atomic_write_bytes
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.checkpoint import load_checkpoint
from simmf.training.train import train

if TYPE_CHECKING:
    from simmf.evaluation.results import Record
    from simmf.model.simmf import SIMMF
    from simmf.training.config import TrainConfig

#: The N of the best-of-N metrics in the INTERACTION / nuScenes-mini benchmarks (6: the AV2 / INTERACTION K).
NUM_SAMPLES_BENCH: tuple[int, ...] = (1, 3, 5, 6, 10)

ETH_UCY_SCENES: tuple[str, ...] = ("eth", "hotel", "univ", "zara1", "zara2")

#: Published best-of-20 minADE / minFDE (m) on the five leave-one-out splits.
ETH_UCY_PUBLISHED: dict[str, dict[str, tuple[float, float]]] = {
    "Social-GAN (20VP-20), Gupta et al. 2018": {
        "eth": (0.81, 1.52), "hotel": (0.72, 1.61), "univ": (0.60, 1.26), "zara1": (0.34, 0.69), "zara2": (0.42, 0.84)},
    "Trajectron++ as published, Salzmann et al. 2020": {
        "eth": (0.39, 0.83), "hotel": (0.12, 0.21), "univ": (0.20, 0.44), "zara1": (0.15, 0.33), "zara2": (0.11, 0.25)},
    "Trajectron++ after the velocity-leak fix (its issue #53)": {
        "eth": (0.67, 1.18), "hotel": (0.18, 0.28), "univ": (0.30, 0.54), "zara1": (0.25, 0.41), "zara2": (0.18, 0.32)},
}


def _avg(vals: Sequence[float]) -> float:
    return sum(vals) / len(vals) if vals else float("nan")


def names_of(per_scene: dict[str, dict[str, Any]]) -> list[str]:
    """The forecaster names of a per-scene result dict (those of its first scene)."""
    return list(next(iter(per_scene.values()))["results"]) if per_scene else []


def _method_runs(per_scene: dict[str, dict[str, Any]]) -> dict[str, list[str]]:
    """Forecaster names grouped by method: ``{"simmf": ["simmf#s0", "simmf#s1"], "cv": ["cv"]}`` (seeds)."""
    out: dict[str, list[str]] = {}
    for n in names_of(per_scene):
        out.setdefault(n.split("#")[0], []).append(n)
    return out


def _origin(method: str, external: Collection[str]) -> str:
    """Where a method's predictions come from, for table labels: this repo's models, or another code's files."""
    return "external predictions" if method in external else "this repo"


def eth_ucy_table(per_scene: dict[str, dict[str, Any]], scenes: Sequence[str], seeds: int = 1,
                  external: Collection[str] = ()) -> str:
    """Markdown: ours (per scene and the average over the scenes run; mean over seeds) beside the
    published rows; methods named in ``external`` (replayed predictions of other code) are labelled so."""
    header = ["method", *scenes, "average"]
    rows: list[list[Any]] = []
    for n, runs in _method_runs(per_scene).items():
        ade = [_avg([per_scene[s]["results"][r]["min_ade_20"] for r in runs]) for s in scenes if s in per_scene]
        fde = [_avg([per_scene[s]["results"][r]["min_fde_20"] for r in runs]) for s in scenes if s in per_scene]
        cells = [f"{fmt(a)}/{fmt(f)}" for a, f in zip(ade, fde, strict=True)]
        label = f"**{n}** ({_origin(n, external)}{f', mean of {len(runs)} seeds' if len(runs) > 1 else ''})"
        rows.append([label, *cells, f"{fmt(_avg(ade))}/{fmt(_avg(fde))}"])
    for name, vals in ETH_UCY_PUBLISHED.items():
        ade = [vals[s][0] for s in scenes]
        fde = [vals[s][1] for s in scenes]
        rows.append([name, *[f"{a:.2f}/{f:.2f}" for a, f in zip(ade, fde, strict=True)],
                     f"{_avg(ade):.2f}/{_avg(fde):.2f}"])
    return markdown_table(rows, header)


#: The original ScePT (NVlabs/ScePT, unmodified, its config/clique_ped_config.json) trained on this project's
#: 2-core machine type for 7 epochs (1,274 iterations of 256 cliques, 39 min) and scored with criterion 1
#: (full 8-frame history and 12-step future), standard minADE / minFDE over its joint clique modes
#: (measurement reported in this project's ScePT-baseline issue). ``{split: {N: (minADE, minFDE)}}``.
SCEPT_ORIGINAL_ETH_UCY: dict[str, dict[int, tuple[float, float]]] = {
    "zara1": {1: (0.661, 1.421), 5: (0.281, 0.565), 20: (0.247, 0.482)},
    "eth": {1: (1.118, 2.315), 5: (0.625, 1.152), 20: (0.590, 1.042)},
}
SCEPT_ORIGINAL_SCORED_AGENTS: dict[str, int] = {"zara1": 2356, "eth": 364}

#: best-of-N values scored by the ETH/UCY benchmark (N = 20 is the protocol's headline).
ETH_UCY_NUM_SAMPLES: tuple[int, ...] = (1, 5, 20)
#: the best-of-N decoded on their own with ``decode_per_n`` (best of 20 is read from the 20-mode decode)
_PER_N: tuple[int, ...] = (1, 5)


def _threads() -> int:
    import torch

    return int(os.environ.get("OMP_NUM_THREADS") or torch.get_num_threads())


def _budget_spent(steps: int, epochs: int, max_steps: int, max_epochs: int) -> bool:
    """Whether a checkpoint at ``steps`` / ``epochs`` ends the budget (``max_steps`` > 0 wins, as in Lightning)."""
    return steps >= max_steps if max_steps > 0 else epochs >= max_epochs


def _train_or_reuse(cfg: Any, reuse: bool) -> tuple[Path, dict[str, Any]]:
    """Train ``cfg`` (recording steps / epochs / wall time / threads in ``<out_dir>/train_result.json``), or
    with ``reuse`` take the finished run already in ``cfg.out_dir`` (a run killed part-way resumes to the full
    budget instead of being scored as it stands). Returns (checkpoint, training record).

    The checkpoint is ``last.ckpt``, the end of the step budget: with annealed loss weights (KL weight
    0 -> 100) the validation loss of different steps is not comparable, so it cannot pick a "best" one."""
    import json

    out_dir = Path(cfg.out_dir)
    record_path = out_dir / "train_result.json"
    last = out_dir / "checkpoints" / "last.ckpt"
    if reuse and last.is_file():
        if record_path.is_file():
            return last, json.loads(record_path.read_text()) | {"reused": True}
        # trained by `simmf train` directly, or a run killed part-way: steps / epochs from the checkpoint
        from simmf.training.checkpoint import read_checkpoint

        ck = read_checkpoint(last)
        steps, epochs = int(ck.get("global_step", -1)), int(ck.get("epoch", -1)) + 1
        if _budget_spent(steps, epochs, cfg.trainer.max_steps, cfg.trainer.max_epochs):
            return last, {"steps": steps, "epochs": epochs, "wall_time_s": _log_wall_time(out_dir),
                          "threads": None, "reused": True}
        # a killed run: train() resumes it from last.ckpt up to the full budget
    res = train(cfg)
    record = {"steps": res.steps, "epochs": res.epochs, "wall_time_s": res.wall_time_s, "threads": _threads(),
              "batch_size": res.batch_size}
    write_json(record_path, record)
    return res.last_checkpoint, record


def _log_wall_time(out_dir: Path) -> float:
    """Wall time of a finished run from its files: first config write to the last checkpoint write."""
    cfg, last = out_dir / "config.yaml", out_dir / "checkpoints" / "last.ckpt"
    return last.stat().st_mtime - cfg.stat().st_mtime if cfg.is_file() and last.is_file() else float("nan")


def _step_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``checkpoints/step-<N>.ckpt`` of a run, by step."""
    out = []
    for p in (run_dir / "checkpoints").glob("step-*.ckpt"):
        try:
            out.append((int(p.stem.split("-", 1)[1]), p))
        except ValueError:
            continue
    return sorted(out)


def run_eth_ucy(root: str | Path, out: str | Path, scenes: Sequence[str] = ETH_UCY_SCENES,
                variants: Sequence[str] = ("simmf", "scept"), overrides: Sequence[str] = (),
                train_preset: str = "eth_ucy", progress: bool = True,
                max_eval_samples: int | None = None, per_agent_modes: bool = True,
                reuse_checkpoints: bool = False, seeds: int = 1, learning_curve: bool = False,
                results: str | Path | None = None, command: str = "", mode_selection: str | None = None,
                selection_pool: int | None = None, decode_per_n: bool = False,
                only_seed: int | None = None, external: Sequence[tuple[str, Path]] = ()) -> dict[str, Any]:
    """Preprocess, train every variant with ``seeds`` seeds (0 .. seeds-1; the same data and number of
    optimisation steps for all), evaluate best of 1 / 5 / 20 for each leave-one-out scene; write
    ``out/eth_ucy.md`` / ``eth_ucy.json``, a full report per scene and, with ``results``, one record per
    number (mean ± std over seeds) merged into that results file (:mod:`simmf.evaluation.results`).

    ``per_agent_modes`` also scores each trained model with cliques of one agent at inference
    (``<variant>_per_agent``: 20 modes per agent, still with scene-wide attention) next to the joint
    clique modes; the protocol's per-agent best-of-20 favours such marginal samples. ``reuse_checkpoints``
    evaluates finished runs found under ``out/train/<scene>/<variant>/seed<k>`` instead of training again.
    ``learning_curve`` also scores seed 0's kept step checkpoints (joint modes) for metric-vs-steps curves.
    ``max_eval_samples`` (a random subset of test timesteps) is for smoke tests only. ``only_seed=k`` trains
    (or, with ``reuse_checkpoints``, keeps) seed ``k`` of ``seeds`` for every scene and variant and evaluates
    nothing: seeds as parallel processes, then one call with ``reuse_checkpoints`` scores them all.

    Inference switches (no retraining; see :meth:`SIMMF.with_mode_selection`): ``mode_selection``
    (``"hamming"``, ScePT's rule, ``"coverage"``, ``"prefix"``, ``"endpoints"`` or ``"medoids"``) and ``selection_pool``
    (candidates scanned) override the checkpoints' ``latent.eval_selection`` / ``eval_pool``; ``decode_per_n``
    decodes ``N`` joint modes for each best-of-``N`` with ``N`` = 1 and 5 (ScePT's evaluation repeats its run
    per ``N``) instead of ranking the 20 decoded modes by probability and keeping the first ``N`` (best of 20
    is read from the 20-mode decode either way). The ``"endpoints"`` and ``"medoids"`` rules need it: their best
    of ``N`` is the first ``N`` picks, not the ``N`` most probable of 20.

    ``external`` adds ``(name, predictions file)`` pairs: predictions made by other code (e.g. the original
    ScePT), replayed by :class:`~simmf.evaluation.external.ExternalForecaster` and scored on the same agents
    with the same metrics (records with ``modes: "joint"`` and no training fields; names ``<method>#s<k>`` are
    seeds of one method, one record each with their mean ± std); with ``decode_per_n`` their
    best of N is the first N modes in the file's order (``ExternalForecaster(first=N)``)."""
    from simmf.evaluation.external import ExternalForecaster
    from simmf.evaluation.results import from_seeds, merge_records
    from simmf.sources.preprocess import preprocess

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    check_only_seed(seeds, only_seed)
    inference = _Inference(mode_selection, selection_pool, decode_per_n)
    ext_runs: dict[str, list[str]] = {}  # "name#s<k>" externals are seeds of one method, as the variants'
    for name, _ in external:
        ext_runs.setdefault(name.split("#")[0], []).append(name)
    out = Path(out)
    per_scene: dict[str, dict[str, Any]] = {}
    timing: dict[str, dict[str, float]] = {}
    records: list[Record] = []
    curves: dict[str, dict[str, list[tuple[int, dict[str, float]]]]] = {}
    date = datetime.date.today().isoformat()
    for scene in scenes:
        if scene not in ETH_UCY_SCENES:
            raise ValueError(f"unknown ETH/UCY scene {scene!r}; expected one of {list(ETH_UCY_SCENES)}")
        cache = out / "cache" / scene
        preprocess("eth_ucy", root, cache, progress=progress, test_scene=scene)
        ds = DatasetDir(cache)
        fcs: list[Forecaster] = []
        timing[scene] = {}
        training: dict[str, dict[str, Any]] = {}
        if only_seed is not None:  # train this seed only; the collecting call evaluates
            for v in variants:
                cfg = variant_config(v, train_preset, [*overrides, f"trainer.seed={only_seed}"], cache,
                                     out / "train" / scene / v / f"seed{only_seed}")
                timing[scene][f"{v}#s{only_seed}"] = _train_or_reuse(cfg, reuse_checkpoints)[1]["wall_time_s"]
            continue
        hist = horizon = 0
        for v in variants:
            clique_preset = VARIANTS[v][1]
            for k in range(seeds):
                cfg = variant_config(v, train_preset, [*overrides, f"trainer.seed={k}"], cache,
                                     out / "train" / scene / v / f"seed{k}")
                ckpt, training[f"{v}#s{k}"] = _train_or_reuse(cfg, reuse_checkpoints)
                timing[scene][f"{v}#s{k}"] = training[f"{v}#s{k}"]["wall_time_s"]
                model, _ = load_checkpoint(ckpt)
                hist, horizon = model.config.time.history_frames, model.config.time.horizon_steps
                joint = CliqueConfig.preset(clique_preset, **cfg.clique_overrides)
                fcs.extend(_joint_forecasters(model, joint, f"{v}#s{k}", inference))
                if per_agent_modes:
                    solo = CliqueConfig.preset(clique_preset, **(cfg.clique_overrides | {"max_clique_size": 1}))
                    fcs.append(ModelForecaster(model, solo, 20, f"{v}_per_agent#s{k}"))
        for name, path in external:
            fcs.append(ExternalForecaster(path, name, horizon or 12))
            if inference.decode_per_n:  # the producer's own N-mode output: its first N modes
                fcs.extend(ExternalForecaster(path, per_n_name(name, n), horizon or 12, first=n) for n in _PER_N)
        fcs.append(KinematicForecaster("cv", horizon or 12, hist or 8))
        ev = evaluate(fcs, ds, "test", hist or 8, horizon or 12, stride=1, max_samples=max_eval_samples,
                      full_history=True, num_samples=ETH_UCY_NUM_SAMPLES, progress=progress, keep_samples=2)
        _merge_per_n(ev["results"], inference)
        ev["training_seconds"] = timing[scene]
        ev["training"] = training
        write_report(ev, out / scene, ds, title=f"ETH/UCY {scene} (leave-one-out)")
        per_scene[scene] = {k: v for k, v in ev.items() if k != "examples"}
        n_agents = int(ev["protocol"]["scored_agents"])
        cv = fcs[-1].name
        single = {**ext_runs, cv: [cv]}
        for name in [*variants, *([f"{v}_per_agent" for v in variants] if per_agent_modes else []), *single]:
            base = name.removesuffix("_per_agent")
            runs = [f"{name}#s{k}" for k in range(seeds)] if name not in single else single[name]
            tr = [training.get(f"{base}#s{k}", {}) for k in range(seeds)] if name not in single else []
            fields = dict(benchmark="eth_ucy", split=scene, method=base,
                          modes="per_agent" if name.endswith("_per_agent") else ("single" if name == cv
                                                                                 else "joint"),
                          scored_agents=n_agents, train_steps=int(tr[0]["steps"]) if tr else None,
                          train_wall_s=_mean_or_none([t.get("wall_time_s") for t in tr]),
                          threads=tr[0].get("threads") if tr else None, date=date, command=command)
            for n in ETH_UCY_NUM_SAMPLES:
                for metric in (f"min_ade_{n}", f"min_fde_{n}"):
                    records.append(from_seeds([ev["results"][r][metric] for r in runs], metric=metric, **fields))
        if learning_curve:
            curves[scene] = {}
            for v in variants:
                run_dir = out / "train" / scene / v / "seed0"
                steps = _step_checkpoints(run_dir)
                if not steps:
                    continue
                cfg = variant_config(v, train_preset, [*overrides, "trainer.seed=0"], cache, run_dir)
                curves[scene][v] = _learning_curve(v, cfg, steps, ds, hist or 8, horizon or 12, max_eval_samples,
                                                   progress, inference)
                records.extend(_curve_records(curves[scene][v], scene, v, n_agents, date, command))
    if only_seed is not None:
        rows = [[sc, name, round(w, 1)] for sc, t in timing.items() for name, w in t.items()]
        return {"per_scene": {}, "training_seconds": timing,
                "markdown": f"# ETH/UCY, training seed {only_seed} only (evaluate with --reuse-checkpoints)\n\n"
                + markdown_table(rows, ["scene", "run", "training wall time (s)"])}
    if len(per_scene) > 1:  # averages over the splits run, as their own records
        records.extend(_split_average_records(records, len(per_scene), date, command))
    if results is not None:
        merge_records(results, records)
    table = eth_ucy_table(per_scene, [s for s in scenes], seeds, external=set(ext_runs))
    meta = {"date": date, "machine": _machine(), "training_seconds": timing, "command": command}
    windows = {s: per_scene[s]["protocol"]["scored_agents"] for s in per_scene}
    md = "\n".join([
        "# ETH/UCY leave-one-out (best of 20 minADE/minFDE, m)", "",
        f"Run {meta['date']} on {meta['machine']}; scored windows per test scene: {windows}; seeds: {seeds}.", "",
        "Protocol: dt 0.4 s, 8 observed / 12 predicted frames, every window with all 20 frames, velocities from",
        "past positions only. Published rows are quoted from their papers (not re-run here).", "", table, ""])
    out.mkdir(parents=True, exist_ok=True)
    bars: dict[str, dict[str, float]] = {
        f"{n} ({_origin(n, ext_runs)})": {s: _avg([per_scene[s]["results"][r]["min_fde_20"] for r in runs])
                                          for s in per_scene}
        for n, runs in _method_runs(per_scene).items()}
    bars |= {name.split(",")[0]: {s: vals[s][1] for s in per_scene} for name, vals in ETH_UCY_PUBLISHED.items()}
    plot_grouped_bars(bars, out / "eth_ucy_fde.png", "minFDE_20 [m]", "ETH/UCY leave-one-out, best of 20")
    md += "\n![eth_ucy_fde](eth_ucy_fde.png)\n"
    if curves:
        plot_learning_curves(curves, out / "eth_ucy_learning_curve.png")
        md += "\n![learning curve](eth_ucy_learning_curve.png)\n"
    atomic_write_bytes(out / "eth_ucy.md", lambda f: f.write(md.encode()))
    write_json(out / "eth_ucy.json", {"per_scene": per_scene, "meta": meta, "curves": curves})
    return {"per_scene": per_scene, "markdown": md, "records": records, "curves": curves}


@dataclasses.dataclass(frozen=True)
class _Inference:
    """The eth-ucy benchmark's inference switches (see :func:`run_eth_ucy`)."""

    mode_selection: str | None = None
    selection_pool: int | None = None
    decode_per_n: bool = False


def _joint_forecasters(model: SIMMF, joint: CliqueConfig, name: str, inf: _Inference) -> list[Forecaster]:
    """The joint-mode forecasters of one checkpoint: 20 modes (``name``), and with ``decode_per_n`` one more
    per :data:`_PER_N` (``name/N``), after the inference switches are applied to ``model``."""
    if inf.mode_selection is not None or inf.selection_pool is not None:
        model.with_mode_selection(inf.mode_selection or model.config.latent.eval_selection, inf.selection_pool)
    fcs: list[Forecaster] = [ModelForecaster(model, joint, 20, name)]
    if inf.decode_per_n:
        fcs.extend(ModelForecaster(model, joint, n, per_n_name(name, n)) for n in _PER_N)
    return fcs


def _merge_per_n(results: dict[str, dict[str, Any]], inf: _Inference) -> None:
    """With ``decode_per_n``: each main forecaster's best-of-N metrics taken from its own N-mode decode (whose
    results entry is then dropped), so that every later step reads one entry per forecaster."""
    if inf.decode_per_n:
        merge_per_n(results)


def _learning_curve(v: str, cfg: TrainConfig, steps: Sequence[tuple[int, Path]], ds: DatasetDir, hist: int,
                    horizon: int, max_eval_samples: int | None, progress: bool,
                    inference: _Inference = _Inference()) -> list[tuple[int, dict[str, Any]]]:
    """``[(step, results)]``: variant ``v``'s kept step checkpoints evaluated with joint modes (best of 20)."""
    joint = CliqueConfig.preset(VARIANTS[v][1], **cfg.clique_overrides)
    cfcs = [f for st, p in steps for f in _joint_forecasters(load_checkpoint(p)[0], joint, f"{v}@{st}", inference)]
    cev = evaluate(cfcs, ds, "test", hist, horizon, stride=1, max_samples=max_eval_samples, full_history=True,
                   num_samples=ETH_UCY_NUM_SAMPLES, progress=progress)
    _merge_per_n(cev["results"], inference)
    return [(st, cev["results"][f"{v}@{st}"]) for st, _ in steps]


def _curve_records(curve: Sequence[tuple[int, dict[str, Any]]], scene: str, v: str, n_agents: int, date: str,
                   command: str) -> list[Record]:
    """One learning-curve record (``curve=True``) per step and best-of-N minADE / minFDE."""
    from simmf.evaluation.results import from_seeds

    return [from_seeds([res[metric]], benchmark="eth_ucy", split=scene, method=v, modes="joint", metric=metric,
                       scored_agents=n_agents, train_steps=st, train_wall_s=None, threads=None, date=date,
                       command=command, curve=True)
            for st, res in curve for n in ETH_UCY_NUM_SAMPLES for metric in (f"min_ade_{n}", f"min_fde_{n}")]


def _split_average_records(records: Sequence[Record], n_splits: int, date: str, command: str) -> list[Record]:
    """Per (method, modes, metric) present in all ``n_splits`` splits: the average over the splits, per seed."""
    from simmf.evaluation.results import from_seeds

    out: list[Record] = []
    for key in {(r.method, r.modes, r.metric) for r in records if not r.curve}:
        rs = [r for r in records if (r.method, r.modes, r.metric) == key and not r.curve]
        if len(rs) != n_splits:
            continue
        per_seed = [_avg([r.seeds[i] for r in rs]) for i in range(min(len(r.seeds) for r in rs))]
        out.append(from_seeds(per_seed, benchmark="eth_ucy", split="average", method=key[0], modes=key[1],
                              metric=key[2], scored_agents=sum(r.scored_agents for r in rs),
                              train_steps=rs[0].train_steps, train_wall_s=None, threads=rs[0].threads,
                              date=date, command=command))
    return out


def _mean_or_none(vals: Sequence[Any]) -> float | None:
    xs = [float(v) for v in vals if v is not None]
    return _avg(xs) if xs else None


def plot_learning_curves(curves: dict[str, dict[str, list[tuple[int, dict[str, float]]]]], out: Path) -> Path:
    """minADE / minFDE (best of 5 and 20, joint modes) against optimisation steps, one panel per split,
    with the original ScePT's numbers (:data:`SCEPT_ORIGINAL_ETH_UCY`) as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = list(curves)
    fig, axes = plt.subplots(1, len(splits), figsize=(5.2 * len(splits), 3.8), dpi=120, squeeze=False)
    for ax, split in zip(axes[0], splits, strict=True):
        for v, pts in curves[split].items():
            steps = [st for st, _ in pts]
            for n, style in ((5, "o-"), (20, "s-")):
                ax.plot(steps, [r[f"min_fde_{n}"] for _, r in pts], style, ms=3, label=f"{v} minFDE_{n}")
                ax.plot(steps, [r[f"min_ade_{n}"] for _, r in pts], style, ms=3, alpha=0.5, label=f"{v} minADE_{n}")
        for n, color in ((5, "tab:gray"), (20, "black")):
            ref = SCEPT_ORIGINAL_ETH_UCY.get(split, {}).get(n)
            if ref:
                ax.axhline(ref[1], ls="--", lw=1, color=color, label=f"original ScePT minFDE_{n}")
                ax.axhline(ref[0], ls=":", lw=1, color=color, label=f"original ScePT minADE_{n}")
        ax.set_title(f"{split} (joint modes)")
        ax.set_xlabel("optimisation steps (256 cliques each)")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, out)
    return out


@dataclasses.dataclass(frozen=True)
class DatasetBenchmark:
    """One real-data benchmark: how to preprocess (``source`` + adapter ``options``), the train preset,
    the evaluated split, and the protocol sentence printed beside every number."""

    name: str
    source: str
    train_preset: str
    eval_split: str
    options: dict[str, Any]
    protocol: str
    headline_horizons_s: tuple[float, ...]
    reference_title: str = ""
    reference: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)


#: The paper's Table 2 (FDE in m at 1/2/3/4 s, full nuScenes trainval; quoted, not re-run here).
PAPER_NUSCENES_TABLE2: dict[str, dict[str, float]] = {
    "Trajectron++ (as quoted in the SIMMF paper)": {"1s": 0.07, "2s": 0.45, "3s": 1.14, "4s": 2.20},
    "ScePT, best of 3 (SIMMF paper)": {"1s": 0.40, "2s": 0.80, "3s": 1.36, "4s": 2.14},
    "SIMMF, best of 3 (SIMMF paper)": {"1s": 0.32, "2s": 0.48, "3s": 0.72, "4s": 1.18},
}

#: nuScenes v1.0-mini: mini_train minus scene-1100 (held out to select the checkpoint) -> mini_val.
NUSCENES_MINI_BENCH_SPLITS: dict[str, list[str]] = {
    "train": ["scene-0061", "scene-0553", "scene-0655", "scene-0757", "scene-0796", "scene-1077", "scene-1094"],
    "val": ["scene-1100"],
    "test": ["scene-0103", "scene-0916"],
}

DATASET_BENCHMARKS: dict[str, DatasetBenchmark] = {
    "interaction": DatasetBenchmark(
        name="interaction", source="interaction", train_preset="interaction", eval_split="test",
        options={"dt": 0.5, "window_s": 8.0, "stride_s": 4.0},
        protocol=("INTERACTION recordings split by location (test: DR_DEU_Roundabout_OF, val: DR_USA_Roundabout_SR, "
                  "train: the other locations; the test location is never seen in training); resampled to 2 Hz; "
                  "8 s windows every 4 s; 1 s observed (3 frames), 3 s predicted (6 steps); vehicles and "
                  "pedestrians/bicycles (as pedestrians)."),
        headline_horizons_s=(1.0, 2.0, 3.0)),
    "nuscenes-mini": DatasetBenchmark(
        name="nuscenes-mini", source="scenarionet", train_preset="nuscenes_mini", eval_split="test",
        options={"target_dt": 0.5, "splits": NUSCENES_MINI_BENCH_SPLITS},
        protocol=("nuScenes v1.0-mini (ScenarioNet conversion): trained on mini_train (7 scenes; scene-1100 held out "
                  "for checkpoint selection), tested on mini_val (scene-0103, scene-0916); 2 Hz; 8 observed frames "
                  "(3.5 s), 4 s predicted (8 steps); vehicles, pedestrians, cyclists. This is *mini*: 10 scenes, "
                  "not comparable with the paper's full-trainval numbers, shown only as reference."),
        headline_horizons_s=(1.0, 2.0, 3.0, 4.0),
        reference_title="SIMMF paper, Table 2 (full nuScenes; FDE best of 3, m)",
        reference=PAPER_NUSCENES_TABLE2),
}

HEADLINE_K = 6


def headline_table(evaluation: dict[str, Any], bench: DatasetBenchmark) -> str:
    """Markdown: FDE at the benchmark's horizons (best of 3), minADE_6 / minFDE_6, mAC_6, collision rate
    (top-1 world) per forecaster, then the quoted reference rows (if any) on the shared horizons."""
    res = evaluation["results"]
    hz = [f"{h:g}s" for h in bench.headline_horizons_s]
    header = ["forecaster", *[f"FDE@{h}" for h in hz], f"minADE_{HEADLINE_K}", f"minFDE_{HEADLINE_K}",
              f"mAC_{HEADLINE_K} %", "collision %"]
    rows = [[n, *[r.get(f"fde3@{h}", float("nan")) for h in hz], r[f"min_ade_{HEADLINE_K}"],
             r[f"min_fde_{HEADLINE_K}"], r[f"mac_{HEADLINE_K}"], 100 * r["collision_rate"]] for n, r in res.items()]
    md = (f"**{bench.name} headline** (m; FDE best of 3 as in the paper's Table 2; mAC = % of agents missed, "
          "per clique then averaged)\n\n" + markdown_table(rows, header))
    if bench.reference:
        ref_rows = [[name, *[vals.get(h, float("nan")) for h in hz]] for name, vals in bench.reference.items()]
        md += f"\n\n**{bench.reference_title}**\n\n" + markdown_table(ref_rows, ["method", *[f"FDE@{h}" for h in hz]])
    return md


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()}"


def run_dataset_benchmark(name: str, root: str | Path, out: str | Path, variants: Sequence[str] = tuple(VARIANTS),
                          overrides: Sequence[str] = (), eval_stride: int = 1, max_eval_samples: int | None = None,
                          progress: bool = True, seeds: int = 1, results: str | Path | None = None,
                          command: str = "", only_seed: int | None = None) -> dict[str, Any]:
    """Preprocess ``name``'s dataset at ``root`` into ``out/cache``, train every variant with training seeds
    ``0 .. seeds-1`` (same preset, data and number of optimisation steps), evaluate all with the kinematic
    baselines on the held-out split, and write ``out/report.md`` (headline + ablation tables, plots,
    pictures; seed 0's with several seeds), ``out/<name>.md`` and ``out/<name>.json``; with ``results`` one
    record per number (mean ± std over the seeds) is merged into that file. ``only_seed=k`` trains and
    evaluates seed ``k`` alone into ``out/seed<k>`` (for seeds run as parallel processes; a later call without
    it reuses the finished seeds) and merges no records. Returns ``{"evaluation", "markdown"}``."""
    from simmf.evaluation.results import merge_records
    from simmf.sources.preprocess import preprocess

    if name not in DATASET_BENCHMARKS:
        raise ValueError(f"unknown benchmark {name!r}; available: eth-ucy, {', '.join(DATASET_BENCHMARKS)}")
    bench = DATASET_BENCHMARKS[name]
    check_only_seed(seeds, only_seed)
    out = Path(out)
    cache = out / "cache"
    t0 = time.perf_counter()
    summary = preprocess(bench.source, root, cache, progress=progress, **bench.options)
    prep_s = time.perf_counter() - t0
    evs = run_seeded_ablation(cache, out, variants, bench.train_preset, overrides, seeds, only_seed=only_seed,
                              eval_split=bench.eval_split, eval_stride=eval_stride, max_eval_samples=max_eval_samples,
                              progress=progress, title=f"{name} benchmark", num_samples=(*NUM_SAMPLES_BENCH,),
                              extra_tables=lambda e: f"Protocol: {bench.protocol}\n\n" + headline_table(e, bench))
    ev = evs[0]
    if only_seed is not None:  # one seed of several: its own report is out/seed<k>/report.md
        return {"evaluation": ev, "markdown": f"# {name} benchmark, training seed {only_seed}\n\n"
                + headline_table(ev, bench)}
    if results is not None:
        merge_records(results, ablation_records(evs, name.replace("-", "_"), bench.eval_split, command))
    meta = {"date": datetime.date.today().isoformat(), "machine": _machine(), "preprocess_seconds": prep_s,
            "preprocess_summary": {k: v for k, v in summary.items()
                                   if k in ("scenes", "splits", "agents_by_type", "dropped")},
            "training": ev["training"], "protocol": bench.protocol, "overrides": list(overrides)}
    trows = [[v, t["epochs"], t["steps"], t["wall_time_s"]] for v, t in ev["training"].items()]
    md = "\n".join([
        f"# {name} benchmark", "",
        f"Run {meta['date']} on {meta['machine']}; scored agents: {ev['protocol']['scored_agents']} "
        f"({ev['protocol']['agents_by_type']}) in {ev['protocol']['samples']} samples.", "",
        f"Protocol: {bench.protocol}", "", headline_table(ev, bench), "",
        ablation_tables(ev), "",
        "**Training** (same preset, data, seed and number of optimisation steps for every variant)", "",
        markdown_table(trows, ["variant", "epochs", "steps", "wall time (s)"]), ""])
    atomic_write_bytes(out / f"{name}.md", lambda f: f.write(md.encode()))
    write_json(out / f"{name}.json", {"evaluation": {k: v for k, v in ev.items() if k != "examples"}, "meta": meta})
    return {"evaluation": ev, "markdown": md}
