"""Loss terms (no parameters). Weights and annealing schedules come from
:class:`~simmf.model.config.LossConfig`; :meth:`simmf.model.simmf.SIMMF.loss` combines them::

    total = trajectory_weight * matching + heading_weight * heading
            + kl_weight(step) * kl + collision_weight(step) * collision

* **matching**: for every clique and decoded joint mode ``b``, the sum over its agents of the mean
  displacement (m) over valid future steps (agent frame), weighted by the posterior probability of
  the mode renormalised over the decoded modes (gradient flows into the weights, so the posterior
  learns which latent sequence explains the future), averaged over agents with a future;
* **kl**: ``KL(q || p)`` of each latent step's joint table, averaged over the beam's parent
  hypotheses (posterior weights) and summed over latent steps, averaged over cliques;
* **collision**: ``sigmoid(-alpha (d_ij - margin))`` on the signed distance ``d_ij`` (m) between every
  ordered pair of predicted agents of a clique at every step (agents approximated by three discs
  along their length), weighted by the (detached) posterior mode weights, summed over pairs,
  averaged over steps and agents: the scene-consistency penalty;
* **ranking** (``LossConfig.ranking_weight``): the cross-entropy of the prior's and the posterior's
  distributions over the decoded joint modes towards each clique's lowest-loss mode
  (:func:`best_mode_ranking`), averaged over the cliques with a future.
"""

from __future__ import annotations

import torch
from torch import Tensor

from simmf.model.frames import wrap_angle as wrap_angle


def safe_norm(v: Tensor, eps: float = 1e-9) -> Tensor:
    """``|v|`` over the last axis with a finite gradient at 0."""
    return torch.sqrt((v * v).sum(-1) + eps)


def displacement_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean L2 displacement (m) over valid steps. ``pred [A, B, T, 2]``, ``target [A, T, 2]``,
    ``mask [A, T]`` -> ``[A, B]`` (0 for agents without valid steps)."""
    d = safe_norm(pred - target[:, None]) * mask[:, None].to(pred.dtype)
    return d.sum(-1) / mask.sum(-1).clamp(min=1)[:, None].to(pred.dtype)


def heading_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean absolute wrapped heading error (rad). ``pred [A, B, T]``, ``target [A, T]`` -> ``[A, B]``."""
    d = wrap_angle(pred - target[:, None]).abs() * mask[:, None].to(pred.dtype)
    return d.sum(-1) / mask.sum(-1).clamp(min=1)[:, None].to(pred.dtype)


def disc_centers(pos: Tensor, heading: Tensor, size: Tensor) -> tuple[Tensor, Tensor]:
    """Three discs covering an oriented box: ``pos [..., 2]``, ``heading [...]``, ``size [..., 2]``
    (length, width) -> (centres ``[..., 3, 2]``, radius ``[...]`` = width / 2)."""
    off = ((size[..., 0] - size[..., 1]) / 2).clamp(min=0.0)
    k = torch.tensor([-1.0, 0.0, 1.0], dtype=pos.dtype, device=pos.device)
    d = off[..., None] * k  # [..., 3]
    c = pos[..., None, :] + d[..., None] * torch.stack([torch.cos(heading), torch.sin(heading)], -1)[..., None, :]
    return c, size[..., 1] / 2


def signed_distance(p_i: Tensor, th_i: Tensor, s_i: Tensor, p_j: Tensor, th_j: Tensor, s_j: Tensor) -> Tensor:
    """Approximate signed distance (m, < 0 when overlapping) between two agents (disc covers).
    Positions ``[..., 2]``, headings ``[...]``, sizes ``[..., 2]`` (broadcastable) -> ``[...]``."""
    ci, ri = disc_centers(p_i, th_i, s_i)
    cj, rj = disc_centers(p_j, th_j, s_j)
    d = safe_norm(ci[..., :, None, :] - cj[..., None, :, :])  # [..., 3, 3]
    return d.flatten(-2).min(-1).values - ri - rj


def collision_penalty(sd: Tensor, alpha: float, margin: float) -> Tensor:
    """``sigmoid(-alpha (sd - margin))``: ~1 when overlapping, ~0 when apart."""
    return torch.sigmoid(-alpha * (sd - margin))


