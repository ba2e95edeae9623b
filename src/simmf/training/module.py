"""The Lightning module around :class:`~simmf.model.simmf.SIMMF` (loss in training; loss and the evaluator's
own minADE_5 in validation)."""

from __future__ import annotations

from typing import Any

import lightning as L
import numpy as np
import torch
from torch import Tensor

from simmf.metrics.suite import EvalArrays, best_of_n, scored_agents
from simmf.model.batch import CliqueBatch
from simmf.model.config import ModelConfig
from simmf.model.frames import agent_to_world
from simmf.model.inference import Forecast, forecast
from simmf.model.simmf import SIMMF
from simmf.training.checkpoint import checkpoint_metadata, dataset_source
from simmf.training.config import TrainConfig

#: Modes predicted in validation: ``simmf evaluate``'s default ``--modes``, so ``val/min_ade_5`` is the
#: evaluator's ``min_ade_5`` (the best of the 5 most probable of these modes).
VAL_NUM_MODES = 10


def future_world(batch: CliqueBatch) -> tuple[Tensor, Tensor]:
    """Ground-truth future of the target agents in world coordinates: ``([A_t, T, 2] f64, [A_t, T] bool)``."""
    t = batch.target_index
    world = agent_to_world(batch.fut[t, :, :2], batch.pos0[t], batch.heading0[t], batch.anchor[batch.agent_item[t]])
    return world, batch.fut_mask[t]


def validation_arrays(batch: CliqueBatch, f: Forecast) -> EvalArrays:
    """The evaluator's :class:`EvalArrays` of a validation batch: its target agents that the evaluation
    protocol scores (:func:`~simmf.metrics.suite.scored_agents`), with the forecast ``f``; no maps (the
    off-road rate is not computed in validation)."""
    t = batch.target_index
    gt, fut_mask = future_world(batch)
    keep = scored_agents(batch.hist_mask[t].cpu().numpy(), fut_mask.cpu().numpy())
    hist_last = batch.hist[t, -1].double()
    anchor = batch.anchor[batch.agent_item[t]]
    arrays = EvalArrays(
        pred=f.trajectories, headings=f.headings, prob=f.probabilities, gt=gt.cpu().numpy(),
        types=batch.types[t].cpu().numpy().astype(np.int64), sizes=batch.sizes[t].double().cpu().numpy(),
        sample=f.item, clique=f.clique_ids, heading0=batch.heading0[t].double().cpu().numpy(),
        speed0=torch.hypot(hist_last[:, 3], hist_last[:, 4]).cpu().numpy(),
        xy0=(batch.pos0[t].double() + anchor).cpu().numpy(), map_key=np.full(t.numel(), -1, np.int64),
        dt=batch.dt, horizon_steps=int(batch.fut.shape[1]))
    return arrays.subset(keep)


class SIMMFModule(L.LightningModule):
    """Trains one :class:`SIMMF` configuration. ``train_config`` is used as given (its dict form is saved as
    the hyperparameters and, with the resolved model config, in every checkpoint); ``model_config`` is the
    resolved model config (``train_config.model_config()`` when not given)."""

    def __init__(self, train_config: TrainConfig, model_config: ModelConfig | None = None) -> None:
        super().__init__()
        self.save_hyperparameters({"train_config": train_config.to_dict()})
        self.train_cfg = train_config
        self.model_cfg = model_config if model_config is not None else train_config.model_config()
        self.model = SIMMF(self.model_cfg)
        self._wall_before_s = 0.0  # training wall time (seconds) of the runs this one resumed
        self._fit_start: float | None = None

    @property
    def train_wall_s(self) -> float:
        """Training wall time in seconds, summed over this fit and every run it resumed (kept in checkpoints
        as ``simmf_train_wall_s``), so a killed-and-resumed run reports what it cost in all."""
        import time

        now = time.perf_counter() - self._fit_start if self._fit_start is not None else 0.0
        return self._wall_before_s + now

    def on_fit_start(self) -> None:
        import time

        self._fit_start = time.perf_counter()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self._wall_before_s = float(checkpoint.get("simmf_train_wall_s", 0.0))

    def transfer_batch_to_device(self, batch: Any, device: torch.device, dataloader_idx: int) -> Any:
        return batch.to(device) if isinstance(batch, CliqueBatch) else super().transfer_batch_to_device(
            batch, device, dataloader_idx)

    def training_step(self, batch: CliqueBatch, batch_idx: int) -> Tensor:
        out = self.model.loss(batch, step=self.global_step)
        n = max(batch.num_cliques, 1)
        self.log("train/loss", out["total"], prog_bar=True, batch_size=n)
        self.log("train/min_ade", out["min_ade"], prog_bar=True, batch_size=n)
        self.log_dict({f"train/{k}": v for k, v in out.items() if k not in ("total", "min_ade")}, batch_size=n)
        return out["total"]

    def validation_step(self, batch: CliqueBatch, batch_idx: int) -> None:
        out = self.model.loss(batch, step=self.global_step)
        n = max(batch.num_cliques, 1)
        self.log("val/loss", out["total"], prog_bar=True, batch_size=n, sync_dist=True)
        arrays = validation_arrays(batch, forecast(self.model, batch, VAL_NUM_MODES))
        if arrays.num_agents:  # the epoch value is the mean over all scored agents, as the evaluator's
            self.log("val/min_ade_5", best_of_n("min_ade", arrays, 5), prog_bar=True, batch_size=arrays.num_agents,
                     sync_dist=True)

    def configure_optimizers(self) -> Any:
        oc = self.train_cfg.optim
        opt = torch.optim.Adam(self.parameters(), lr=oc.lr, weight_decay=oc.weight_decay)
        per_epoch = torch.optim.lr_scheduler.ExponentialLR(opt, oc.lr_decay_per_epoch)
        scheds: list[dict[str, Any]] = [{"scheduler": per_epoch, "interval": "epoch"}]
        if oc.lr_decay_per_step != 1.0:  # chained: both multiply the current rate
            scheds.append({"scheduler": torch.optim.lr_scheduler.ExponentialLR(opt, oc.lr_decay_per_step),
                           "interval": "step"})
        return [opt], scheds

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["simmf"] = checkpoint_metadata(self.train_cfg.to_dict(), self.model_cfg.to_dict(),
                                                  dataset_source(self.train_cfg.data.root))
        checkpoint["simmf_train_wall_s"] = self.train_wall_s
