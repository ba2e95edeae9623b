"""Samples per training batch that ``data.cliques_per_batch: 256`` gives on ETH/UCY leave-one-out training splits.

Per split and variant (its clique former under the ``eth_ucy`` train preset), the batch size from every training
sample (the rule now) and, for training seeds 0-2, from the rule before 2026-12-24 (a 64-sample probe drawn with the
training seed: ``data.cliques_probe_samples=64 data.cliques_probe_seed=null``), with the mean cliques per sample.

Usage::

    python scripts/eth_ucy_batch_sizes.py --cache runs/b/eth_ucy/cache [--splits zara1,eth] [--variants scept,simmf]
        [--out results/diagnostics/eth_ucy_batch_sizes.json]

``--cache`` holds one preprocessed dataset per split (``<cache>/<split>``, as ``simmf benchmark eth-ucy`` writes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from simmf.evaluation.ablation import variant_config
from simmf.evaluation.report import write_json
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import CliqueSampleDataset, samples_per_batch

CLIQUES_PER_BATCH = 256
OLD_PROBE = 64


def sizes(cache: Path, split: str, variant: str) -> dict[str, object]:
    root = cache / split
    cfg = variant_config(variant, "eth_ucy", [], root, Path("unused"))
    ds = CliqueSampleDataset(DatasetDir(root), cfg.data.train_split, cfg.model_config(), cfg.clique_config(),
                             cfg.data.sample_stride, cfg.data.max_train_samples, cfg.data.scene_cache_size, 0)
    counts = [len(np.unique(ids[ids >= 0])) for ids in (ds.cliques(ds.scene(s.scene_id), s.t)
                                                          for s in ds.index.samples)]
    return {"split": split, "variant": variant, "samples": len(ds), "mean_cliques_per_sample": float(np.mean(counts)),
            "batch_samples": samples_per_batch(ds, CLIQUES_PER_BATCH),
            "batch_samples_before_by_seed": [samples_per_batch(ds, CLIQUES_PER_BATCH, OLD_PROBE, k) for k in range(3)]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, required=True, help="directory with one preprocessed dataset per split")
    ap.add_argument("--splits", default="zara1,eth")
    ap.add_argument("--variants", default="scept,simmf")
    ap.add_argument("--out", type=Path, default=Path("results/diagnostics/eth_ucy_batch_sizes.json"))
    a = ap.parse_args(argv)
    rows = [sizes(a.cache, s, v) for s in a.splits.split(",") for v in a.variants.split(",")]
    print("| split | variant | mean cliques per sample | samples per batch (every sample probed) | "
          "before, training seeds 0-2 |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['split']} | {r['variant']} | {r['mean_cliques_per_sample']:.2f} | {r['batch_samples']} | "
              f"{', '.join(map(str, r['batch_samples_before_by_seed']))} |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(a.out, {"cliques_per_batch": CLIQUES_PER_BATCH, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
