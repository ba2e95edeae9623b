"""The paper's comparisons on one dataset, same data and seeds for every variant: train each
configuration, evaluate all of them next to the kinematic baselines, write the tables.

Variants (model preset, clique preset):

========= ============ =============  =============================================
name      model        cliques        what is removed
========= ============ =============  =============================================
simmf     simmf        simmf          nothing
wo_S      simmf        scept          semantic cliques (distance only, as ScePT)
wo_T      wo_T         simmf          time-dependent latents (one latent per horizon)
wo_A      wo_A         simmf          multi-head attention global encoding
wo_B      simmf        wo_B           barrier criterion
wo_O      simmf        wo_O           overlapping-lanes criterion
wo_D      simmf        wo_D           direction criterion
scept     scept        scept          all of S, T, A (the ScePT baseline, same code)
========= ============ =============  =============================================
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from simmf.cliques.config import CliqueConfig
from simmf.evaluation.evaluator import NUM_SAMPLES, evaluate
from simmf.evaluation.forecasters import Forecaster, KinematicForecaster, ModelForecaster
from simmf.evaluation.report import fmt, markdown_table, write_json, write_report
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.checkpoint import load_checkpoint
from simmf.training.config import TrainConfig, load_train_config
from simmf.training.train import train

VARIANTS: dict[str, tuple[str, str]] = {
    "simmf": ("simmf", "simmf"),
    "wo_S": ("simmf", "scept"),
    "wo_T": ("wo_T", "simmf"),
    "wo_A": ("wo_A", "simmf"),
    "wo_B": ("simmf", "wo_B"),
    "wo_O": ("simmf", "wo_O"),
    "wo_D": ("simmf", "wo_D"),
    "scept": ("scept", "scept"),
}


def variant_config(variant: str, train_preset: str, overrides: Sequence[str], data_root: str | Path,
                   out_dir: str | Path) -> TrainConfig:
    """The train config of one ablation ``variant``: ``train_preset`` + ``overrides``, then the variant's
    model and clique presets, its name, the data and the output directory."""
    model_preset, clique_preset = VARIANTS[variant]
    return load_train_config(train_preset, [*overrides, f"model={model_preset}", f"cliques={clique_preset}",
                                            f"name={variant}", f"data.root={data_root}", f"out_dir={out_dir}"])


def ablation_tables(evaluation: dict[str, Any]) -> str:
    """The paper's Table 4 (FDE at 0.5/1.5/2.5/3.5 s, one column per variant) and Table 2 (FDE@1-4 s)."""
    res = evaluation["results"]
    names = list(res)
    out = []
    for title, hz in (("Table 4 analogue: FDE (m, best of 3) by variant", ("0.5s", "1.5s", "2.5s", "3.5s")),
                      ("Table 2 analogue: FDE (m, best of 3)", ("1s", "2s", "3s", "4s"))):
        have = [h for h in hz if f"fde3@{h}" in res[names[0]]]
        if not have:
            continue
        rows = [[f"@{h}"] + [res[n][f"fde3@{h}"] for n in names] for h in have]
        out.append(f"**{title}**\n\n" + markdown_table(rows, ["horizon", *names]))
    rows = [[n, 100 * res[n]["collision_rate"], 100 * res[n]["collision_rate_weighted"]] for n in names]
    out.append("**Fig. 3 analogue: collision rate** (% of scored agents overlapping another predicted agent in the "
               "same mode; top-1 world / probability-weighted)\n\n" + markdown_table(rows, ["forecaster", "top-1 %",
                                                                                            "weighted %"]))
    return "\n\n".join(out)


