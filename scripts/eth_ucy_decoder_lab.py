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
  is a velocity offset from the current velocity, integrated);
* ``scept_single``: ScePT's whole single-agent path as its pedestrian code runs it for an agent alone in its clique
  (``clique_guided_policy_net`` of NVlabs/ScePT with ``clique_ped_config.json``), built here from its description
  (see :class:`ScePTSingle`): its own history encoder (pre-encoder MLP 4 -> 64 -> 32 -> 16 whose middle layer is
  never trained, LSTM 32, dropout 0.25), its guide (GRU(128) fed the constant ``[x, one-hot z]`` and started from
  ``Linear([x, z])``, waypoints from ``Linear(128 -> 2)``), its controller (an obs LSTM(32) whose input is zero for
  a lone agent, started from ``Linear`` maps of the current state; action ``tanh(MLP) * 5`` m/s^2 from the state
  relative to the last waypoint, the gap to the next one, the agent's size, the obs LSTM's output and z; MLP
  [128, 64] whose middle layer is never trained) and double-integrator dynamics. Each mode's loss is ScePT's:
  ``||rollout - future||_F + reference(step) * ||guide - future||_F`` (reference 1 -> 0.1 by 0.997 per step),
  plus its tracking term from the last mode; the winner-takes-all is over that sum;
* ``scept_guide``: the same model scored and trained on its guide's waypoints alone (winner-takes-all on
  ``||guide - future||_F``; the controller is built but unused): ScePT's guide form against the model's
  (``guide_position``) without a controller.

Windows are the *criterion 1* ones (all 8 history and 12 future frames) of every training and test sample of the
benchmark cache; the test scores are minADE_K / minFDE_K (:mod:`simmf.metrics`) over all K modes, for all test
windows (split ``<split>``) and for the agents alone in their clique under the preset's clique rule (split
``<split>/alone``; for those, ScePT's joint modes are the K categories themselves).

Usage::

    python scripts/eth_ucy_decoder_lab.py --cache runs/b/eth_ucy/cache [--splits zara1,eth] [--seeds 3]
        [--steps 1274] [--modes 6] [--decoders mlp,guide_position,guide_velocity_residual,scept_single]
        [--world-axes] [--results results/diagnostics/eth_ucy_decoder_lab.json]

``--world-axes`` builds the windows in ScePT's pedestrian frame (translated to the agent's current position, world
axes; ``encoder.pedestrian_world_axes``) instead of the heading-aligned one; the records' methods get ``@world``.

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
from simmf.model.latent import mlp
from simmf.model.policy import ClosedLoopPolicy, guide_waypoint
from simmf.scene.types import AgentType
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import SampleIndex

DECODERS = ("mlp", "guide_position", "guide_velocity_residual", "scept_single", "scept_guide")
BATCH_WINDOWS = 256
LR = 1.5e-3
ENC_HIDDEN = 32
GUIDE_HIDDEN = 128
#: ScePT's pedestrian settings (``clique_ped_config.json``): pre-encoder output, obs-LSTM width, action MLP, the
#: acceleration limit (m/s^2), the default pedestrian size (m), history dropout, reference weight 1 -> 0.1.
SCEPT_PRE_ENC, SCEPT_OBS_HIDDEN, SCEPT_FC, SCEPT_ACC_LIMIT = 16, 32, (128, 64), 5.0
SCEPT_SIZE_M, SCEPT_DROPOUT, SCEPT_REF = (0.5, 0.5), 0.25, (1.0, 0.1, 0.997)


def windows(root: Path, split: str, world_axes: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """Criterion-1 windows of ``split`` of the dataset at ``root``: histories ``[W, 8, 5]`` (agent frame: x, y,
    heading, vx, vy), futures ``[W, 12, 2]`` (m) and whether each agent is alone in its clique ``[W]`` (the
    ``eth_ucy`` preset's clique rule for the ``scept`` variant). With ``world_axes`` the frame is translated to the
    agent's current position but keeps the world's axes (ScePT's ``PED_rel_state``,
    ``encoder.pedestrian_world_axes``) instead of turning to the agent's heading."""
    axes = [f"model_overrides.encoder.pedestrian_world_axes={str(world_axes).lower()}"]
    cfg = variant_config("scept", "eth_ucy", axes, root, Path("unused"))
    mc = cfg.model_config()
    tm = mc.time
    ds, former = DatasetDir(root), CliqueFormer(cfg.clique_config())
    index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, 1, tm.horizon_steps)
    hs, ys, alone = [], [], []
    for smp in tqdm(index.samples, desc=f"{root.name} {split} windows", leave=False):
        sc = ds.load(split, smp.scene_id)
        b = build_clique_batch(sc, smp.t, former.form(sc, smp.t).clique_ids, mc)
        full = b.fut_mask.all(-1) & (b.hist_len == tm.history_frames)
        if bool(full.any()):
            hs.append(b.hist[full, :, :5])
            ys.append(b.fut[full, :, :2])
            ac = b.agent_clique
            counts = torch.bincount(ac[ac >= 0], minlength=1)
            alone.append(((ac >= 0) & (counts[ac.clamp(min=0)] == 1))[full])
    if not hs:
        raise ValueError(f"{root}: split {split!r} has no window with a full history and future")
    return torch.cat(hs).float(), torch.cat(ys).float(), torch.cat(alone)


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


