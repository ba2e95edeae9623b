"""Where does a model's ETH/UCY error come from: agents alone in their clique, or clique members?

Scores forecasters on the benchmark's criterion-1 agents of one split (the evaluator's agents: full 8-frame
history, 12-step future), splitting them by the size of the group each forecaster predicted them in (1: alone;
>= 2: a member of a joint clique prediction). Best of N takes the first N modes of a 20-mode output (the rank
order), so N = 6 is all six categories of a lone agent. Methods are ``NAME#sK=FILE`` (seed K of NAME), FILE an
external predictions ``.npz`` (:mod:`simmf.evaluation.external`) or a ``.ckpt`` (decoded with the ``eth_ucy`` train
preset's clique settings for the checkpoint's preset). Seeds of one name are reported as mean ± std (sample
std, as the results records).

    python scripts/eth_ucy_group_errors.py --cache runs/g15c/eth_ucy/cache/zara1 \\
        --method scept_original#s0=runs/orig/zara1_scept_original_s0.npz \\
        --method scept#s0=runs/g15c/eth_ucy/train/zara1/scept/seed0/checkpoints/last.ckpt \\
        --results results/diagnostics/eth_ucy_group_errors.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from simmf.cliques import CliqueConfig
from simmf.evaluation.evaluator import _scored_agents
from simmf.evaluation.external import ExternalForecaster
from simmf.evaluation.forecasters import Forecaster, ModelForecaster
from simmf.metrics.displacement import ade_fde_per_mode
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.checkpoint import load_checkpoint
from simmf.training.config import load_train_config
from simmf.training.data import SampleIndex

HISTORY, HORIZON, MODES = 8, 12, 20
BEST_OF = (1, 5, 6, 20)
GROUPS = {"all": lambda g: g > 0, "alone": lambda g: g == 1, "in a clique": lambda g: g > 1}


def forecaster(spec: str) -> tuple[str, Forecaster]:
    """``NAME#sK=FILE`` -> (NAME#sK, its forecaster)."""
    name, sep, path = spec.partition("=")
    if not sep or not name or not path:
        sys.exit(f"--method: expected NAME#sK=FILE, got {spec!r}")
    if path.endswith(".npz"):
        return name, ExternalForecaster(path, name, HORIZON)
    model, _ = load_checkpoint(path)
    preset = "simmf" if model.config.attention.enabled or model.config.latent.temporal else "scept"
    overrides = load_train_config("eth_ucy", [f"model={preset}"]).clique_overrides
    return name, ModelForecaster(model, CliqueConfig.preset(preset, **overrides), MODES, name)


def per_agent_errors(ds: DatasetDir, fcs: dict[str, Forecaster]) -> dict[str, dict[str, np.ndarray]]:
    """Per forecaster: ``ade``/``fde`` ``[agents, modes]`` (m) and ``group`` (predicted group size) of every
    criterion-1 test agent, in the evaluator's sample order."""
    index = SampleIndex(ds, "test", HISTORY, HORIZON, 1, HORIZON, None, 0)
    parts: dict[str, dict[str, list[np.ndarray]]] = {n: {"ade": [], "fde": [], "group": []} for n in fcs}
    for s in tqdm(index.samples, desc="score"):
        sc = ds.load("test", s.scene_id)
        agents = _scored_agents(sc, s.t, HORIZON, HISTORY)
        if agents.size == 0:
            continue
        gt = sc.positions[agents, s.t + 1:s.t + 1 + HORIZON].astype(np.float64)
        for name, f in fcs.items():
            p = f.predict(sc, s.t)
            size = np.bincount(p.group)[p.group]
            pos = {int(a): i for i, a in enumerate(p.agent_index)}
            r = np.array([pos[int(a)] for a in agents], np.int64)
            ade, fde = ade_fde_per_mode(p.traj[r], gt)  # [A, K] each, the evaluator's metric code
            parts[name]["ade"].append(ade)
            parts[name]["fde"].append(fde)
            parts[name]["group"].append(size[r])
    return {n: {k: np.concatenate(v) for k, v in d.items()} for n, d in parts.items()}


def summary(err: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """``{group: {"agents", "min_ade_N", "min_fde_N"}}`` (NaN modes ignored: fewer than N modes)."""
    out: dict[str, dict[str, float]] = {}
    for label, pick in GROUPS.items():
        m = pick(err["group"])
        row: dict[str, float] = {"agents": float(m.sum())}
        for n in BEST_OF:
            row[f"min_ade_{n}"] = float(np.nanmin(err["ade"][m, :n], 1).mean())
            row[f"min_fde_{n}"] = float(np.nanmin(err["fde"][m, :n], 1).mean())
        out[label] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", required=True, type=Path, help="a benchmark's cache of one split (OUT/eth_ucy/cache/S)")
    ap.add_argument("--method", action="append", required=True, help="NAME#sK=FILE (.npz or .ckpt); repeatable")
    ap.add_argument("--results", type=Path, required=True, help="JSON to write")
    a = ap.parse_args()
    fcs = dict(forecaster(s) for s in a.method)
    err = per_agent_errors(DatasetDir(a.cache), fcs)
    per_seed = {n: summary(e) for n, e in err.items()}
    methods: dict[str, Any] = {}
    for name in per_seed:
        base = name.split("#s")[0]
        methods.setdefault(base, {"seeds": []})["seeds"].append(name)
    for d in methods.values():
        d["groups"] = {}
        for g in GROUPS:
            vals = {k: [per_seed[s][g][k] for s in d["seeds"]] for k in per_seed[d["seeds"][0]][g]}
            d["groups"][g] = {k: {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                                  "seeds": v}
                              for k, v in vals.items()}
    body = {"split": a.cache.name, "best_of": list(BEST_OF), "methods": methods,
            "command": " ".join(["python", *sys.argv]), "date": datetime.date.today().isoformat()}
    a.results.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.results.with_suffix(".tmp")
    tmp.write_text(json.dumps(body, indent=1))
    tmp.replace(a.results)
    for base, d in methods.items():
        print(base, f"({len(d['seeds'])} seeds)")
        for g, row in d["groups"].items():
            print(f"  {g:12s} agents {row['agents']['mean']:6.0f}  " + "  ".join(
                f"N{n} {row[f'min_ade_{n}']['mean']:.3f}/{row[f'min_fde_{n}']['mean']:.3f}" for n in BEST_OF))


if __name__ == "__main__":
    main()
