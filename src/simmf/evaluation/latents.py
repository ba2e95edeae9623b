"""Do the latents carry modes? Numbers for one trained model on one split (``simmf diagnose-latents``).

For every sampled (scene, timestep), with the model's own clique former:

* **prior entropy per latent step** (nats per agent: the joint prior's entropy over a clique divided by
  its size, averaged over the beam's parents); a uniform prior has ``ln K``;
* **KL per latent step** (nats per clique; the model's own KL direction) between posterior and prior,
  from the training decode (which sees the ground-truth future);
* **endpoint spread of the top-N modes**: per agent, the largest distance between the final positions
  of its ``N`` most probable joint modes (m); collapsed modes give ~0;
* **flip shift per latent step**: per agent and latent step ``s``, the mean distance (m) that the
  agent's final position moves when only its own latent at step ``s`` of the most probable sequence is
  changed to each other category (all else fixed; :meth:`~simmf.model.simmf.SIMMF.rollout_latents`);
* **encoding spread**: the standard deviation across agents of each dimension of the agents' static
  encodings (what the potentials and the decoder condition on), averaged over dimensions, and their mean
  absolute value: near-constant encodings leave the prior nothing to rank modes by;
* **does the prior rank its modes?** per agent, the best final displacement (m) among the ``N`` joint
  modes taken three ways: the ``N`` most probable by the prior (what prediction returns), ``N`` uniformly
  random ones, and the ``N`` most probable by the posterior (which sees the future); and the number of
  distinct own latent sequences among an agent's top-``N`` joint modes (a prior that is a constant bias
  picks the same pattern for every clique, and each agent sees few of its own categories);
* **what each category does** (first latent step): per own category ``k``, the share of agents whose best
  of their top-``N`` joint modes (final displacement) has own first latent ``k`` (``1 / K`` each when every
  category is as useful; a category that never wins is a dead mode), and the mean final position (m, agent
  frame: x ahead, y left) over the agents' top-``N`` modes with that own first latent.

Medians and means are reported per agent type. :func:`example_modes` returns one agent's modes for a
picture (:func:`simmf.viz.predictions.plot_agent_modes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from simmf.cliques.config import CliqueConfig
from simmf.cliques.former import CliqueFormer
from simmf.model.batch import CliqueBatch, build_clique_batch
from simmf.model.simmf import SIMMF, Decoded
from simmf.scene.types import AgentType
from simmf.sources.dataset_dir import DatasetDir
from simmf.training.data import SampleIndex


def _flip_hypotheses(top: torch.Tensor, k: int) -> torch.Tensor:
    """``top [C, S, n]`` -> ``[C, n * (K - 1) * S, S, n]``: hypothesis ``(j, d, s)`` adds ``d`` (mod K) to
    slot ``j``'s latent at step ``s`` only."""
    _, s_len, n = top.shape
    out = top[:, None].repeat(1, n * (k - 1) * s_len, 1, 1)
    h = 0
    for j in range(n):
        for d in range(1, k):
            for s in range(s_len):
                out[:, h, s, j] = (top[:, s, j] + d) % k
                h += 1
    return out


