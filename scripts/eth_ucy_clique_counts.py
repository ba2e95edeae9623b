"""Training cliques per epoch on an ETH/UCY leave-one-out training split, per clique split method.

The original ScePT ran 182 iterations of 256 cliques per epoch on zara1's training files (1,274 iterations in 7
epochs), which its recursive Louvain split gives only with python-louvain 0.16 (see
:mod:`simmf.cliques.partition`). This counts our cliques the same way for the ``eth_ucy`` train preset's clique
configuration with each split method: every training timestep ``t`` in ScePT's range ``[7, T - 12)`` (and in
ours, ``[7, T - 2]``), the cliques of the agents present at ``t``. The ``scept`` clique preset (distance only) is what
the ``scept`` variant trains on; the last row is the ``simmf`` clique preset under the same overrides (distance and
direction; ETH/UCY has no map, so no barriers or lanes), what ``simmf``, ``wo_A`` and ``wo_T`` train on.

Usage::

    python scripts/eth_ucy_clique_counts.py --root ../shared/data/eth-ucy --scene zara1 \\
        [--out results/diagnostics/eth_ucy_clique_counts.json]
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from simmf.cliques import CliqueConfig, CliqueFormer
from simmf.scene.cache import atomic_write_bytes
from simmf.sources.eth_ucy import EthUcySource
from simmf.training.config import load_train_config

#: ScePT's training timesteps: ``t`` in ``[HISTORY, T - HORIZON)`` (``maximum_history_length``, ``prediction_horizon``).
SCEPT_HISTORY, SCEPT_HORIZON = 7, 12
#: (clique preset, split method) rows.
ROWS = (("scept", "scept"), ("scept", "agglomerate"), ("simmf", "scept"))


def count(root: Path, scene: str, method: str, preset: str = "scept") -> dict[str, object]:
    """Cliques of the training split of ``scene`` with the clique ``preset`` under the eth_ucy clique overrides and
    ``split_method=method``."""
    over = dict(load_train_config("eth_ucy").clique_overrides) | {"split_method": method}
    if method != "scept":
        over.pop("alpha_cap", None)
    former = CliqueFormer(CliqueConfig.preset(preset, **over))
    src = EthUcySource(root, scene)
    sizes: collections.Counter[int] = collections.Counter()
    ours = scept_range = samples = 0
    for key in tqdm(src.scene_keys("train"), desc=f"{scene} {preset} {method}"):
        sc = src.load_scene(key)
        for t in range(SCEPT_HISTORY, sc.num_timesteps - 1):
            fut = sc.valid[:, t + 1:t + 1 + SCEPT_HORIZON].any(axis=1)
            if not (sc.valid[:, t] & fut).any():
                continue
            lab = former.form(sc, t).clique_ids
            lab = lab[lab >= 0]
            if lab.size == 0:
                continue
            c = np.bincount(np.unique(lab, return_inverse=True)[1].reshape(-1))
            samples += 1
            ours += c.size
            if t < sc.num_timesteps - SCEPT_HORIZON:
                scept_range += c.size
                sizes.update(int(s) for s in c)
    agents = sum(k * v for k, v in sizes.items())
    return {"clique_preset": preset, "split_method": method, "clique_overrides": over, "samples": samples,
            "cliques": ours,
            "cliques_scept_range": scept_range, "mean_size_scept_range": agents / max(scept_range, 1),
            "sizes_scept_range": {str(k): v for k, v in sorted(sizes.items())},
            "iterations_of_256_scept_range": scept_range / 256}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="ETH/UCY root (all_data/, train/, val/)")
    ap.add_argument("--scene", default="zara1", help="leave-one-out test scene whose training split is counted")
    ap.add_argument("--out", type=Path, default=Path("results/diagnostics/eth_ucy_clique_counts.json"))
    a = ap.parse_args(argv)
    rows = [count(a.root, a.scene, m, p) for p, m in ROWS]
    print("| clique preset | split method | training timesteps | cliques in ScePT's range | mean size "
          "| iterations of 256 |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['clique_preset']} | {r['split_method']} | {r['samples']:,} | {r['cliques_scept_range']:,} | "
              f"{r['mean_size_scept_range']:.2f} | {r['iterations_of_256_scept_range']:.1f} |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    data = (json.dumps({"scene": a.scene, "counts": rows}, indent=1) + "\n").encode()
    atomic_write_bytes(a.out, lambda f: f.write(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
