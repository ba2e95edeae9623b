"""Marginal displacement metrics: minADE_k / minFDE_k, ScePT's per-step FDE@t and ScePT's "ADE".

Definitions (``e[a, k, t] = ||pred[a, k, t] - gt[a, t]||_2`` in metres; see ``docs/METRICS.md``):

* ``ADE_k(a)`` = mean of ``e[a, k, t]`` over the valid steps of agent ``a``;
* ``FDE_k(a)`` = ``e[a, k, t_f]`` with ``t_f`` the agent's last valid step (``final="last_valid"``,
  the default) or the last horizon step, the agent being unscored when it is invalid there
  (``final="horizon"``);
* ``minADE_k`` / ``minFDE_k``: the minimum over the top-``k`` modes (ranked by ``prob`` when it is given,
  as the nuScenes devkit does; the first ``k`` modes otherwise). ``select="fde"`` gives Argoverse's
  minADE: the ADE *of the mode with the smallest FDE*;
* ``FDE@t`` (ScePT, the paper's Table 2): ``min_k e[a, k, t]`` taken independently at each step;
* ScePT "ADE": ``min_k sqrt(sum_t e[a, k, t]^2) / n_valid`` (Frobenius norm over the horizon divided by
  its length; about 0.4x the standard ADE for linearly growing error).

Every function has a numpy reference and a torch counterpart (``torch_*``); the ``torchmetrics``
classes accumulate the torch versions over batches.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from simmf.metrics.common import (
    F64,
    B,
    SumCountMetric,
    check_gt_valid,
    check_positive,
    check_pred,
    errors,
    nan_min,
    pick_by_min,
    prepare,
    t_errors,
    t_nan_min,
    t_pick_by_min,
    t_prepare,
    t_type_mask,
)
from simmf.scene.types import AgentType

FinalStep = Literal["last_valid", "horizon"]
Select = Literal["ade", "fde"]


def _check_select(select: str) -> None:
    if select not in ("ade", "fde"):
        raise ValueError(f"'select' must be 'ade' or 'fde', got {select!r}")


def _check_final(final: str) -> None:
    if final not in ("last_valid", "horizon"):
        raise ValueError(f"'final' must be 'last_valid' or 'horizon', got {final!r}")


# ---------------------------------------------------------------------------------------- numpy
def _ade_fde(e: F64, valid: B, final: str) -> tuple[F64, F64]:
    """Per-mode ADE and FDE ``[A, K]`` from errors ``e [A, K, T]``; NaN for unscored agents."""
    t = e.shape[2]
    n = valid.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ade = np.where((n > 0)[:, None], (e * valid[:, None]).sum(axis=2) / np.maximum(n, 1)[:, None], np.nan)
    if final == "horizon":
        fde = np.where(valid[:, -1:], e[:, :, -1], np.nan)
    else:
        last = t - 1 - np.argmax(valid[:, ::-1], axis=1)
        fde = np.take_along_axis(e, last[:, None, None], axis=2)[..., 0]
        fde = np.where((n > 0)[:, None], fde, np.nan)
    return ade, fde


def ade_fde_per_mode(
    pred: ArrayLike, gt: ArrayLike, valid: ArrayLike | None = None, final: FinalStep = "last_valid"
) -> tuple[F64, F64]:
    """Per-mode ``(ADE, FDE)``, each ``[A, K]`` (m); NaN rows for agents without valid ground truth."""
    _check_final(final)
    p = check_pred(pred)
    g, v = check_gt_valid(gt, valid, p.shape[0], p.shape[2])
    return _ade_fde(errors(p, g), v, final)


def _min_of(metric: Select, ade: F64, fde: F64, select: Select) -> F64:
    """``[R]`` (R agents, or groups for the joint metrics): min over modes of ``metric`` ("ade" / "fde")
    when ``select == metric``, else the ``metric`` of the mode minimising the other one; ``ade`` / ``fde``
    are ``[R, k]`` (m)."""
    values, other = (ade, fde) if metric == "ade" else (fde, ade)
    return nan_min(values, axis=1) if select == metric else pick_by_min(values, other)


def min_ade(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    select: Select = "ade",
    final: FinalStep = "last_valid",
) -> F64:
    """minADE_k per agent ``[A]`` (m).

    Args:
        pred: ``[A, K, T, 2]`` predictions (m). gt: ``[A, T, 2]``. valid: ``[A, T]`` bool or None.
        prob: ``[A, K]`` mode scores; when given the modes are ranked by it (descending, stable) before
            keeping the top ``k`` (nuScenes). Without it the first ``k`` modes are used (best-of-N).
        k: number of modes (None = all K; must not exceed K).
        select: ``"ade"``: min over modes of the ADE (nuScenes, ScePT-style best-of-N);
            ``"fde"``: ADE of the min-FDE mode (Argoverse 1/2).
        final: which step defines the FDE used by ``select="fde"`` (see module docstring).
    """
    _check_select(select)
    _check_final(final)
    p, g, v = prepare(pred, gt, valid, prob, k)
    ade, fde = _ade_fde(errors(p, g), v, final)
    return _min_of("ade", ade, fde, select)


def min_fde(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
    select: Select = "fde",
    final: FinalStep = "last_valid",
) -> F64:
    """minFDE_k per agent ``[A]`` (m); ``select="ade"`` gives the FDE of the min-ADE mode instead.
    Arguments as :func:`min_ade`."""
    _check_select(select)
    _check_final(final)
    p, g, v = prepare(pred, gt, valid, prob, k)
    ade, fde = _ade_fde(errors(p, g), v, final)
    return _min_of("fde", ade, fde, select)


def horizon_steps(horizons_s: Sequence[float], dt: float, num_steps: int) -> list[int]:
    """0-based step indices of horizons (s): ``round(h / dt) - 1`` (1 s at dt 0.5 s -> step 1).

    Raises ``ValueError`` when a horizon is not a whole number of steps or lies beyond ``num_steps``."""
    check_positive(dt, "dt", "seconds")
    out = []
    for h in horizons_s:
        r = h / dt
        s = round(r)
        if abs(r - s) > 1e-6 or s < 1:
            raise ValueError(f"horizon {h} s is not a positive whole number of steps of dt={dt} s")
        if s > num_steps:
            raise ValueError(f"horizon {h} s (step {s}) is beyond the predicted {num_steps} steps of {dt} s")
        out.append(s - 1)
    return out


def fde_at_steps(
    pred: ArrayLike,
    gt: ArrayLike,
    steps: Sequence[int],
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
) -> F64:
    """ScePT's FDE@t: ``min_k e[a, k, t]`` at each requested 0-based step, **independently per step**
    (the minimising mode may differ between steps). Returns ``[A, S]`` (m), NaN where ``gt`` is invalid."""
    p, g, v = prepare(pred, gt, valid, prob, k)
    st = np.asarray(list(steps), dtype=np.int64)
    if st.size and (st.min() < 0 or st.max() >= p.shape[2]):
        raise ValueError(f"'steps' must lie in [0, {p.shape[2] - 1}], got {st.tolist()}")
    e = errors(p, g)[:, :, st].min(axis=1)
    return np.where(v[:, st], e, np.nan)


def fde_at_horizons(
    pred: ArrayLike,
    gt: ArrayLike,
    dt: float = 0.5,
    horizons_s: Sequence[float] = (1.0, 2.0, 3.0, 4.0),
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
) -> F64:
    """:func:`fde_at_steps` at horizons in seconds (Table 2: 1/2/3/4 s = steps 1/3/5/7 at dt 0.5 s)."""
    t = check_pred(pred).shape[2]
    return fde_at_steps(pred, gt, horizon_steps(horizons_s, dt, t), valid, prob, k)


def scept_ade(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None = None,
    prob: ArrayLike | None = None,
    k: int | None = None,
) -> F64:
    """ScePT's "ADE" per agent ``[A]``: ``min_k sqrt(sum_{valid t} e^2) / n_valid`` (m). Not the
    standard ADE: kept only to compare with numbers produced by ScePT's ``eval_loss``."""
    p, g, v = prepare(pred, gt, valid, prob, k)
    e = errors(p, g)
    n = v.sum(axis=1)
    fro = np.sqrt((e**2 * v[:, None]).sum(axis=2)).min(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, fro / np.maximum(n, 1), np.nan)