def _batch_numbers(model: SIMMF, batch: CliqueBatch, num_modes: int) -> dict[str, np.ndarray]:
    """Per-agent and per-clique numbers of one batch (see the module docstring)."""
    cfg = model.config
    k, s_len = cfg.latent.num_categories, cfg.num_latent_steps
    x, e = model.encode(batch)
    dec = model._decode(batch, x, e, num_modes, 0, train=False)
    train_dec = model._decode(batch, x, e, num_modes, 0, train=True)
    rand_dec = model._decode(batch, x, e, 0, num_modes, train=False)  # N uniformly random joint modes
    post_dec = model._decode(batch, x, e, num_modes, 0, train=True, rank_by="posterior")
    t_idx = dec.targets
    end_ok = batch.fut_mask[t_idx][:, -1]
    end = batch.fut[t_idx][:, -1, :2]  # [A_t, 2] agent frame

    def best_of(d: Decoded, valid: torch.Tensor) -> np.ndarray:
        err = torch.linalg.vector_norm(d.traj[:, :, -1, :2] - end[:, None], dim=-1)
        err = torch.where(valid[d.clique_of], err, torch.full_like(err, float("inf"))).min(1).values
        return torch.where(end_ok & torch.isfinite(err), err, torch.full_like(err, float("nan"))).cpu().numpy()
    sizes = (batch.members >= 0).sum(1).clamp(min=1).to(dec.prior_entropy.dtype)
    order = torch.argsort(dec.score_p, dim=1, descending=True, stable=True)[:, :num_modes]  # [C, N]
    ok = torch.isfinite(dec.score_p.gather(1, order))
    cl, sl = dec.clique_of, dec.slot_of
    ends = dec.traj[:, :, -1, :2]  # [A_t, B, 2] agent frame
    ends = torch.gather(ends, 1, order[cl][..., None].expand(-1, -1, 2))  # [A_t, N, 2]
    ok_a = ok[cl]
    dist = torch.linalg.vector_norm(ends[:, :, None] - ends[:, None, :], dim=-1)
    pair_ok = ok_a[:, :, None] & ok_a[:, None, :]
    spread = torch.where(pair_ok, dist, torch.zeros_like(dist)).flatten(1).max(-1).values  # [A_t]
    top = dec.zseq[torch.arange(dec.zseq.shape[0]), order[:, 0]]  # [C, S, n_max]
    n = int(top.shape[-1])
    base = model.rollout_latents(batch, top[:, None])[:, 0, -1, :2]  # [A_t, 2]
    flips = model.rollout_latents(batch, _flip_hypotheses(top, k))[:, :, -1, :2]  # [A_t, n (K-1) S, 2]
    moved = torch.linalg.vector_norm(flips - base[:, None], dim=-1).reshape(-1, n, k - 1, s_len)
    own_flip = moved[torch.arange(moved.shape[0]), sl].mean(1)  # [A_t, S]: own flips, mean over alternatives
    own = dec.zseq[cl, :, :, sl]  # [A_t, B, S]: each agent's own latent sequence in every joint mode
    top_own = torch.gather(own, 1, order[cl][..., None].expand(-1, -1, own.shape[-1]))
    distinct = np.array([len({tuple(r) for r in top_own[i][ok_a[i]].tolist()}) for i in range(top_own.shape[0])])
    first = top_own[..., 0]  # [A_t, N] own first-step category of each of the top-N joint modes
    fde_top = torch.linalg.vector_norm(ends - end[:, None], dim=-1).masked_fill(~ok_a, float("inf"))  # [A_t, N]
    winner = first.gather(1, fde_top.argmin(1, keepdim=True))[:, 0]
    winner = torch.where(end_ok & ok_a.any(1), winner, torch.full_like(winner, -1))  # -1: nothing to score
    onehot = torch.nn.functional.one_hot(first, k).to(ends.dtype) * ok_a[..., None]  # [A_t, N, K]
    cat_end_sum = torch.einsum("ank,anc->kc", onehot, ends)  # [K, 2]
    return {
        "types": batch.types[dec.targets].cpu().numpy(),
        "fde_prior": best_of(dec, torch.isfinite(dec.score_p)),
        "fde_random": best_of(rand_dec, torch.isfinite(rand_dec.score_p)),
        "fde_posterior": best_of(post_dec, post_dec.valid),
        "distinct_own": distinct,
        "encoding": x[t_idx].cpu().numpy(),  # [A_t, Dx] what the potentials (and the decoder) condition on
        "spread": spread.cpu().numpy(),
        "flip_shift": own_flip.cpu().numpy(),
        "valid_modes": ok_a.sum(1).cpu().numpy(),
        "winner_category": winner.cpu().numpy(),
        "category_end_sum": cat_end_sum[None].cpu().numpy(),  # [1, K, 2] summed over this batch
        "category_count": onehot.sum((0, 1))[None].cpu().numpy(),  # [1, K]
        "entropy": (dec.prior_entropy / sizes[:, None]).cpu().numpy(),  # [C, S] per agent
        "kl": train_dec.kl_steps.cpu().numpy(),  # [C, S]
        "clique_size": sizes.cpu().numpy(),
    }


