"""Joint (clique- / scene-level) displacement metrics: mode ``k`` of every agent in a group is one world.

For a group ``g`` with scored members ``M_g`` and world ``k``:

* ``worldADE[g, k] = mean_{a in M_g} ADE_k(a)``, ``worldFDE[g, k] = mean_{a in M_g} FDE_k(a)``
  (Argoverse 2 ``compute_world_ade`` / ``compute_world_fde``);
* ``jointMinADE[g] = min_k worldADE[g, k]`` (``select="ade"``) or ``worldADE[g, argmin_k worldFDE[g, k]]``
  (``select="fde"``); ``jointMinFDE[g] = min_k worldFDE[g, k]`` (AV2 avgMinADE / avgMinFDE);
* ``jointMissRate[g]``: fraction of the members whose FDE exceeds the threshold in the world with the
  smallest ``worldFDE`` (AV2 actorMR).

The benchmark number is the mean over groups. When ``prob [A, K]`` is given, worlds are ranked per group
by the mean of the members' probabilities before keeping the top ``k``. Agents without valid ground
truth are left out of their group's mean; a group with no scored member is NaN (unscored).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from simmf.metrics.common import (
    F64,
    I64,
    GroupValues,
    check_gt_valid,
    check_positive,
    check_pred,
    check_prob,
    errors,
    group_index,
    group_mean,
    nan_argmin,
    select_modes,
    t_check_gt_valid,
    t_check_pred,
    t_check_prob,
    t_errors,
    t_group_index,
    t_group_mean,
    t_nan_argmin,
    t_select_modes,
    t_world_probabilities,
    world_probabilities,
)
from simmf.metrics.displacement import (
    FinalStep,
    MeanOverAgents,
    Select,
    _ade_fde,
    _check_final,
    _check_select,
    _min_of,
    _t_ade_fde,
    _t_min_of,
)


def world_errors(
    pred: ArrayLike,
    gt: ArrayLike,
    group_ids: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    final: FinalStep = "last_valid",
) -> tuple[F64, F64, F64, I64, I64]:
    """``(worldADE [G, k], worldFDE [G, k], per-agent FDE [A, k], inverse [A], groups [G])``.

    The per-agent FDE and ``inverse`` (each agent's row in ``groups``) are returned for miss-rate style
    follow-ups; world ``j`` of a group is its ``j``-th ranked world."""
    _check_final(final)
    p = check_pred(pred)
    a, num_modes = p.shape[:2]
    g, v = check_gt_valid(gt, valid, a, p.shape[2])
    inv, groups = group_index(group_ids, a)
    wp = world_probabilities(check_prob(prob, a, num_modes), inv, groups.size, num_modes)
    p, _ = select_modes(p, None if wp is None else wp[inv], k)
    ade, fde = _ade_fde(errors(p, g), v, final)
    return group_mean(ade, inv, groups.size), group_mean(fde, inv, groups.size), fde, inv, groups


def joint_min_ade(
    pred: ArrayLike,
    gt: ArrayLike,
    group_ids: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    select: Select = "ade",
    final: FinalStep = "last_valid",
) -> GroupValues:
    """Joint minADE per group (m): ``pred [A, K, T, 2]``, ``gt [A, T, 2]``, ``group_ids [A]`` ints."""
    _check_select(select)
    w_ade, w_fde, _, _, groups = world_errors(pred, gt, group_ids, valid, prob, k, final)
    return GroupValues(_min_of("ade", w_ade, w_fde, select), groups)


def joint_min_fde(
    pred: ArrayLike,
    gt: ArrayLike,
    group_ids: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    select: Select = "fde",
    final: FinalStep = "last_valid",
) -> GroupValues:
    """Joint minFDE per group (m); ``select="ade"`` gives the world FDE of the min-worldADE world."""
    _check_select(select)
    w_ade, w_fde, _, _, groups = world_errors(pred, gt, group_ids, valid, prob, k, final)
    return GroupValues(_min_of("fde", w_ade, w_fde, select), groups)


def joint_miss_rate(
    pred: ArrayLike,
    gt: ArrayLike,
    group_ids: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    threshold: float = 2.0,
    final: FinalStep = "last_valid",
) -> GroupValues:
    """AV2 actorMR per group: fraction (0..1) of members with FDE > ``threshold`` (m) in the min-worldFDE
    world."""
    check_positive(threshold, "threshold", "metres")
    _, w_fde, fde, inv, groups = world_errors(pred, gt, group_ids, valid, prob, k, final)
    best = nan_argmin(w_fde, axis=1)  # [G]
    member_fde = np.take_along_axis(fde, best[inv][:, None], axis=1)[:, 0]  # [A]
    miss = np.where(np.isnan(member_fde), np.nan, (member_fde > threshold).astype(np.float64))
    return GroupValues(group_mean(miss, inv, groups.size), groups)


# ---------------------------------------------------------------------------------------- torch
def torch_world_errors(
    pred: Tensor,
    gt: Tensor,
    group_ids: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    final: FinalStep = "last_valid",
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Torch version of :func:`world_errors` -> ``(worldADE [G, k], worldFDE [G, k], FDE [A, k], inverse)``."""
    _check_final(final)
    p = t_check_pred(pred)
    g, v = t_check_gt_valid(gt, valid, p)
    inv, ng = t_group_index(group_ids.to(p.device), p.shape[0])
    wp = t_world_probabilities(t_check_prob(prob, p), inv, ng)
    p, _ = t_select_modes(p, None if wp is None else wp[inv], k)
    ade, fde = _t_ade_fde(t_errors(p, g), v, final)
    return t_group_mean(ade, inv, ng), t_group_mean(fde, inv, ng), fde, inv


def torch_joint_min_ade(
    pred: Tensor,
    gt: Tensor,
    group_ids: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    select: Select = "ade",
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`joint_min_ade` -> ``[G]`` (sorted unique group ids)."""
    _check_select(select)
    w_ade, w_fde, _, _ = torch_world_errors(pred, gt, group_ids, valid, prob, k, final)
    return _t_min_of("ade", w_ade, w_fde, select)


def torch_joint_min_fde(
    pred: Tensor,
    gt: Tensor,
    group_ids: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    select: Select = "fde",
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`joint_min_fde` -> ``[G]``."""
    _check_select(select)
    w_ade, w_fde, _, _ = torch_world_errors(pred, gt, group_ids, valid, prob, k, final)
    return _t_min_of("fde", w_ade, w_fde, select)


def torch_joint_miss_rate(
    pred: Tensor,
    gt: Tensor,
    group_ids: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    threshold: float = 2.0,
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`joint_miss_rate` -> ``[G]``."""
    check_positive(threshold, "threshold", "metres")
    _, w_fde, fde, inv = torch_world_errors(pred, gt, group_ids, valid, prob, k, final)
    best = t_nan_argmin(w_fde, dim=1)
    member = torch.gather(fde, 1, best[inv][:, None])[:, 0]
    miss = torch.where(torch.isnan(member), member, (member > threshold).to(member.dtype))
    return t_group_mean(miss, inv, int(w_fde.shape[0]))


# ---------------------------------------------------------------------------------------- torchmetrics
class _JointMetric(MeanOverAgents):
    """Mean over groups of a per-group value; group ids are local to one ``update`` call. Subclasses
    compute the per-group values ``[G]`` in :meth:`_per_group`."""

    def __init__(self, k: int | None, select: Select | None, final: FinalStep, **kwargs: Any) -> None:
        if select is not None:
            _check_select(select)
        _check_final(final)
        super().__init__(agent_type=None, **kwargs)
        self.k, self.select, self.final = k, select, final

    def _per_group(
        self, pred: Tensor, gt: Tensor, group_ids: Tensor, valid: Tensor | None, prob: Tensor | None
    ) -> Tensor:
        raise NotImplementedError

    def update(
        self,
        pred: Tensor,
        gt: Tensor,
        group_ids: Tensor,
        valid: Tensor | None = None,
        prob: Tensor | None = None,
    ) -> None:
        """``pred [A, K, T, 2]`` (m), ``gt [A, T, 2]``, ``group_ids [A]`` ints, ``valid [A, T]`` bool,
        ``prob [A, K]`` or None."""
        self._accumulate_finite(self._per_group(pred, gt, group_ids, valid, prob))


class JointMinADE(_JointMetric):
    """Joint minADE averaged over groups (m); see :func:`joint_min_ade`."""

    def __init__(
        self, k: int | None = None, select: Select = "ade", final: FinalStep = "last_valid", **kwargs: Any
    ) -> None:
        super().__init__(k, select, final, **kwargs)

    def _per_group(
        self, pred: Tensor, gt: Tensor, group_ids: Tensor, valid: Tensor | None, prob: Tensor | None
    ) -> Tensor:
        sel: Select = "ade" if self.select is None else self.select
        return torch_joint_min_ade(pred, gt, group_ids, valid, prob, self.k, sel, self.final)


class JointMinFDE(_JointMetric):
    """Joint minFDE averaged over groups (m); see :func:`joint_min_fde`."""

    def __init__(
        self, k: int | None = None, select: Select = "fde", final: FinalStep = "last_valid", **kwargs: Any
    ) -> None:
        super().__init__(k, select, final, **kwargs)

    def _per_group(
        self, pred: Tensor, gt: Tensor, group_ids: Tensor, valid: Tensor | None, prob: Tensor | None
    ) -> Tensor:
        sel: Select = "fde" if self.select is None else self.select
        return torch_joint_min_fde(pred, gt, group_ids, valid, prob, self.k, sel, self.final)


class JointMissRate(_JointMetric):
    """AV2 actorMR averaged over groups (fraction); see :func:`joint_miss_rate`."""

    def __init__(
        self, k: int | None = None, threshold: float = 2.0, final: FinalStep = "last_valid", **kwargs: Any
    ) -> None:
        super().__init__(k, None, final, **kwargs)
        self.threshold = float(threshold)

    def _per_group(
        self, pred: Tensor, gt: Tensor, group_ids: Tensor, valid: Tensor | None, prob: Tensor | None
    ) -> Tensor:
        return torch_joint_miss_rate(pred, gt, group_ids, valid, prob, self.k, self.threshold, self.final)
