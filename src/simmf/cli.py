"""The ``simmf`` command line. Thin: every command parses its options and calls one library function.

Errors that users cause (bad paths, corrupted caches, invalid configs) are printed as one line
``simmf: error: ...`` with exit code 2, never as a traceback.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

app = typer.Typer(
    add_completion=False, no_args_is_help=True, help="simmf: semantics-aware interactive multiagent motion forecasting"
)
F = TypeVar("F", bound=Callable[..., Any])


def user_errors(fn: F) -> F:
    """Report expected user errors as one clear line (exit code 2)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from simmf.scene.cache import CacheError

        try:
            return fn(*args, **kwargs)
        except (CacheError, ValueError, KeyError, FileNotFoundError, IndexError, RuntimeError) as e:
            if os.environ.get("SIMMF_DEBUG"):
                raise
            msg = e.args[0] if isinstance(e, KeyError) and e.args else e
            typer.echo(f"simmf: error: {' '.join(str(msg).split())}", err=True)
            raise typer.Exit(code=2) from None
        except Exception as e:
            if os.environ.get("SIMMF_DEBUG") or type(e).__name__ != "MisconfigurationException":
                raise
            # Lightning's check of a trainer setting, e.g. "`max_steps` must be a non-negative integer or -1"
            import re

            m = re.search(r"`(\w+)`", str(e))
            field = f"'trainer.{m.group(1)}'" if m else "'trainer'"
            typer.echo(f"simmf: error: train config field {field}: {' '.join(str(e).split())}", err=True)
            raise typer.Exit(code=2) from None

    return wrapper  # type: ignore[return-value]


def _require_positive(**options: int | None) -> None:
    """``--name must be a positive integer`` for the first option below 1 (None: not given)."""
    for name, value in options.items():
        if value is not None and value < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be a positive integer, got {value}")


@app.command()
def version() -> None:
    """Print the simmf version."""
    from simmf import __version__

    typer.echo(__version__)


@app.command()
@user_errors
def generate(
    out: Annotated[Path, typer.Option(help="output dataset directory")],
    scenes: Annotated[int, typer.Option(help="number of scenes")] = 200,
    seed: Annotated[int, typer.Option(help="random seed (same seed, same dataset)")] = 0,
    layout: Annotated[str, typer.Option(help="arterial | intersection | merge | town | mixed")] = "mixed",
    dt: Annotated[float, typer.Option(help="output timestep (s)")] = 0.5,
    duration: Annotated[float, typer.Option(help="scene duration (s)")] = 15.0,
    workers: Annotated[int, typer.Option(help="worker processes (output is identical for any count)")] = 1,
    force: Annotated[bool, typer.Option("--force", help="replace an existing dataset in OUT built with other "
                                                        "options")] = False,
) -> None:
    """Generate a synthetic driving dataset (train/val/test splits) into OUT (resumes the same options;
    refuses a folder built with other options unless --force)."""
    from simmf.sources.synthetic import SyntheticConfig, generate_dataset

    cfg = SyntheticConfig(layout=layout, dt=dt, duration_s=duration)
    ds = generate_dataset(out, scenes, seed=seed, config=cfg, progress=True, workers=workers, force=force)
    counts = {s: len(ds.scene_ids(s)) for s in ds.splits}
    typer.echo(f"wrote {sum(counts.values())} scenes to {out} ({counts})")


@app.command()
@user_errors
def show(
    scene: Annotated[str, typer.Argument(help="scene .npz file, dataset directory, or synthetic:<layout>:<seed>")],
    out: Annotated[Path, typer.Option(help="output picture (.png or .svg)")] = Path("scene.png"),
    t: Annotated[int | None, typer.Option(help="timestep to draw (default: middle)")] = None,
    split: Annotated[str | None, typer.Option(help="split, when SCENE is a dataset directory")] = None,
    index: Annotated[str, typer.Option(help="scene index or id, when SCENE is a dataset directory")] = "0",
    history: Annotated[int, typer.Option(help="history steps to draw")] = 8,
) -> None:
    """Draw a scene: map layers, agents as oriented boxes / circles, their histories."""
    from simmf.sources.resolve import resolve_scene
    from simmf.viz.scene import plot_scene

    sc = resolve_scene(scene, split, index)
    plot_scene(sc, t=t, out=out, history_steps=history)
    typer.echo(f"wrote {out}")


