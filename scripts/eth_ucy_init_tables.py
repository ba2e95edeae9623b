"""How far from uniform the latent tables of an *untrained* model start, per variant and potential
initialisation scale (``latent.potential_init_scale``), on a preprocessed ETH/UCY split.

For each (variant, scale) it builds the ``eth_ucy`` train preset's model (seeded weights, no training) and
runs :func:`simmf.evaluation.latents.diagnose_latents` on the same sampled (scene, timestep) samples: the prior's
entropy per agent and latent step (nats; ln K is uniform) and the KL between posterior and prior per clique and
latent step (nats), the quantities the KL term of the loss sums; then the loss of one training batch of
``--batch-samples`` samples at step 0 with its terms, weighted as the loss weights them (the KL term summed or
averaged over cliques as ``latent.kl_reduction`` says). It says how large the KL term starts before the weight
schedule takes over, which differs between one latent step (scept) and three (simmf). With ``--training-logs
LABEL=metrics.csv ...`` it also copies the first ``--log-steps`` logged steps of those trainings' loss terms (the
CSV logs of ``simmf train``: ``<run>/logs/metrics.csv``), to show how the KL per clique evolves.

Usage::

    python scripts/eth_ucy_init_tables.py --data runs/cal/eth_ucy/cache/zara1 \\
        [--variants scept,simmf] [--scales 1,10] [--samples 12] [--split train] \\
        [--training-logs scept=<run>/logs/metrics.csv simmf=...] [--log-steps 120] \\
        [--out results/diagnostics/eth_ucy_init_tables.json]
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
from pathlib import Path

import torch

from simmf.cliques import CliqueFormer
from simmf.evaluation.ablation import variant_config
from simmf.evaluation.latents import diagnose_latents
from simmf.model import build_clique_batch
from simmf.model.simmf import SIMMF
from simmf.scene.cache import atomic_write_bytes
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import SampleIndex


def first_loss(model: SIMMF, ds: DatasetDir, split: str, former: CliqueFormer, samples: int, seed: int
               ) -> dict[str, float]:
    """The loss terms of one training batch of ``samples`` seeded samples at step 0, weighted as in the total."""
    tm = model.config.time
    index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, 1, tm.horizon_steps, samples, seed)
    items = []
    for smp in index.samples:
        sc = ds.load(split, smp.scene_id)
        items.append((sc, smp.t, former.form(sc, smp.t).clique_ids))
    batch = build_clique_batch(items, config=model.config)
    torch.manual_seed(seed)
    with torch.no_grad():
        out = model.train().loss(batch, step=0)
    total = float(out["total"])
    kl_term = total - sum(float(out[k]) * w for k, w in (
        ("matching", model.config.loss.trajectory_weight), ("heading", model.config.loss.heading_weight),
        ("collision", float(out["collision_weight"])), ("tracking", model.config.loss.tracking_weight),
        ("ranking", model.config.loss.ranking_weight)))
    return {"total": total, "kl_term": kl_term, "kl_share": kl_term / total, "cliques": int(batch.num_cliques),
            **{k: float(out[k]) for k in ("matching", "tracking", "collision", "kl", "kl_weight")}}


def init_tables(data: Path, variant: str, scale: float, split: str, samples: int, seed: int, batch_samples: int
                ) -> dict[str, object]:
    """Prior entropy and KL per latent step of the untrained ``variant`` at ``potential_init_scale=scale``, and
    the terms of its first training loss."""
    cfg = variant_config(variant, "eth_ucy", [f"model_overrides.latent.potential_init_scale={scale}",
                                              f"trainer.seed={seed}"], data, "unused")
    torch.manual_seed(seed)
    model = SIMMF(cfg.model_config())
    d = diagnose_latents(model, DatasetDir(data), split, cfg.clique_config(), num_samples=samples, num_modes=5,
                         seed=seed, progress=False)
    kl = [float(v) for v in d["kl_per_step"]]
    loss = first_loss(model, DatasetDir(data), split, CliqueFormer(cfg.clique_config()), batch_samples, seed)
    return {"variant": variant, "potential_init_scale": scale, "ln_k": d["ln_k"], "latent_steps": d["latent_steps"],
            "prior_entropy_per_agent_per_step": d["prior_entropy_per_step"], "kl_per_clique_per_step": kl,
            "kl_per_clique_summed_over_steps": sum(kl), "agents": d["agents"], "samples": d["samples"],
            "first_loss": loss}


#: the loss terms copied from a training log (columns ``train/<name>`` of Lightning's CSV logger)
LOG_TERMS = ("loss", "matching", "kl", "kl_weight", "tracking", "min_ade")


def training_log(path: Path, max_step: int) -> list[dict[str, float]]:
    """The logged training rows of ``path`` up to ``max_step``: step and :data:`LOG_TERMS`."""
    rows = []
    with path.open() as f:
        for r in csv.DictReader(f):
            if r.get("train/loss") and int(r["step"]) <= max_step:
                rows.append({"step": int(r["step"]), **{t: float(r[f"train/{t}"]) for t in LOG_TERMS}})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="preprocessed ETH/UCY dataset directory (one split)")
    ap.add_argument("--variants", default="scept,simmf")
    ap.add_argument("--scales", default="1,10")
    ap.add_argument("--split", default="train")
    ap.add_argument("--samples", type=int, default=12)
    ap.add_argument("--batch-samples", type=int, default=8, help="samples in the first-loss batch")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--training-logs", nargs="*", default=[], metavar="LABEL=CSV",
                    help="training CSV logs to copy the first steps of")
    ap.add_argument("--log-steps", type=int, default=120)
    ap.add_argument("--out", type=Path, default=Path("results/diagnostics/eth_ucy_init_tables.json"))
    a = ap.parse_args(argv)
    if not (a.data / "manifest.json").is_file():
        ap.error(f"--data {a.data}: no manifest.json; pass a directory written by `simmf preprocess` or "
                 f"`simmf benchmark eth-ucy` (<out>/eth_ucy/cache/<split>)")
    logs = {}
    for item in a.training_logs:
        label, sep, path = item.partition("=")
        if not sep or not Path(path).is_file():
            ap.error(f"--training-logs {item!r}: expected LABEL=PATH of an existing metrics.csv")
        logs[label] = training_log(Path(path), a.log_steps)
    rows = []
    for v in a.variants.split(","):
        for s in (float(x) for x in a.scales.split(",")):
            r = init_tables(a.data, v, s, a.split, a.samples, a.seed, a.batch_samples)
            ent = [round(x, 3) for x in r["prior_entropy_per_agent_per_step"]]
            kl = [round(x, 3) for x in r["kl_per_clique_per_step"]]
            print(f"{v:6s} scale {s:g}: prior entropy {ent} of ln K = {r['ln_k']:.3f}; KL per clique {kl}; "
                  f"first loss {r['first_loss']['total']:.1f}, KL term {100 * r['first_loss']['kl_share']:.0f} %",
                  flush=True)
            rows.append(r)
    out = {"schema": "simmf.eth_ucy_init_tables/1", "date": datetime.date.today().isoformat(),
           "split": a.split, "seed": a.seed, "command": "python scripts/eth_ucy_init_tables.py --data <cache> "
           f"--variants {a.variants} --scales {a.scales} --samples {a.samples} --batch-samples {a.batch_samples} "
           f"--split {a.split}" + (f" --training-logs {' '.join(f'{k}=<run>' for k in logs)} --log-steps {a.log_steps}"
                                  if logs else ""), "rows": rows, "training_logs": logs}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    data = (json.dumps(out, indent=1) + "\n").encode()
    atomic_write_bytes(a.out, lambda f: f.write(data))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
