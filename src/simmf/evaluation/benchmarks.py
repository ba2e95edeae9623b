"""Results on real data next to published numbers, one command per benchmark (``simmf benchmark ...``).

ETH/UCY protocol (Social-GAN / Trajectron++): leave-one-out over eth, hotel, univ, zara1, zara2;
dt 0.4 s, 8 observed and 12 predicted frames; every agent window with all 8 observed and 12 future
frames is scored (the Social-GAN count: 2,356 windows on zara1); best-of-20 minADE / minFDE in metres.
Velocities come from past positions only (backward differences in the adapter), so there is no
central-difference leak (Trajectron++ issue #53).
"""

from __future__ import annotations

import datetime
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from simmf.cliques.config import CliqueConfig
from simmf.evaluation.ablation import VARIANTS
from simmf.evaluation.evaluator import evaluate
from simmf.evaluation.forecasters import Forecaster, KinematicForecaster, ModelForecaster
from simmf.evaluation.report import fmt, markdown_table, write_json, write_report
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.checkpoint import load_checkpoint
from simmf.training.config import load_train_config
from simmf.training.train import train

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


def eth_ucy_table(per_scene: dict[str, dict[str, Any]], scenes: Sequence[str]) -> str:
    """Markdown: ours (per scene and the average over the scenes run) beside the published rows."""
    header = ["method", *scenes, "average"]
    rows: list[list[Any]] = []
    names = list(next(iter(per_scene.values()))["results"]) if per_scene else []
    for n in names:
        ade = [per_scene[s]["results"][n]["min_ade_20"] for s in scenes if s in per_scene]
        fde = [per_scene[s]["results"][n]["min_fde_20"] for s in scenes if s in per_scene]
        cells = [f"{fmt(a)}/{fmt(f)}" for a, f in zip(ade, fde, strict=True)]
        rows.append([f"**{n}** (this repo)", *cells, f"{fmt(_avg(ade))}/{fmt(_avg(fde))}"])
    for name, vals in ETH_UCY_PUBLISHED.items():
        ade = [vals[s][0] for s in scenes]
        fde = [vals[s][1] for s in scenes]
        rows.append([name, *[f"{a:.2f}/{f:.2f}" for a, f in zip(ade, fde, strict=True)],
                     f"{_avg(ade):.2f}/{_avg(fde):.2f}"])
    return markdown_table(rows, header)


def run_eth_ucy(root: str | Path, out: str | Path, scenes: Sequence[str] = ETH_UCY_SCENES,
                variants: Sequence[str] = ("simmf", "scept"), overrides: Sequence[str] = (),
                train_preset: str = "eth_ucy", progress: bool = True) -> dict[str, Any]:
    """Preprocess, train every variant, evaluate (best of 20) for each leave-one-out scene; write
    ``out/eth_ucy.md`` / ``eth_ucy.json`` and a full report per scene."""
    from simmf.sources.preprocess import preprocess

    out = Path(out)
    per_scene: dict[str, dict[str, Any]] = {}
    timing: dict[str, dict[str, float]] = {}
    for scene in scenes:
        if scene not in ETH_UCY_SCENES:
            raise ValueError(f"unknown ETH/UCY scene {scene!r}; expected one of {list(ETH_UCY_SCENES)}")
        cache = out / "cache" / scene
        preprocess("eth_ucy", root, cache, progress=progress, test_scene=scene)
        ds = DatasetDir(cache)
        fcs: list[Forecaster] = []
        timing[scene] = {}
        hist = horizon = 0
        for v in variants:
            model_preset, clique_preset = VARIANTS[v]
            cfg = load_train_config(train_preset, [*overrides, f"model={model_preset}", f"cliques={clique_preset}",
                                                   f"name={v}", f"data.root={cache}",
                                                   f"out_dir={out / 'train' / scene / v}"])
            t0 = time.perf_counter()
            res = train(cfg)
            timing[scene][v] = time.perf_counter() - t0
            model, _ = load_checkpoint(res.best_checkpoint or res.last_checkpoint)
            hist, horizon = model.config.time.history_frames, model.config.time.horizon_steps
            fcs.append(ModelForecaster(model, CliqueConfig.preset(clique_preset, **cfg.clique_overrides), 20, v))
        fcs.append(KinematicForecaster("cv", horizon or 12, hist or 8))
        ev = evaluate(fcs, ds, "test", hist or 8, horizon or 12, stride=1, full_history=True, num_samples=(20,),
                      progress=progress, keep_samples=2)
        ev["training_seconds"] = timing[scene]
        write_report(ev, out / scene, ds, title=f"ETH/UCY {scene} (leave-one-out)")
        per_scene[scene] = {k: v for k, v in ev.items() if k != "examples"}
    table = eth_ucy_table(per_scene, [s for s in scenes])
    import os

    meta = {"date": datetime.date.today().isoformat(),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()}",
            "training_seconds": timing}
    windows = {s: per_scene[s]["protocol"]["scored_agents"] for s in per_scene}
    md = "\n".join([
        "# ETH/UCY leave-one-out (best of 20 minADE/minFDE, m)", "",
        f"Run {meta['date']} on {meta['machine']}; scored windows per test scene: {windows}.", "",
        "Protocol: dt 0.4 s, 8 observed / 12 predicted frames, every window with all 20 frames, velocities from",
        "past positions only. Published rows are quoted from their papers (not re-run here).", "", table, ""])
    (out / "eth_ucy.md").parent.mkdir(parents=True, exist_ok=True)
    (out / "eth_ucy.md").write_text(md)
    write_json(out / "eth_ucy.json", {"per_scene": per_scene, "meta": meta})
    return {"per_scene": per_scene, "markdown": md}