@app.command()
@user_errors
def cliques(
    scene: Annotated[str, typer.Argument(help="scene .npz file, dataset directory, or synthetic:<layout>:<seed>")],
    out: Annotated[Path, typer.Option(help="output picture (.png or .svg)")] = Path("cliques.png"),
    t: Annotated[int | None, typer.Option(help="timestep (default: middle)")] = None,
    preset: Annotated[str, typer.Option(help="simmf | scept (w/o S) | wo_B | wo_O | wo_D")] = "simmf",
    no_direction: Annotated[bool, typer.Option("--no-direction", help="ablate the direction criterion")] = False,
    no_barrier: Annotated[bool, typer.Option("--no-barrier", help="ablate the barrier criterion")] = False,
    no_lanes: Annotated[bool, typer.Option("--no-lanes", help="ablate the overlapping-lanes criterion")] = False,
    max_clique_size: Annotated[int | None, typer.Option(help="split cliques above this size")] = None,
    split: Annotated[str | None, typer.Option(help="split, when SCENE is a dataset directory")] = None,
    index: Annotated[str, typer.Option(help="scene index or id, when SCENE is a dataset directory")] = "0",
) -> None:
    """Form semantic cliques at one timestep and draw them: kept edges by weight, pruned edges dashed with
    the reason, barriers and lanes."""
    from simmf.cliques import CliqueConfig, form_cliques
    from simmf.sources.resolve import resolve_scene
    from simmf.viz.cliques import plot_cliques

    sc = resolve_scene(scene, split, index)
    overrides: dict[str, Any] = {}
    if no_direction:
        overrides["use_direction"] = False
    if no_barrier:
        overrides["use_barrier"] = False
    if no_lanes:
        overrides["use_lanes"] = False
    if max_clique_size is not None:
        overrides["max_clique_size"] = max_clique_size
    cfg = CliqueConfig.preset(preset, **overrides)
    tt = sc.num_timesteps // 2 if t is None else t
    res = form_cliques(sc, tt, cfg)
    plot_cliques(sc, res, out=out)
    sizes = res.clique_sizes()
    n_agents = int((res.clique_ids >= 0).sum())
    typer.echo(f"{n_agents} agents in {res.num_cliques} cliques (largest {int(sizes.max(initial=0))}), "
               f"{len(res.edges)} edges, {len(res.pruned_pairs)} pruned pairs; wrote {out}")


@app.command()
@user_errors
def preprocess(
    dataset: Annotated[str, typer.Option(help="nuscenes | scenarionet | argoverse2 | interaction | eth_ucy")],
    root: Annotated[Path, typer.Option(help="dataset root directory")],
    out: Annotated[Path, typer.Option(help="output cache (dataset directory)")],
    split: Annotated[str | None, typer.Option(help="only this split")] = None,
    workers: Annotated[int, typer.Option(help="worker processes")] = 1,
    shard: Annotated[str | None, typer.Option(help="i/n: process shard i of n (cluster job arrays)")] = None,
    on_error: Annotated[str, typer.Option(help="raise | skip (a later run retries skipped scenes)")] = "raise",
    opt: Annotated[list[str] | None, typer.Option(help="adapter option key=value (repeatable)")] = None,
) -> None:
    """Convert a dataset into simmf's scene cache (resumable, sharded, with a summary)."""
    import json

    import yaml

    from simmf.sources.preprocess import parse_shard
    from simmf.sources.preprocess import preprocess as run

    options = {}
    for o in opt or []:
        if "=" not in o:
            raise ValueError(f"--opt {o!r}: expected key=value")
        k, v = o.split("=", 1)
        options[k] = yaml.safe_load(v)
    summary = run(dataset, root, out, split=split, workers=workers, shard=parse_shard(shard) if shard else None,
                  on_error=on_error, **options)
    typer.echo(json.dumps(summary, indent=1, default=str))


@app.command("merge-shards")
@user_errors
def merge_shards(out: Annotated[Path, typer.Argument(help="cache directory that holds shards/")]) -> None:
    """Merge the shards written by `simmf preprocess --shard i/n` into one dataset directory."""
    from simmf.sources.preprocess import merge_shards as run

    typer.echo(str(run(out)))