def frobenius_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """ScePT's per-mode matching norm: ``||M * (pred - target)||_F`` over (steps, x/y) in metres.
    ``pred [A, B, T, 2]``, ``target [A, T, 2]``, ``mask [A, T]`` -> ``[A, B]``."""
    d = (pred - target[:, None]) * mask[:, None, :, None].to(pred.dtype)
    return torch.sqrt((d * d).sum((-1, -2)) + 1e-9)


def cvar_weights(prob: Tensor, loss: Tensor, gamma: float) -> Tensor:
    """ScePT's CVaR re-weighting of mode probabilities at level ``gamma`` in (0, 1].

    ``prob [..., B]`` (each row sums to 1; 0 for invalid modes), ``loss [..., B]`` (per-mode loss).
    Modes are visited in ascending loss; each receives ``min(prob / gamma, 1 - mass so far)`` until the
    mass reaches 1: the expectation of the loss over its best ``gamma`` quantile. ``gamma = 1`` gives
    ``prob``; ``gamma -> 0`` puts all the mass on the lowest-loss mode (winner-takes-all). Gradients
    flow into ``prob`` (the loss order is treated as fixed)."""
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"cvar_weights: gamma must be in (0, 1], got {gamma}")
    order = torch.argsort(loss.detach(), dim=-1, stable=True)
    p_sorted = torch.gather(prob, -1, order) / gamma
    cum = torch.cumsum(p_sorted, -1).clamp(max=1.0)
    prev = torch.cat([torch.zeros_like(cum[..., :1]), cum[..., :-1]], -1)
    w_sorted = cum - prev
    return torch.zeros_like(w_sorted).scatter(-1, order, w_sorted)


def fit_most_probable_only(loss: Tensor, score: Tensor) -> Tensor:
    """``loss [..., B]`` with the gradient kept only for each row's most probable mode (argmax of
    ``score [..., B]``); the other modes' losses still count, detached (ScePT late in training)."""
    top = torch.nn.functional.one_hot(score.argmax(-1), loss.shape[-1]).to(torch.bool)
    return torch.where(top, loss, loss.detach())


def best_mode_ranking(score: Tensor, loss: Tensor, valid: Tensor) -> Tensor:
    """Cross-entropy ``-log softmax(score)[b*]`` of each row's lowest-loss valid mode ``b*`` over its valid
    modes: ``score [..., B]`` (log-probabilities of the decoded modes, unnormalised), ``loss [..., B]``
    (the target order only; no gradient), ``valid [..., B]`` -> ``[...]``; 0 for rows with fewer than two
    valid modes. Trains a distribution over the decoded modes to rank the mode that fits best first."""
    neg = torch.finfo(score.dtype).min
    logp = torch.log_softmax(torch.where(valid, score, torch.full_like(score, neg)), -1)
    best = torch.where(valid, loss.detach(), torch.full_like(loss, float("inf"))).argmin(-1, keepdim=True)
    ce = -logp.gather(-1, best)[..., 0]
    return torch.where(valid.sum(-1) >= 2, ce, torch.zeros_like(ce))


def tracking_loss(traj: Tensor, ref: Tensor, mode_valid: Tensor) -> Tensor:
    """ScePT's tracking term: mean distance (m) between each rollout ``traj [A, B, T, 2]`` and its guide
    waypoints ``ref [A, B, T, 2]``, averaged over steps, the valid modes ``mode_valid [A, B]`` and agents.
    Zero exactly when every valid rollout follows its guide."""
    gap = torch.linalg.vector_norm(traj - ref, dim=-1).mean(-1)  # [A, B]
    vm = mode_valid.to(gap.dtype)
    return ((gap * vm).sum(-1) / vm.sum(-1).clamp(min=1)).mean() if gap.numel() else gap.new_zeros(())


def scept_tracking_loss(traj: Tensor, ref: Tensor, type_id: Tensor) -> Tensor:
    """ScePT's tracking term for one decoded hypothesis: ``traj [A, T, 2]`` rollout positions, ``ref [A, T, 2]``
    guide waypoints (agent frames, m), ``type_id [A]`` agent types. Per type and policy step ``s < T - 1`` (the
    gaps the policy reads before its next action), the norm of the gaps over all the type's agents and x/y,
    divided by their number, summed over steps and types. Zero exactly when the rollout follows the guide."""
    gap = (traj[:, :-1] - ref[:, :-1])  # [A, T-1, 2]
    total = gap.new_zeros(())
    for ty in torch.unique(type_id):
        sel = type_id == ty
        total = total + torch.linalg.vector_norm(gap[sel], dim=(0, 2)).sum() / sel.sum()
    return total
