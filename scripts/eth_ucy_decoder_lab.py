"""How well can K fixed trajectory modes per agent cover ETH/UCY futures? A decoder lab outside the full model.

Each decoder reads one agent's 8-frame history through the model's own node-history encoder
(:class:`simmf.model.encoders.NodeHistoryEncoder`, LSTM width 32, ScePT's pedestrian size) and outputs ``K``
trajectories of 12 steps (the agent frame of :mod:`simmf.model.batch`). Training is plain winner-takes-all (each
window fits only its best mode; the loss is ``||error||_F`` over steps and x/y, as the ``scept`` preset's
matching), Adam at ScePT's 1.5e-3, batches of 256 windows, the same step count per decoder and seed. There are no
latents, cliques, neighbours, KL or closed-loop policy: the lab isolates how the *decoder's output* is
parametrised. Decoders:

* ``mlp``: ``Linear(32 -> 128) -> ReLU -> Linear(128 -> K * 12 * 2)``, the waypoints directly;
* ``guide_position``: the model's guide (:class:`simmf.model.policy.ClosedLoopPolicy`'s guide GRU(128) started
  from ``[x, one-hot z]``, input ``[ReLU(Linear(x)), one-hot z]``) with ``policy.guide_output: position``
  (ScePT's: each step's output is the waypoint);
* ``guide_velocity_residual``: the same guide with ``policy.guide_output: velocity_residual`` (each step's output
  is a velocity offset from the current velocity, integrated).

Windows are the *criterion 1* ones (all 8 history and 12 future frames) of every training and test sample of the
benchmark cache; the test scores are minADE_K / minFDE_K (:mod:`simmf.metrics`) over all K modes.

Usage::

    python scripts/eth_ucy_decoder_lab.py --cache runs/b/eth_ucy/cache [--splits zara1,eth] [--seeds 3]
        [--steps 1274] [--modes 6] [--decoders mlp,guide_position,guide_velocity_residual]
        [--results results/diagnostics/eth_ucy_decoder_lab.json]

``--cache`` holds one preprocessed dataset per split (``<cache>/<split>``, as ``simmf benchmark eth-ucy`` writes).
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from tqdm import tqdm

from simmf.cliques.former import CliqueFormer
from simmf.evaluation.ablation import variant_config
from simmf.evaluation.results import from_seeds, merge_records
from simmf.metrics.displacement import min_ade, min_fde
from simmf.model.batch import build_clique_batch
from simmf.model.dynamics import DOUBLE_INTEGRATOR
from simmf.model.encoders import NodeHistoryEncoder
from simmf.model.policy import ClosedLoopPolicy, guide_waypoint
from simmf.scene.types import AgentType
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import SampleIndex

DECODERS = ("mlp", "guide_position", "guide_velocity_residual")
BATCH_WINDOWS = 256
LR = 1.5e-3
ENC_HIDDEN = 32
GUIDE_HIDDEN = 128


def windows(root: Path, split: str) -> tuple[Tensor, Tensor]:
    """Criterion-1 windows of ``split`` of the dataset at ``root``: histories ``[W, 8, 5]`` (agent frame: x, y,
    heading, vx, vy) and futures ``[W, 12, 2]`` (m)."""
    cfg = variant_config("scept", "eth_ucy", [], root, Path("unused"))
    mc = cfg.model_config()
    tm = mc.time
    ds, former = DatasetDir(root), CliqueFormer(cfg.clique_config())
    index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, 1, tm.horizon_steps)
    hs, ys = [], []
    for smp in tqdm(index.samples, desc=f"{root.name} {split} windows", leave=False):
        sc = ds.load(split, smp.scene_id)
        b = build_clique_batch(sc, smp.t, former.form(sc, smp.t).clique_ids, mc)
        full = b.fut_mask.all(-1) & (b.hist_len == tm.history_frames)
        if bool(full.any()):
            hs.append(b.hist[full, :, :5])
            ys.append(b.fut[full, :, :2])
    if not hs:
        raise ValueError(f"{root}: split {split!r} has no window with a full history and future")
    return torch.cat(hs).float(), torch.cat(ys).float()


class Lab(nn.Module):
    """One lab decoder (see module docstring): histories ``[W, 8, 5]`` -> modes ``[W, K, T, 2]`` (m)."""

    def __init__(self, decoder: str, k: int, horizon: int, dt: float) -> None:
        super().__init__()
        self.decoder, self.k, self.horizon, self.dt = decoder, k, horizon, dt
        code = int(AgentType.PEDESTRIAN)
        self.enc = NodeHistoryEncoder((code,), (DOUBLE_INTEGRATOR,), ENC_HIDDEN, 1.0, 1.0, 0.0)
        self.code = code
        if decoder == "mlp":
            self.head = nn.Sequential(nn.Linear(ENC_HIDDEN, 128), nn.ReLU(), nn.Linear(128, k * horizon * 2))
        else:  # the model's guide; its policy GRU and action heads are built but unused here
            self.policy = ClosedLoopPolicy(ENC_HIDDEN, 1, k, ENC_HIDDEN, 8, (8,), 1, guide_hidden=GUIDE_HIDDEN,
                                           static_context=False, guide_h0_latent=True)

    def forward(self, hist: Tensor) -> Tensor:
        w = hist.shape[0]
        x = self.enc(hist, torch.full((w,), hist.shape[1]), torch.full((w,), self.code))  # [W, 32]
        if self.decoder == "mlp":
            return self.head(x).reshape(w, self.k, self.horizon, 2)
        agent = torch.arange(w).repeat_interleave(self.k)  # rows: (window, category)
        z = torch.arange(self.k).repeat(w)
        ctx = torch.relu(self.policy.ctx(x))
        g = self.policy.guide_initial_state(x[agent], F.one_hot(z, self.k).to(x.dtype))
        gates = self.policy.guide_input_gates(ctx, agent, z)
        v0 = hist[agent, -1, 3:5]
        wp, out = torch.zeros_like(v0), []
        for _ in range(self.horizon):
            raw, g = self.policy.guide_step(g, gates)
            wp = guide_waypoint(raw, wp, v0, self.dt, self.decoder.removeprefix("guide_"), 1.0, 1.0)
            out.append(wp)
        return torch.stack(out, 1).reshape(w, self.k, self.horizon, 2)


def train_and_score(decoder: str, seed: int, steps: int, k: int, dt: float, train: tuple[Tensor, Tensor],
                    test: tuple[Tensor, Tensor]) -> tuple[float, float, float]:
    """Train one decoder with winner-takes-all for ``steps`` steps -> (test minADE_K, minFDE_K, train seconds)."""
    torch.manual_seed(seed)
    (hx, hy), (tx, ty) = train, test
    net = Lab(decoder, k, hy.shape[1], dt)
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=LR)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    net.train()
    for _ in tqdm(range(steps), desc=f"{decoder} seed {seed}", leave=False):
        i = torch.randint(0, hx.shape[0], (BATCH_WINDOWS,), generator=gen)
        err = net(hx[i]) - hy[i][:, None]
        loss = torch.sqrt((err * err).sum((-1, -2)) + 1e-9).min(1).values.mean()  # ||.||_F of the best mode
        opt.zero_grad()
        loss.backward()
        opt.step()
    wall = time.perf_counter() - t0
    net.eval()
    with torch.no_grad():
        pred = torch.cat([net(tx[j:j + 512]) for j in range(0, tx.shape[0], 512)]).double().numpy()
    gt = ty.double().numpy()
    return float(np.mean(min_ade(pred, gt))), float(np.mean(min_fde(pred, gt))), wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, required=True, help="directory with one preprocessed dataset per split")
    ap.add_argument("--splits", default="zara1,eth")
    ap.add_argument("--decoders", default=",".join(DECODERS))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1274)
    ap.add_argument("--modes", type=int, default=6)
    ap.add_argument("--results", type=Path, default=Path("results/diagnostics/eth_ucy_decoder_lab.json"))
    a = ap.parse_args(argv)
    decoders = a.decoders.split(",")
    bad = [d for d in decoders if d not in DECODERS]
    if bad:
        ap.error(f"--decoders: unknown {bad}; choose from {list(DECODERS)}")
    torch.set_num_threads(1)
    command = "python scripts/eth_ucy_decoder_lab.py " + " ".join(argv if argv is not None else sys.argv[1:])
    today = datetime.date.today().isoformat()
    print(f"| split | decoder | seeds | minADE_{a.modes} / minFDE_{a.modes} | test windows |")
    print("|---|---|---|---|---|")
    for split in a.splits.split(","):
        root = a.cache / split
        if not root.is_dir():
            ap.error(f"--cache: {root} is not a preprocessed dataset directory")
        dt = variant_config("scept", "eth_ucy", [], root, Path("unused")).model_config().time.dt
        train, test = windows(root, "train"), windows(root, "test")
        for decoder in decoders:
            runs = [train_and_score(decoder, s, a.steps, a.modes, dt, train, test) for s in range(a.seeds)]
            common = {"benchmark": "eth_ucy_decoder_lab", "split": split, "method": decoder, "modes": "per_agent",
                      "scored_agents": int(test[0].shape[0]), "train_steps": a.steps,
                      "train_wall_s": float(np.mean([r[2] for r in runs])), "threads": 1, "date": today,
                      "command": command}
            recs = [from_seeds([r[0] for r in runs], metric=f"min_ade_{a.modes}", **common),
                    from_seeds([r[1] for r in runs], metric=f"min_fde_{a.modes}", **common)]
            merge_records(a.results, recs)
            print(f"| {split} | {decoder} | {a.seeds} | {recs[0].value:.3f} ± {recs[0].std:.3f} / "
                  f"{recs[1].value:.3f} ± {recs[1].std:.3f} | {test[0].shape[0]} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