@app.command()
@user_errors
def train(
    config: Annotated[str, typer.Option(help="train preset name (configs/train) or YAML path")] = "synthetic",
    data: Annotated[Path | None, typer.Option(help="dataset directory (overrides data.root)")] = None,
    out: Annotated[Path | None, typer.Option(help="output directory (overrides out_dir)")] = None,
    devices: Annotated[int | None, typer.Option(help="number of devices / processes")] = None,
    strategy: Annotated[str | None, typer.Option(help="auto | ddp | ddp_spawn ...")] = None,
    accelerator: Annotated[str | None, typer.Option(help="cpu | gpu | auto")] = None,
    num_nodes: Annotated[int | None, typer.Option(help="nodes for multi-node DDP")] = None,
    overrides: Annotated[list[str] | None, typer.Argument(help="overrides, e.g. trainer.max_epochs=3")] = None,
) -> None:
    """Train a model from a YAML config (preset + overrides); resumes from the last checkpoint."""
    from simmf.training.config import load_train_config
    from simmf.training.train import train as run

    ov = list(overrides or [])
    for key, val in (("data.root", data), ("out_dir", out), ("trainer.devices", devices),
                     ("trainer.strategy", strategy), ("trainer.accelerator", accelerator),
                     ("trainer.num_nodes", num_nodes)):
        if val is not None:
            ov.append(f"{key}={val}")
    cfg = load_train_config(config, ov)
    res = run(cfg)
    typer.echo(f"trained {cfg.name}: {res.epochs} epochs, {res.steps} steps, {res.wall_time_s:.0f} s; "
               f"last checkpoint {res.last_checkpoint}" + (f", best {res.best_checkpoint}" if res.best_checkpoint
                                                           else ""))