def diagnose_latents(model: SIMMF, ds: DatasetDir, split: str, clique_config: CliqueConfig,
                     num_samples: int = 32, num_modes: int = 5, seed: int = 0, progress: bool = True
                     ) -> dict[str, Any]:
    """The numbers of the module docstring on ``num_samples`` seeded (scene, timestep) samples of ``split``.

    Returns ``{"num_categories", "ln_k", "latent_steps", "step_s", "samples", "agents", "by_type":
    {type: {"agents", "prior_entropy_per_step", "kl_per_step", "endpoint_spread_median_m",
    "endpoint_spread_mean_m", "flip_shift_median_m_per_step"}}, "all": {...}}``."""
    if num_modes < 2:
        raise ValueError(f"diagnose_latents: num_modes must be >= 2 to measure a spread, got {num_modes}")
    model = model.eval()
    cfg = model.config
    tm = cfg.time
    index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, 1, tm.horizon_steps, num_samples, seed)
    if len(index) == 0:
        raise ValueError(f"{ds.root}: split {split!r} has no samples with {tm.history_frames} history frames and "
                         f"{tm.horizon_steps} future steps")
    former = CliqueFormer(clique_config)
    parts: list[dict[str, np.ndarray]] = []
    torch.manual_seed(seed)
    with torch.no_grad():
        for smp in tqdm(index.samples, desc="diagnose latents", disable=not progress):
            sc = ds.load(split, smp.scene_id)
            batch = build_clique_batch(sc, smp.t, former.form(sc, smp.t).clique_ids, cfg)
            if batch.num_cliques == 0:
                continue
            parts.append(_batch_numbers(model, batch, num_modes))
    if not parts:
        raise ValueError(f"{ds.root}: no cliques to diagnose in the sampled timesteps of split {split!r}")
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def summary(sel: np.ndarray) -> dict[str, Any]:
        fde = {r: cat[f"fde_{r}"][sel] for r in ("prior", "random", "posterior")}
        return {
            "agents": int(sel.sum()),
            "best_of_n_fde_m": {r: float(np.nanmean(v)) if np.isfinite(v).any() else None for r, v in fde.items()},
            "best_of_n_fde_agents": int(np.isfinite(fde["prior"]).sum()),
            "distinct_own_latents_top_n_mean": float(np.mean(cat["distinct_own"][sel])),
            "endpoint_spread_median_m": float(np.median(cat["spread"][sel])),
            "endpoint_spread_mean_m": float(np.mean(cat["spread"][sel])),
            "flip_shift_median_m_per_step": [float(v) for v in np.median(cat["flip_shift"][sel], axis=0)],
        }

    by_type = {}
    for code in np.unique(cat["types"]).tolist():
        by_type[AgentType(int(code)).name] = summary(cat["types"] == code)
    won = cat["winner_category"][cat["winner_category"] >= 0]
    win_share = np.bincount(won, minlength=cfg.latent.num_categories) / max(won.size, 1)
    cat_end = cat["category_end_sum"].sum(0) / np.maximum(cat["category_count"].sum(0), 1)[:, None]  # [K, 2] m
    out = {
        "num_categories": cfg.latent.num_categories, "ln_k": math.log(cfg.latent.num_categories),
        "latent_steps": cfg.num_latent_steps, "step_s": cfg.steps_per_latent * tm.dt,
        "num_modes": num_modes, "samples": len(parts), "agents": int(cat["types"].size),
        "mode_selection": cfg.latent.eval_selection, "selection_pool": cfg.latent.eval_pool,
        "prior_entropy_per_step": [float(v) for v in cat["entropy"].mean(0)],
        "kl_per_step": [float(v) for v in cat["kl"].mean(0)],
        "by_type": by_type, "all": summary(np.ones(cat["types"].size, dtype=bool)),
        "category_win_share": [float(v) for v in win_share],
        "category_mean_endpoint_m": [[float(c) for c in row] for row in cat_end],
        "encoding_std_across_agents": float(cat["encoding"].std(0).mean()),
        "encoding_abs_mean": float(np.abs(cat["encoding"]).mean()),
    }
    return out