# ---------------------------------------------------------------------------------------- torch
def _t_ade_fde(e: Tensor, valid: Tensor, final: str) -> tuple[Tensor, Tensor]:
    t = e.shape[2]
    n = valid.sum(dim=1)
    nan = torch.full_like(e[:, :, 0], float("nan"))
    ade = (e * valid[:, None]).sum(dim=2) / n.clamp_min(1)[:, None].to(e.dtype)
    ade = torch.where((n > 0)[:, None], ade, nan)
    if final == "horizon":
        fde = torch.where(valid[:, -1:], e[:, :, -1], nan)
    else:
        last = t - 1 - torch.argmax(valid.flip(1).to(torch.int8), dim=1)
        fde = torch.gather(e, 2, last[:, None, None].expand(-1, e.shape[1], 1))[..., 0]
        fde = torch.where((n > 0)[:, None], fde, nan)
    return ade, fde


def _t_min_of(metric: Select, ade: Tensor, fde: Tensor, select: Select) -> Tensor:
    """Torch counterpart of :func:`_min_of`."""
    values, other = (ade, fde) if metric == "ade" else (fde, ade)
    return t_nan_min(values, dim=1) if select == metric else t_pick_by_min(values, other)


def torch_min_ade(
    pred: Tensor,
    gt: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    select: Select = "ade",
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`min_ade` -> ``[A]``."""
    _check_select(select)
    _check_final(final)
    p, g, v = t_prepare(pred, gt, valid, prob, k)
    ade, fde = _t_ade_fde(t_errors(p, g), v, final)
    return _t_min_of("ade", ade, fde, select)


def torch_min_fde(
    pred: Tensor,
    gt: Tensor,
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
    select: Select = "fde",
    final: FinalStep = "last_valid",
) -> Tensor:
    """Torch version of :func:`min_fde` -> ``[A]``."""
    _check_select(select)
    _check_final(final)
    p, g, v = t_prepare(pred, gt, valid, prob, k)
    ade, fde = _t_ade_fde(t_errors(p, g), v, final)
    return _t_min_of("fde", ade, fde, select)


def torch_fde_at_steps(
    pred: Tensor,
    gt: Tensor,
    steps: Sequence[int],
    valid: Tensor | None = None,
    prob: Tensor | None = None,
    k: int | None = None,
) -> Tensor:
    """Torch version of :func:`fde_at_steps` -> ``[A, S]``."""
    p, g, v = t_prepare(pred, gt, valid, prob, k)
    st = torch.as_tensor(list(steps), dtype=torch.long, device=p.device)
    if st.numel() and (int(st.min()) < 0 or int(st.max()) >= p.shape[2]):
        raise ValueError(f"'steps' must lie in [0, {p.shape[2] - 1}], got {st.tolist()}")
    e = t_errors(p, g)[:, :, st].min(dim=1).values
    return torch.where(v[:, st], e, torch.full_like(e, float("nan")))


def torch_scept_ade(
    pred: Tensor, gt: Tensor, valid: Tensor | None = None, prob: Tensor | None = None, k: int | None = None
) -> Tensor:
    """Torch version of :func:`scept_ade` -> ``[A]``."""
    p, g, v = t_prepare(pred, gt, valid, prob, k)
    e = t_errors(p, g)
    n = v.sum(dim=1)
    fro = torch.sqrt((e**2 * v[:, None]).sum(dim=2)).min(dim=1).values
    out = fro / n.clamp_min(1).to(fro.dtype)
    return torch.where(n > 0, out, torch.full_like(out, float("nan")))


# ---------------------------------------------------------------------------------------- torchmetrics
class MeanOverAgents(SumCountMetric):
    """Base class: accumulates a per-agent value (``[A]`` or ``[A, S]``) and returns its mean over the
    scored (finite) agents seen so far. ``agent_type`` restricts the metric to one :class:`AgentType`
    (then ``update`` needs ``agent_types``)."""

    def __init__(self, agent_type: AgentType | None = None, num_values: int | None = None, **kwargs: Any) -> None:
        super().__init__(num_values=num_values, **kwargs)
        self.agent_type = None if agent_type is None else AgentType.parse(agent_type)

    def _accumulate(self, values: Tensor, agent_types: Tensor | None) -> None:
        keep = t_type_mask(agent_types, self.agent_type, values.shape[0], values.device)
        self._accumulate_finite(values[keep])


class _MarginalMetric(MeanOverAgents):
    """A :class:`MeanOverAgents` fed per batch with ``(pred, gt, valid, prob, agent_types)``; subclasses
    turn the batch into per-agent values ``[A]`` / ``[A, S]`` in :meth:`_per_agent`."""

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        raise NotImplementedError

    def update(
        self,
        pred: Tensor,
        gt: Tensor,
        valid: Tensor | None = None,
        prob: Tensor | None = None,
        agent_types: Tensor | None = None,
    ) -> None:
        """``pred [A, K, T, 2]`` (m), ``gt [A, T, 2]``, ``valid [A, T]`` bool, ``prob [A, K]`` or None,
        ``agent_types [A]`` (needed when the metric is restricted to an ``agent_type``)."""
        self._accumulate(self._per_agent(pred, gt, valid, prob), agent_types)


class _MinDisplacement(_MarginalMetric):
    """Shared state of :class:`MinADE` / :class:`MinFDE`: ``k``, ``select``, ``final`` (checked)."""

    def __init__(
        self, k: int | None, select: Select, final: FinalStep, agent_type: AgentType | None, **kwargs: Any
    ) -> None:
        _check_select(select)
        _check_final(final)
        super().__init__(agent_type=agent_type, **kwargs)
        self.k, self.select, self.final = k, select, final


class MinADE(_MinDisplacement):
    """minADE_k averaged over agents (m); see :func:`min_ade`."""

    def __init__(
        self,
        k: int | None = None,
        select: Select = "ade",
        final: FinalStep = "last_valid",
        agent_type: AgentType | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(k, select, final, agent_type, **kwargs)

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        return torch_min_ade(pred, gt, valid, prob, self.k, self.select, self.final)


class MinFDE(_MinDisplacement):
    """minFDE_k averaged over agents (m); see :func:`min_fde`."""

    def __init__(
        self,
        k: int | None = None,
        select: Select = "fde",
        final: FinalStep = "last_valid",
        agent_type: AgentType | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(k, select, final, agent_type, **kwargs)

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        return torch_min_fde(pred, gt, valid, prob, self.k, self.select, self.final)


class FDEAtHorizons(_MarginalMetric):
    """ScePT-style FDE@t at several horizons; ``compute()`` returns ``[S]`` (m), one per horizon, each
    averaged over the agents valid at that step. See :func:`fde_at_steps`."""

    def __init__(
        self,
        horizons_s: Sequence[float] = (1.0, 2.0, 3.0, 4.0),
        dt: float = 0.5,
        k: int | None = None,
        agent_type: AgentType | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(agent_type=agent_type, num_values=len(horizons_s), **kwargs)
        self.horizons_s, self.dt, self.k = tuple(float(h) for h in horizons_s), float(dt), k

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        steps = horizon_steps(self.horizons_s, self.dt, int(pred.shape[2]))
        return torch_fde_at_steps(pred, gt, steps, valid, prob, self.k)


class ScePTADE(_MarginalMetric):
    """ScePT's non-standard "ADE" averaged over agents (m); see :func:`scept_ade`."""

    def __init__(self, k: int | None = None, agent_type: AgentType | None = None, **kwargs: Any) -> None:
        super().__init__(agent_type=agent_type, **kwargs)
        self.k = k

    def _per_agent(self, pred: Tensor, gt: Tensor, valid: Tensor | None, prob: Tensor | None) -> Tensor:
        return torch_scept_ade(pred, gt, valid, prob, self.k)