def run_ablation(data_root: str | Path, out_dir: str | Path, variants: Sequence[str] = tuple(VARIANTS),
                 train_preset: str = "synthetic", overrides: Sequence[str] = (), eval_split: str = "test",
                 eval_stride: int = 4, max_eval_samples: int | None = None, num_modes: int = 10,
                 baselines: Sequence[str] = ("cv", "ctrv"), progress: bool = True, pictures: int = 3,
                 title: str = "simmf ablation", num_samples: Sequence[int] = NUM_SAMPLES,
                 extra_tables: Callable[[dict[str, Any]], str] | None = None) -> dict[str, Any]:
    """Train every variant in ``variants`` then evaluate all on ``eval_split``; writes ``out_dir/report.md``,
    ``metrics.json``, plots and per-variant training directories. Returns the evaluation dict.

    ``num_samples`` are the N of the best-of-N metrics; ``extra_tables(evaluation)`` returns markdown
    put at the top of the report's extra section (a benchmark's headline table)."""
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown ablation variant(s) {unknown}; known {list(VARIANTS)}")
    out = Path(out_dir)
    ds = DatasetDir(data_root)
    forecasters: list[Forecaster] = []
    training: dict[str, Any] = {}
    hist = horizon = None
    for v in variants:
        clique_preset = VARIANTS[v][1]
        cfg = variant_config(v, train_preset, overrides, data_root, out / "train" / v)
        res = train(cfg)
        # the end of the step budget, the same for every variant (a "best" checkpoint by validation loss
        # would pick different steps per variant, and annealed loss weights make that loss incomparable)
        ckpt = res.last_checkpoint
        model, _ = load_checkpoint(ckpt)
        training[v] = {"epochs": res.epochs, "steps": res.steps, "wall_time_s": res.wall_time_s,
                       "train_samples": res.train_samples, "checkpoint": str(ckpt),
                       "parameters": sum(p.numel() for p in model.parameters()),
                       "threads": int(os.environ.get("OMP_NUM_THREADS") or torch.get_num_threads())}
        hist, horizon = model.config.time.history_frames, model.config.time.horizon_steps
        cc = CliqueConfig.preset(clique_preset, **cfg.clique_overrides)
        forecasters.append(ModelForecaster(model, cc, num_modes, name=v))
    if hist is None or horizon is None:
        raise ValueError("no variant to evaluate")
    for b in baselines:
        forecasters.append(KinematicForecaster(b, horizon, hist))
    ev = evaluate(forecasters, ds, eval_split, hist, horizon, eval_stride, max_eval_samples, progress=progress,
                  keep_samples=pictures, num_samples=num_samples)
    ev["training"] = training
    rows = [[v, t["epochs"], t["steps"], t["train_samples"], t["parameters"], t["wall_time_s"], t["threads"]]
            for v, t in training.items()]
    train_md = "**Training** (same data, seed and number of optimisation steps for every variant)\n\n" + (
        markdown_table(rows, ["variant", "epochs", "steps", "train samples", "parameters", "wall time (s)",
                              "CPU threads"]))
    head = extra_tables(ev) if extra_tables is not None else ""
    md = "\n\n".join(x for x in (head, ablation_tables(ev), train_md) if x)
    write_report(ev, out, ds, title=title, extra_md=md)
    write_json(out / "metrics.json", {k: v for k, v in ev.items() if k != "examples"})
    return ev


def summary_line(ev: dict[str, Any], name: str) -> str:
    r = ev["results"][name]
    t = ev.get("training", {}).get(name)
    trained = f" [{t['steps']} steps, {t['wall_time_s']:.0f} s]" if t else ""
    return (f"{name}{trained}: minADE_5 {fmt(r['min_ade_5'])} m, minFDE_5 {fmt(r['min_fde_5'])} m, FDE@4s(best of 3) "
            f"{fmt(r.get('fde3@4s', float('nan')))} m, collisions {fmt(100 * r['collision_rate'], 1)} %")


