"""Miss rate at a distance threshold (default 2 m), in the nuScenes and the Argoverse 2 definitions.

* ``mode="max_dist"`` (nuScenes ``MissRateTopK``): a mode misses when its **maximum** pointwise L2 error
  over the valid steps is ``>= threshold``; the agent misses when every one of its top-``k`` modes
  (ranked by ``prob``) misses.
* ``mode="fde"`` (Argoverse 2 ``compute_is_missed_prediction``): the agent misses when the FDE of its
  best (min-FDE) mode among the top ``k`` is ``> threshold``.

Per-agent results are 1.0 (miss), 0.0 (hit) or NaN (no valid ground truth).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from simmf.metrics.common import F64, check_positive, errors, nan_min, prepare, t_errors, t_nan_min, t_prepare
from simmf.metrics.displacement import FinalStep, _ade_fde, _check_final, _MarginalMetric, _t_ade_fde
from simmf.scene.types import AgentType

MissMode = Literal["max_dist", "fde"]


def _check_mode(mode: str, threshold: float) -> None:
    if mode not in ("max_dist", "fde"):
        raise ValueError(f"'mode' must be 'max_dist' (nuScenes) or 'fde' (Argoverse 2), got {mode!r}")
    check_positive(threshold, "threshold", "metres")


def miss_rate(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    mode: MissMode = "max_dist",
    threshold: float = 2.0,
    final: FinalStep = "last_valid",
) -> F64:
    """Per-agent miss indicator ``[A]`` (1 miss / 0 hit / NaN unscored); its mean is the miss rate.

    Args:
        pred: ``[A, K, T, 2]`` (m). gt: ``[A, T, 2]``. valid: ``[A, T]`` bool. prob: ``[A, K]`` or None.
        k: top-k modes (ranked by ``prob`` when given). mode: ``"max_dist"`` or ``"fde"`` (module doc).
        threshold: metres. final: FDE step for ``mode="fde"`` (see :mod:`simmf.metrics.displacement`).
    """
    _check_mode(mode, threshold)
    _check_final(final)
    p, g, v = prepare(pred, gt, valid, prob, k)
    e = errors(p, g)
    scored = v.any(axis=1)
    if mode == "max_dist":
        mx = np.where(v[:, None], e, -np.inf).max(axis=2)  # [A, K]
        missed = (mx >= threshold).all(axis=1)
    else:
        _, fde = _ade_fde(e, v, final)
        best = nan_min(fde, axis=1)
        scored = np.isfinite(best)
        missed = best > threshold
    return np.where(scored, missed.astype(np.float64), np.nan)


def torch_miss_rate(
    pred: Tensor,
    gt: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    mode: MissMode = "max_dist",
    threshold: float = 2.0,
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`miss_rate` -> ``[A]``."""
    _check_mode(mode, threshold)
    _check_final(final)
    p, g, v = t_prepare(pred, gt, valid, prob, k)
    e = t_errors(p, g)
    scored = v.any(dim=1)
    if mode == "max_dist":
        mx = torch.where(v[:, None], e, torch.full_like(e, -float("inf"))).amax(dim=2)
        missed = (mx >= threshold).all(dim=1)
    else:
        _, fde = _t_ade_fde(e, v, final)
        best = t_nan_min(fde, dim=1)
        scored = torch.isfinite(best)
        missed = best > threshold
    out = missed.to(p.dtype)
    return torch.where(scored, out, torch.full_like(out, float("nan")))


class MissRate(_MarginalMetric):
    """Miss rate (fraction in [0, 1]) over agents; see :func:`miss_rate`."""

    def __init__(
        self,
        k: int | None = None,
        mode: MissMode = "max_dist",
        threshold: float = 2.0,
        final: FinalStep = "last_valid",
        agent_type: AgentType | None = None,
        **kwargs: Any,
    ) -> None:
        _check_mode(mode, threshold)
        _check_final(final)
        super().__init__(agent_type=agent_type, **kwargs)
        self.k, self.mode, self.threshold, self.final = k, mode, float(threshold), final

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        return torch_miss_rate(pred, gt, valid, prob, self.k, self.mode, self.threshold, self.final)