def diagnostics_table(d: dict[str, Any]) -> str:
    """Markdown summary of :func:`diagnose_latents`' result."""
    s_len = d["latent_steps"]
    head = ["", *[f"step {s} ({s * d['step_s']:.1f}-{(s + 1) * d['step_s']:.1f} s)" for s in range(s_len)]]
    ln_k = d["ln_k"]
    rows = [[f"prior entropy (nats/agent; ln K = {ln_k:.3f})", *[f"{v:.3f}" for v in d["prior_entropy_per_step"]]],
            ["KL per clique (nats)", *[f"{v:.4f}" for v in d["kl_per_step"]]]]
    for t, r in [*d["by_type"].items(), ("all", d["all"])]:
        rows.append([f"{t}: flip shift median (m)", *[f"{v:.3f}" for v in r["flip_shift_median_m_per_step"]]])
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    spread = ", ".join(f"{t} {r['endpoint_spread_median_m']:.2f} m ({r['agents']} agents)"
                       for t, r in [*d["by_type"].items(), ("all", d["all"])])
    a = d["all"]
    n = d["num_modes"]
    fde = a["best_of_n_fde_m"]
    ranked = ", ".join(f"{r} {v:.3f} m" if v is not None else f"{r} n/a" for r, v in fde.items())
    return ("\n".join(lines) + f"\n\nTop-{n} endpoint spread (median): {spread}.\n\n"
            f"Best-of-{n} final displacement ({a['best_of_n_fde_agents']} agents with a final future step), the "
            f"{n} modes taken by: {ranked} (the prior ranks its modes only if it beats random). Distinct own "
            f"latent sequences among an agent's top-{n} joint modes: {a['distinct_own_latents_top_n_mean']:.2f}. "
            f"Encodings: std across agents {d['encoding_std_across_agents']:.4f}, mean |value| "
            f"{d['encoding_abs_mean']:.4f}.\n\n" + category_table(d))


def category_table(d: dict[str, Any]) -> str:
    """Markdown table of what each own first-step category does (:func:`diagnose_latents`)."""
    lines = ["| own first latent | share of agents it serves best | mean final position (x ahead, y left; m) |",
             "|---|---|---|"]
    for c, (share, (x, y)) in enumerate(zip(d["category_win_share"], d["category_mean_endpoint_m"], strict=True)):
        lines.append(f"| {c} | {share:.3f} | ({x:.2f}, {y:.2f}) |")
    return "\n".join(lines)


def example_modes(model: SIMMF, ds: DatasetDir, split: str, clique_config: CliqueConfig, num_modes: int = 5,
                  seed: int = 0, prefer_type: Sequence[int] = (int(AgentType.VEHICLE),)) -> dict[str, Any]:
    """One agent's ``num_modes`` most probable modes (world frame) with its history and ground-truth future,
    for a picture: the first sampled agent of a preferred type that has a full future."""
    tm = model.config.time
    index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, 1, tm.horizon_steps, 64, seed)
    former = CliqueFormer(clique_config)
    fallback: dict[str, Any] | None = None
    for smp in index.samples:
        sc = ds.load(split, smp.scene_id)
        batch = build_clique_batch(sc, smp.t, former.form(sc, smp.t).clique_ids, model.config)
        if batch.num_cliques == 0:
            continue
        pred = model.eval().predict(batch, num_modes)
        for i in range(pred.trajectories.shape[0]):
            a = int(pred.scene_agent[i])
            t0, t1 = smp.t - tm.history_frames + 1, smp.t + tm.horizon_steps
            if t1 >= sc.num_timesteps or not sc.valid[a, smp.t + 1:t1 + 1].all():
                continue
            item = {"scene_id": smp.scene_id, "t": smp.t, "agent": sc.agent_ids[a], "type": int(sc.types[a]),
                    "history": sc.states[a, max(t0, 0):smp.t + 1, :2].astype(float),
                    "future": sc.states[a, smp.t + 1:t1 + 1, :2].astype(float),
                    "modes": pred.trajectories[i].numpy(), "probabilities": pred.probabilities[i].numpy(),
                    "valid": pred.mode_valid[i].numpy(), "latents": pred.latents[i].numpy(), "dt": sc.dt}
            if int(sc.types[a]) in prefer_type:
                return item
            fallback = fallback or item
    if fallback is None:
        raise ValueError(f"{ds.root}: no agent with a full future in the sampled timesteps of split {split!r}")
    return fallback