#: The headline numbers of an ablation / demo run, one results record each.
ABLATION_METRICS: tuple[str, ...] = ("min_ade_1", "min_fde_1", "min_ade_5", "min_fde_5", "min_ade_10", "min_fde_10",
                                     "fde3@1s", "fde3@2s", "fde3@3s", "fde3@4s", "mac_5", "collision_rate",
                                     "collision_rate_excl_gt", "collision_rate_gt")


def check_only_seed(seeds: int, only_seed: int | None) -> None:
    """Raise ``ValueError`` unless ``only_seed`` is None or one of the seeds ``0 .. seeds-1`` (``seeds > 1``)."""
    if only_seed is not None and not (seeds > 1 and 0 <= only_seed < seeds):
        raise ValueError(f"only_seed must be in 0..{seeds - 1} with seeds > 1, got only_seed={only_seed}, "
                         f"seeds={seeds}")


def run_seeded_ablation(data_root: str | Path, out_dir: str | Path, variants: Sequence[str], train_preset: str,
                        overrides: Sequence[str] = (), seeds: int = 1, only_seed: int | None = None,
                        **kwargs: Any) -> list[dict[str, Any]]:
    """:func:`run_ablation` once per training seed ``0 .. seeds-1`` (``out_dir/seed<k>``; ``out_dir`` itself for
    one seed): the same data and number of optimisation steps for every variant and seed. With several seeds a
    seed whose ``metrics.json`` already holds every variant is reused, so seeds can run as separate processes
    (``only_seed=k``, or ``simmf ablate --out OUT/seed<k> trainer.seed=<k>``) and be collected by one more call.
    ``only_seed`` runs (or reuses) that one seed of ``seeds`` and returns its evaluation alone."""
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    check_only_seed(seeds, only_seed)
    import json

    out = Path(out_dir)
    title = kwargs.pop("title", "simmf ablation")
    evs = []
    for k in range(seeds) if only_seed is None else [only_seed]:
        run_out = out if seeds == 1 else out / f"seed{k}"
        done = run_out / "metrics.json"
        if seeds > 1 and done.is_file():  # a finished seed (e.g. run as its own `simmf ablate`): reuse it
            ev = json.loads(done.read_text())
            if set(ev.get("training", {})) == set(variants):
                evs.append(ev)
                continue
        seed = [f"trainer.seed={k}"] if seeds > 1 else []  # one seed: the preset's (or the overrides') seed
        evs.append(run_ablation(data_root, run_out, variants, train_preset, [*overrides, *seed],
                                title=f"{title} (training seed {k})" if seeds > 1 else title, **kwargs))
    return evs


def ablation_records(evs: Sequence[dict[str, Any]], benchmark: str, split: str, command: str = "",
                     metrics: Sequence[str] = ABLATION_METRICS) -> list[Any]:
    """One :class:`~simmf.evaluation.results.Record` per (forecaster, metric): mean ± std over the seeded
    runs ``evs`` (kinematic baselines: one value, ``modes = "single"``; a model evaluated without its training
    record, e.g. by ``simmf evaluate``, has ``modes = "joint"`` and no training fields)."""
    import datetime

    from simmf.evaluation.results import from_seeds

    date = datetime.date.today().isoformat()
    recs = []
    for name in evs[0]["results"]:
        tr = evs[0].get("training", {}).get(name)
        joint = bool(tr) or int(evs[0]["results"][name].get("num_modes", 1)) > 1  # a model, trained here or not
        walls = [e["training"][name]["wall_time_s"] for e in evs if name in e.get("training", {})]
        for metric in metrics:
            if metric not in evs[0]["results"][name]:
                continue
            recs.append(from_seeds(
                [e["results"][name][metric] for e in evs], benchmark=benchmark, split=split, method=name,
                modes="joint" if joint else "single", metric=metric,
                scored_agents=int(evs[0]["protocol"]["scored_agents"]), train_steps=tr["steps"] if tr else None,
                train_wall_s=sum(walls) / len(walls) if walls else None, threads=tr["threads"] if tr else None,
                date=date, command=command))
    return recs