@app.command("export")
@user_errors
def export(
    checkpoint: Annotated[Path, typer.Argument(help="training checkpoint")],
    out: Annotated[Path, typer.Argument(help="weights-only checkpoint to write")],
    dataset: Annotated[str | None, typer.Option(help="adapter name of the training data to record (default: "
                                                     "from the checkpoint or its data.root manifest)")] = None,
    mode_selection: Annotated[str | None, typer.Option(help="store this inference joint-mode selection: hamming "
                                                            "(ScePT's), coverage, prefix, endpoints or "
                                                            "medoids")] = None,
    selection_pool: Annotated[int | None, typer.Option(help="store this selection pool (candidates scanned)")] = None,
) -> None:
    """Strip a training checkpoint to what the Predictor needs (weights + configs + versions + the
    training dataset's name)."""
    from simmf.training.train import export_checkpoint

    p = export_checkpoint(checkpoint, out, dataset, mode_selection, selection_pool)
    typer.echo(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")


@app.command()
@user_errors
def evaluate(
    data: Annotated[Path, typer.Option(help="dataset directory")],
    out: Annotated[Path, typer.Option(help="report directory")],
    split: Annotated[str, typer.Option(help="split to evaluate")] = "test",
    stride: Annotated[int, typer.Option(help="timesteps between samples")] = 4,
    max_samples: Annotated[int | None, typer.Option(help="cap on samples")] = None,
    modes: Annotated[int, typer.Option(help="modes per clique (N)")] = 10,
    baselines: Annotated[str, typer.Option(help="comma list of kinematic baselines (cv, ctrv) or ''")] = "cv,ctrv",
    pictures: Annotated[int, typer.Option(help="scene pictures to draw")] = 3,
    mode_selection: Annotated[str | None, typer.Option(help="joint-mode selection at inference: hamming "
                                                            "(ScePT's), coverage, prefix, endpoints or medoids "
                                                            "(default: each checkpoint's)")] = None,
    selection_pool: Annotated[int | None, typer.Option(help="best-ranked candidates the selection scans")] = None,
    decode_per_n: Annotated[str, typer.Option(help="comma list of N (< --modes) whose best-of-N metrics come from "
                                                   "an N-mode decode of each model, as ScePT's evaluation (the "
                                                   "endpoints selection needs it), e.g. 1,3,5")] = "",
    checkpoint: Annotated[list[Path] | None, typer.Option(help="model checkpoint (repeatable)")] = None,
    external: Annotated[list[str] | None, typer.Option(
        help="NAME=FILE: predictions made by other code (.npz, see simmf.evaluation.external), scored on the "
             "same agents (repeatable)")] = None,
    history: Annotated[int, typer.Option(help="history frames, without --checkpoint")] = 8,
    horizon: Annotated[int, typer.Option(help="future steps, without --checkpoint")] = 12,
    full_history: Annotated[bool, typer.Option(help="score only agents observed at every history frame (the "
                                                    "ETH/UCY criterion)")] = False,
    best_of: Annotated[str, typer.Option(help="comma list of the N of the best-of-N metrics (default: the "
                                              "suite's 1,2,3,5,10), e.g. 1,5,20 for ETH/UCY")] = "",
    external_first_n: Annotated[bool, typer.Option(
        help="best of N of each --external is its first N modes in the file's order (the producer's own N-mode "
             "output), not its N most probable")] = False,
) -> None:
    """Evaluate checkpoints, other code's predictions and baselines: report.md + metrics.json + plots + scene
    pictures."""
    _require_positive(stride=stride, modes=modes, max_samples=max_samples, history=history, horizon=horizon)
    from simmf.evaluation.evaluator import evaluate as run
    from simmf.evaluation.evaluator import merge_per_n, per_n_name
    from simmf.evaluation.external import ExternalForecaster, parse_external
    from simmf.evaluation.forecasters import Forecaster, KinematicForecaster, ModelForecaster
    from simmf.evaluation.report import write_report
    from simmf.metrics.suite import NUM_SAMPLES
    from simmf.sources.dataset_dir import DatasetDir
    from simmf.training.checkpoint import load_checkpoint

    try:
        per_n = sorted({int(x) for x in decode_per_n.split(",") if x.strip()})
    except ValueError:
        raise ValueError(f"--decode-per-n: expected a comma list of integers, got {decode_per_n!r}") from None
    try:
        best = tuple(sorted({int(x) for x in best_of.split(",") if x.strip()}))
    except ValueError:
        raise ValueError(f"--best-of: expected a comma list of integers, got {best_of!r}") from None
    if any(n < 1 for n in best):
        raise ValueError(f"--best-of: every N must be >= 1, got {list(best)}")
    if any(not 1 <= n < modes for n in per_n):
        raise ValueError(f"--decode-per-n: every N must be in 1..{modes - 1} (below --modes), got {per_n}")
    ds = DatasetDir(data)
    fcs: list[Forecaster] = []
    hist: int | None = None
    steps: int | None = None
    for c in checkpoint or []:
        model, tc = load_checkpoint(c)
        if mode_selection is not None or selection_pool is not None:
            model.with_mode_selection(mode_selection or model.config.latent.eval_selection, selection_pool)
        name = tc.name
        if any(f.name == name for f in fcs):
            name = f"{name}_{len(fcs)}"
        fcs.append(ModelForecaster(model, tc.clique_config(), modes, name=name))
        fcs.extend(ModelForecaster(model, tc.clique_config(), n, name=per_n_name(name, n)) for n in per_n)
        hist, steps = model.config.time.history_frames, model.config.time.horizon_steps
    if hist is None or steps is None:
        if not external:
            raise ValueError("give at least one --checkpoint or --external")
        hist, steps = history, horizon
    for spec in external or []:
        ext_name, path = parse_external(spec)
        fcs.append(ExternalForecaster(path, ext_name, steps))
        if external_first_n:
            fcs.extend(ExternalForecaster(path, per_n_name(ext_name, n), steps, first=n)
                       for n in best or NUM_SAMPLES)
    for b in [x for x in baselines.split(",") if x.strip()]:
        fcs.append(KinematicForecaster(b.strip(), steps, hist))
    ev = run(fcs, ds, split, hist, steps, stride, max_samples, keep_samples=pictures, full_history=full_history,
             num_samples=best or NUM_SAMPLES)
    merge_per_n(ev["results"])
    ev["examples"] = [(sid, t, {k: v for k, v in ex.items() if k in ev["results"]}) for sid, t, ex in ev["examples"]]
    path = write_report(ev, out, ds)
    typer.echo(f"wrote {path}")


@app.command()
@user_errors
def records(
    metrics: Annotated[list[Path], typer.Argument(help="metrics.json of each training seed's run (simmf evaluate "
                                                       "or ablate), same protocol")],
    results: Annotated[Path, typer.Option(help="results JSON to merge the records into")],
    benchmark: Annotated[str, typer.Option(help="the records' benchmark field (e.g. demo)")],
    suffix: Annotated[str, typer.Option(help="appended to every method name (e.g. '+prefix')")] = "",
) -> None:
    """One record per number, mean ± std over the given per-seed metrics.json files (e.g. seeds evaluated
    with another --mode-selection), merged into a results JSON for the README renderer."""
    import json
    import sys

    from simmf.evaluation.ablation import ablation_records
    from simmf.evaluation.results import merge_records

    evs = []
    for m in metrics:
        try:
            ev = json.loads(m.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"{m}: cannot read a metrics.json ({e})") from None
        if not isinstance(ev, dict) or not isinstance(ev.get("results"), dict) or "protocol" not in ev:
            raise ValueError(f"{m}: not a simmf metrics.json (expected the fields 'results' and 'protocol')")
        ev["results"] = {f"{k}{suffix}": v for k, v in ev["results"].items()}
        ev["training"] = {f"{k}{suffix}": v for k, v in ev.get("training", {}).items()}
        evs.append(ev)
    if not evs:
        raise ValueError("give at least one metrics.json")
    for m, ev in zip(metrics, evs, strict=True):
        if set(ev["results"]) != set(evs[0]["results"]) or ev["protocol"] != evs[0]["protocol"]:
            raise ValueError(f"{m}: methods or protocol differ from {metrics[0]}'s; the seeds must share both")
    recs = ablation_records(evs, benchmark, str(evs[0]["protocol"].get("split", "test")),
                            " ".join(["simmf", *sys.argv[1:]]))
    merge_records(results, recs)
    typer.echo(f"merged {len(recs)} records into {results}")


@app.command()
@user_errors
def ablate(
    data: Annotated[Path, typer.Option(help="dataset directory")],
    out: Annotated[Path, typer.Option(help="output directory")],
    config: Annotated[str, typer.Option(help="train preset used for every variant")] = "synthetic",
    variants: Annotated[str, typer.Option(help="comma list")] = "simmf,wo_S,wo_T,wo_A,wo_B,wo_O,wo_D,scept",
    split: Annotated[str, typer.Option(help="evaluation split")] = "test",
    stride: Annotated[int, typer.Option(help="timesteps between evaluation samples")] = 4,
    max_samples: Annotated[int | None, typer.Option(help="cap on evaluation samples")] = None,
    seeds: Annotated[int, typer.Option(help="training seeds per variant (OUT/seed<k>; mean ± std)")] = 1,
    results: Annotated[Path | None, typer.Option(help="merge one record per number into this results JSON")] = None,
    benchmark_name: Annotated[str, typer.Option("--benchmark-name", help="the records' benchmark field")] = "ablation",
    overrides: Annotated[list[str] | None, typer.Argument(help="train config overrides key=value")] = None,
) -> None:
    """Train and evaluate the paper's ablation variants on the same data, seeds and number of steps
    (Tables 2-4, Fig. 3)."""
    import sys

    _require_positive(stride=stride, max_samples=max_samples, seeds=seeds)
    from simmf.evaluation.ablation import ablation_records, run_seeded_ablation, summary_line
    from simmf.evaluation.results import merge_records

    names = [v.strip() for v in variants.split(",") if v.strip()]
    evs = run_seeded_ablation(data, out, names, config, list(overrides or []), seeds, eval_split=split,
                              eval_stride=stride, max_eval_samples=max_samples)
    for k, ev in enumerate(evs):
        for n in ev["results"]:
            typer.echo(f"seed {k}: {summary_line(ev, n)}")
    if results is not None:
        merge_records(results, ablation_records(evs, benchmark_name, split, " ".join(["simmf", *sys.argv[1:]])))
        typer.echo(f"wrote {results}")
    typer.echo(f"wrote {out / 'report.md' if seeds == 1 else out / 'seed0' / 'report.md'}")


@app.command()
@user_errors
def benchmark(
    name: Annotated[str, typer.Argument(help="eth-ucy, interaction or nuscenes-mini")],
    root: Annotated[Path, typer.Option(help="dataset root (e.g. ../shared/data/eth-ucy)")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("runs/benchmark"),
    scenes: Annotated[str, typer.Option(help="eth-ucy: comma list of leave-one-out test scenes")] =
    "eth,hotel,univ,zara1,zara2",
    variants: Annotated[str | None, typer.Option(
        help="comma list of model variants (default: simmf,scept for eth-ucy; all ablation variants else); "
             "eth-ucy: 'none' scores only --external predictions and constant velocity")] = None,
    eval_stride: Annotated[int, typer.Option(help="interaction / nuscenes-mini: evaluate every k-th timestep")] = 1,
    per_agent: Annotated[bool, typer.Option(help="eth-ucy: also score each model with one-agent cliques")] = True,
    reuse_checkpoints: Annotated[bool, typer.Option(help="eth-ucy: evaluate finished runs in OUT instead of "
                                                         "training again")] = False,
    seeds: Annotated[int, typer.Option(help="train each variant with seeds 0..N-1 (mean ± std)")] = 1,
    only_seed: Annotated[int | None, typer.Option(
        help="run seed K of --seeds alone (seeds as parallel processes): interaction / nuscenes-mini train and "
             "evaluate it into OUT/<name>/seed<K>, and the same command without it reuses them and writes the "
             "tables; eth-ucy trains it only, and the same command with --reuse-checkpoints scores them")] = None,
    learning_curve: Annotated[bool, typer.Option(help="eth-ucy: also score seed 0's kept step checkpoints")] = False,
    results: Annotated[Path | None, typer.Option(help="merge one record per number into this results JSON "
                                                      "(e.g. results/eth_ucy.json)")] = None,
    mode_selection: Annotated[str | None, typer.Option(help="eth-ucy: inference joint-mode selection, hamming "
                                                            "(ScePT's), coverage, prefix, endpoints or medoids "
                                                            "(default: checkpoint's)")] = None,
    selection_pool: Annotated[int | None, typer.Option(help="eth-ucy: best-ranked candidates the mode selection "
                                                            "scans (default: the checkpoint's)")] = None,
    decode_per_n: Annotated[bool, typer.Option(help="eth-ucy: decode N modes for each best-of-N, as ScePT's "
                                                    "evaluation (default: rank the 20 decoded modes)")] = False,
    external: Annotated[list[str] | None, typer.Option(
        help="eth-ucy: NAME=FILE, predictions made by other code (.npz, see simmf.evaluation.external) scored "
             "beside the models on the same agents (repeatable)")] = None,
    overrides: Annotated[list[str] | None, typer.Argument(help="train config overrides key=value")] = None,
) -> None:
    """Results on real data next to published numbers (trains, evaluates, writes markdown + JSON + plots)."""
    import sys

    from simmf.evaluation.ablation import VARIANTS
    from simmf.evaluation.benchmarks import DATASET_BENCHMARKS, run_dataset_benchmark, run_eth_ucy
    from simmf.evaluation.external import parse_external

    _require_positive(eval_stride=eval_stride)
    key = name.replace("_", "-").lower()
    var = [v.strip() for v in variants.split(",") if v.strip()] if variants else None
    if var == ["none"]:
        if key != "eth-ucy" or not external:
            raise ValueError("--variants none is for the eth-ucy benchmark with --external predictions")
        var = []
    if key == "eth-ucy":
        res = run_eth_ucy(root, out / "eth_ucy", [s.strip() for s in scenes.split(",") if s.strip()],
                          ["simmf", "scept"] if var is None else var, list(overrides or []), per_agent_modes=per_agent,
                          reuse_checkpoints=reuse_checkpoints, seeds=seeds, learning_curve=learning_curve,
                          results=results, command=" ".join(["simmf", *sys.argv[1:]]), mode_selection=mode_selection,
                          selection_pool=selection_pool, decode_per_n=decode_per_n, only_seed=only_seed,
                          external=[parse_external(e) for e in external or []])
    elif external:
        raise ValueError("--external is for the eth-ucy benchmark; score other predictions with simmf evaluate")
    elif key in DATASET_BENCHMARKS:
        res = run_dataset_benchmark(key, root, out / key.replace("-", "_"), var or list(VARIANTS),
                                    list(overrides or []), eval_stride=eval_stride, seeds=seeds, results=results,
                                    command=" ".join(["simmf", *sys.argv[1:]]), only_seed=only_seed)
    else:
        raise ValueError(f"unknown benchmark {name!r}; available: eth-ucy, {', '.join(DATASET_BENCHMARKS)}")
    typer.echo(res["markdown"])


@app.command("diagnose-latents")
@user_errors
def diagnose_latents_cmd(
    checkpoint: Annotated[Path, typer.Option(help="model checkpoint")],
    data: Annotated[Path, typer.Option(help="dataset directory")],
    split: Annotated[str, typer.Option(help="split to sample")] = "test",
    samples: Annotated[int, typer.Option(help="(scene, timestep) samples")] = 32,
    modes: Annotated[int, typer.Option(help="top-N modes for the endpoint spread")] = 5,
    seed: Annotated[int, typer.Option(help="sampling seed")] = 0,
    out: Annotated[Path | None, typer.Option(help="write latents.json and modes.png here")] = None,
    mode_selection: Annotated[str | None, typer.Option(help="joint-mode selection at inference: hamming "
                                                            "(ScePT's), coverage, prefix, endpoints or medoids "
                                                            "(default: the checkpoint's)")] = None,
    selection_pool: Annotated[int | None, typer.Option(help="best-ranked candidates the selection scans")] = None,
) -> None:
    """Do the latents carry modes? Prior entropy and KL per latent step, top-N endpoint spread, and how far
    one latent step moves the endpoint (see simmf.evaluation.latents); a picture of one agent's modes."""
    _require_positive(samples=samples, modes=modes)
    from simmf.evaluation.latents import diagnose_latents, diagnostics_table, example_modes
    from simmf.evaluation.report import write_json
    from simmf.sources.dataset_dir import DatasetDir
    from simmf.training.checkpoint import load_checkpoint
    from simmf.viz.predictions import plot_agent_modes

    ds = DatasetDir(data)
    model, tc = load_checkpoint(checkpoint)
    if mode_selection is not None or selection_pool is not None:
        model.with_mode_selection(mode_selection or model.config.latent.eval_selection, selection_pool)
    cc = tc.clique_config()
    d = diagnose_latents(model, ds, split, cc, samples, modes, seed)
    typer.echo(diagnostics_table(d))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "latents.json", d)
        plot_agent_modes(example_modes(model, ds, split, cc, modes, seed), out / "modes.png")
        typer.echo(f"wrote {out / 'latents.json'} and {out / 'modes.png'}")


@app.command()
@user_errors
def demo(
    out: Annotated[Path, typer.Option(help="output directory")] = Path("runs/demo"),
    scenes: Annotated[int, typer.Option(help="synthetic scenes to generate")] = 200,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    config: Annotated[str, typer.Option(help="train preset")] = "demo",
    seeds: Annotated[int, typer.Option(help="training seeds per variant (mean ± std in --results)")] = 1,
    results: Annotated[Path | None, typer.Option(help="merge one record per number into this results JSON "
                                                      "(e.g. results/demo.json)")] = None,
    overrides: Annotated[list[str] | None, typer.Argument(help="train config overrides key=value")] = None,
) -> None:
    """The main job on the embedded synthetic world: generate, train simmf and scept, evaluate both and
    the kinematic baselines, write the report with pictures."""
    import sys

    from simmf.demo import run_demo

    _require_positive(seeds=seeds)
    report = run_demo(out, scenes, seed, config, list(overrides or []), seeds=seeds, results=results,
                      command=" ".join(["simmf", *sys.argv[1:]]))
    typer.echo(report)


@app.command()
@user_errors
def predict(
    scene: Annotated[str, typer.Argument(help="scene .npz file, dataset directory, or synthetic:<layout>:<seed>")],
    checkpoint: Annotated[Path | None, typer.Option(help="checkpoint (default: a bundled model, --pretrained)")] = None,
    pretrained: Annotated[str, typer.Option(help="bundled model when no --checkpoint: synthetic, eth_ucy, "
                                                 "interaction, nuscenes_mini (docs/models/)")] = "synthetic",
    t: Annotated[int | None, typer.Option(help="current timestep (default: middle of the scene)")] = None,
    modes: Annotated[int, typer.Option(help="modes per clique")] = 5,
    out: Annotated[Path, typer.Option(help="picture of the predictions")] = Path("prediction.png"),
    json_out: Annotated[Path | None, typer.Option("--json", help="also write the predictions as JSON")] = None,
    split: Annotated[str | None, typer.Option(help="split, when SCENE is a dataset directory")] = None,
    index: Annotated[str, typer.Option(help="scene index or id, when SCENE is a dataset directory")] = "0",
) -> None:
    """Predict one scene snapshot with a trained model and draw it. Warns when the checkpoint was trained on
    another dataset, dt or agent types than the scene's (a scene at another dt is resampled)."""
    import json

    from simmf.compat import compatibility_warnings, match_dt
    from simmf.predictor import Predictor
    from simmf.sources.resolve import resolve_scene
    from simmf.viz.predictions import plot_predictions

    if Path(scene).is_dir() and split is None:
        from simmf.sources.dataset_dir import DatasetDir

        typer.echo(f"simmf: note: {scene} is a dataset directory; taking split {DatasetDir(scene).splits[0]!r} "
                   f"scene {index} (choose with --split / --index)", err=True)
    _require_positive(modes=modes)
    sc = resolve_scene(scene, split, index)
    p = Predictor.from_checkpoint(checkpoint, modes) if checkpoint else Predictor.pretrained(pretrained, modes)
    for w in compatibility_warnings(p.model.config, p.train_config, sc, p.dataset):
        typer.echo(f"simmf: warning: {w}", err=True)
    tt = sc.num_timesteps // 2 if t is None else t
    if not 0 <= tt < sc.num_timesteps:
        raise IndexError(f"--t {tt} outside the scene's {sc.num_timesteps} timesteps")
    sc, tt = match_dt(sc, tt, float(p.model.config.time.dt))
    res = p.predict(sc, tt)
    plot_predictions(sc, tt, {"simmf": (res.agent_index, res.trajectories, res.probabilities)}, p.horizon_steps, out)
    if json_out is not None:
        from simmf.scene.cache import atomic_write_bytes

        text = json.dumps({  # strict JSON: allow_nan=False (the predictor refuses non-finite output)
            "scene_id": res.scene_id, "t": res.t, "dt": res.dt,
            "agents": [{"id": a, "clique": int(c), "probabilities": pr.tolist(), "trajectories": tr.tolist()}
                       for a, c, pr, tr in zip(res.agent_ids, res.clique_ids, res.probabilities, res.trajectories,
                                               strict=True)]}, allow_nan=False).encode()
        atomic_write_bytes(json_out, lambda f: f.write(text))
    ms = ", ".join(f"{k.removesuffix('_ms')} {v:.1f} ms" for k, v in res.timings.items())
    typer.echo(f"predicted {len(res.agent_ids)} agents x {modes} modes at t={tt} ({ms}); wrote {out}")


@app.command()
@user_errors
def submit(
    format: Annotated[str, typer.Option("--format", help="av2 (challenge parquet) | nuscenes (prediction JSON)")],
    checkpoint: Annotated[Path, typer.Option(help="model checkpoint")],
    data: Annotated[Path, typer.Option(help="dataset directory (simmf preprocess output)")],
    split: Annotated[str, typer.Option(help="split to predict (e.g. test)")],
    out: Annotated[Path, typer.Option(help="file to write (.parquet for av2, .json for nuscenes)")],
    modes: Annotated[int, typer.Option(help="joint modes per clique (av2 scores 6)")] = 6,
    max_scenes: Annotated[int | None, typer.Option(help="only the first N scenes")] = None,
    av2_tracks: Annotated[str, typer.Option(help="av2 only: focal (single-agent challenge: the focal track) | "
                                            "scored (multi-agent challenge: every SCORED_TRACK and FOCAL_TRACK, "
                                            "joint worlds)")] = "focal",
) -> None:
    """Write a leaderboard file: the AV2 motion-forecasting challenge parquet (single- or multi-agent) or the
    nuScenes prediction-challenge JSON, predicted with the checkpoint."""
    import json

    from simmf.submission import write_submission

    rep = write_submission(format, checkpoint, data, split, out, modes=modes, max_scenes=max_scenes,
                           av2_tracks=av2_tracks)
    if rep["extrapolated_s"] > 0:
        typer.echo(f"simmf: warning: the model predicts {rep['model_horizon_s']:g} s; the last "
                   f"{rep['extrapolated_s']:g} s of each {format} trajectory continue at constant velocity", err=True)
    if rep.get("missing"):
        typer.echo(f"simmf: warning: {rep['missing']} required agents are not in the dataset directory (dropped by "
                   f"the adapter, e.g. too few annotations) or not observed at the current step, and have no "
                   f"prediction", err=True)
    typer.echo(json.dumps(rep))


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover
        sys.exit(130)


if __name__ == "__main__":
    main()