def _simplelinear(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Module:
    """ScePT's ``simplelinear``: the model's :func:`simmf.model.latent.mlp` (Linear, ReLU between them), with its
    middle Linear layers frozen: ScePT keeps them in a plain list, so they are never trained."""
    net = mlp([n_in, *hidden, n_out])
    for mid in _linears(net)[1:-1]:
        mid.requires_grad_(False)
    return net


def _linears(net: nn.Module) -> list[nn.Linear]:
    """The Linear layers of ``net``, in order."""
    return [m for m in net.modules() if isinstance(m, nn.Linear)]


class ScePTSingle(nn.Module):
    """ScePT's pedestrian decoder for an agent alone in its clique (module docstring, ``scept_single``):
    histories ``[W, 8, 5]`` -> (rollouts, guide waypoints, tracking term), the first two ``[W, K, T, 2]`` (m)."""

    size_m: Tensor

    def __init__(self, k: int, horizon: int, dt: float) -> None:
        super().__init__()
        self.k, self.horizon, self.dt = k, horizon, dt
        self.pre = _simplelinear(4, (64, 32), SCEPT_PRE_ENC)
        self.lstm = nn.LSTM(SCEPT_PRE_ENC, ENC_HIDDEN, batch_first=True)
        self.drop = nn.Dropout(SCEPT_DROPOUT)
        xz = ENC_HIDDEN + k
        self.guide_h0 = nn.Linear(xz, GUIDE_HIDDEN)
        self.guide = nn.GRU(xz, GUIDE_HIDDEN, batch_first=True)
        self.guide_proj = nn.Linear(GUIDE_HIDDEN, 2)
        self.obs_h0, self.obs_c0 = nn.Linear(4, SCEPT_OBS_HIDDEN), nn.Linear(4, SCEPT_OBS_HIDDEN)
        self.obs_lstm = nn.LSTMCell(ENC_HIDDEN, SCEPT_OBS_HIDDEN)
        self.action = _simplelinear(4 + 2 + 2 + SCEPT_OBS_HIDDEN + k, SCEPT_FC, 2)
        self.register_buffer("size_m", torch.tensor(SCEPT_SIZE_M), persistent=False)

    def forward(self, hist: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        w, k, t_h = hist.shape[0], self.k, self.horizon
        state_hist = hist[..., [0, 1, 3, 4]]  # x, y, vx, vy relative to the current position
        x = self.drop(self.lstm(self.pre(state_hist))[0][:, -1])  # [W, 32]
        z = F.one_hot(torch.arange(k).repeat(w), k).to(x.dtype)  # rows: (window, category)
        xz = torch.cat([x.repeat_interleave(k, 0), z], -1)
        wp = self.guide_proj(self.guide(xz[:, None].expand(-1, t_h, -1), self.guide_h0(xz)[None])[0])  # [R, T, 2]
        s0 = state_hist[:, -1].repeat_interleave(k, 0)  # [R, 4]: (0, 0, vx, vy)
        h, c = self.obs_h0(s0), self.obs_c0(s0)
        zeros = s0.new_zeros((s0.shape[0], ENC_HIDDEN))  # a lone agent observes no neighbour
        size = self.size_m.expand(s0.shape[0], 2)
        p, v, out, tracking = s0[:, :2], s0[:, 2:], [], s0.new_zeros(())
        last = torch.arange(s0.shape[0]) % k == k - 1  # ScePT's decoder keeps the last mode's tracking term
        for t in range(t_h):
            rel = s0 if t == 0 else torch.cat([p - wp[:, t - 1], v], -1)
            tracking = tracking + torch.linalg.norm(rel[last, :2]) / w
            h, c = self.obs_lstm(zeros, (h, c))
            a = torch.tanh(self.action(torch.cat([rel, wp[:, t] - p, size, h, z], -1)))
            a = a * SCEPT_ACC_LIMIT
            p, v = p + (v + 0.5 * a * self.dt) * self.dt, v + a * self.dt
            out.append(p)
        return torch.stack(out, 1).reshape(w, k, t_h, 2), wp.reshape(w, k, t_h, 2), tracking


def train_and_score(decoder: str, seed: int, steps: int, k: int, dt: float, train: tuple[Tensor, Tensor],
                    test: tuple[Tensor, Tensor], test_alone: Tensor) -> tuple[float, float, float, float, float]:
    """Train one decoder with winner-takes-all for ``steps`` steps -> (test minADE_K, minFDE_K, the same over the
    agents alone in their clique, train seconds)."""
    torch.manual_seed(seed)
    (hx, hy), (tx, ty) = train, test
    scept = decoder.startswith("scept_")
    net: nn.Module = ScePTSingle(k, hy.shape[1], dt) if scept else Lab(decoder, k, hy.shape[1], dt)
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=LR)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    net.train()
    for step in tqdm(range(steps), desc=f"{decoder} seed {seed}", leave=False):
        i = torch.randint(0, hx.shape[0], (BATCH_WINDOWS,), generator=gen)
        if decoder == "scept_guide":  # the guide's waypoints are the modes
            loss = _frobenius(net(hx[i])[1] - hy[i][:, None]).min(1).values.mean()
        elif isinstance(net, ScePTSingle):  # ScePT's mode loss: rollout + reference(step) * guide, plus tracking
            roll, wp, tracking = net(hx[i])
            ref = max(SCEPT_REF[1], SCEPT_REF[0] * SCEPT_REF[2] ** step)
            per_mode = _frobenius(roll - hy[i][:, None]) + ref * _frobenius(wp - hy[i][:, None])
            loss = per_mode.min(1).values.mean() + tracking
        else:
            loss = _frobenius(net(hx[i]) - hy[i][:, None]).min(1).values.mean()  # ||.||_F of the best mode
        opt.zero_grad()
        loss.backward()
        opt.step()
    wall = time.perf_counter() - t0
    net.eval()
    with torch.no_grad():
        chunks = [net(tx[j:j + 512]) for j in range(0, tx.shape[0], 512)]
        col = 1 if decoder == "scept_guide" else 0
        pred = torch.cat([c[col] if isinstance(c, tuple) else c for c in chunks]).double().numpy()
    gt = ty.double().numpy()
    ade, fde = min_ade(pred, gt), min_fde(pred, gt)
    alone = test_alone.numpy()
    return float(np.mean(ade)), float(np.mean(fde)), float(np.mean(ade[alone])), float(np.mean(fde[alone])), wall


def _frobenius(err: Tensor) -> Tensor:
    """``||err||_F`` over steps and x/y of ``[..., T, 2]`` errors (m)."""
    return torch.sqrt((err * err).sum((-1, -2)) + 1e-9)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, required=True, help="directory with one preprocessed dataset per split")
    ap.add_argument("--splits", default="zara1,eth")
    ap.add_argument("--decoders", default=",".join(DECODERS))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1274)
    ap.add_argument("--modes", type=int, default=6)
    ap.add_argument("--world-axes", action="store_true",
                    help="windows in ScePT's translation-only pedestrian frame (world axes); methods get '@world'")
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
        train, (th, ty, alone) = windows(root, "train", a.world_axes)[:2], windows(root, "test", a.world_axes)
        for decoder in decoders:
            runs = [train_and_score(decoder, s, a.steps, a.modes, dt, train, (th, ty), alone)
                    for s in range(a.seeds)]
            for name, col, n in ((split, 0, int(th.shape[0])), (f"{split}/alone", 2, int(alone.sum()))):
                method = f"{decoder}@world" if a.world_axes else decoder
                common = {"benchmark": "eth_ucy_decoder_lab", "split": name, "method": method,
                          "modes": "per_agent", "scored_agents": n, "train_steps": a.steps,
                          "train_wall_s": float(np.mean([r[4] for r in runs])), "threads": 1, "date": today,
                          "command": command}
                recs = [from_seeds([r[col] for r in runs], metric=f"min_ade_{a.modes}", **common),
                        from_seeds([r[col + 1] for r in runs], metric=f"min_fde_{a.modes}", **common)]
                merge_records(a.results, recs)
                print(f"| {name} | {method} | {a.seeds} | {recs[0].value:.3f} ± {recs[0].std:.3f} / "
                      f"{recs[1].value:.3f} ± {recs[1].std:.3f} | {n} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
