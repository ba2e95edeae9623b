"""``train(config)``: one command from a :class:`~simmf.training.config.TrainConfig` to checkpoints.

Output directory layout (``config.out_dir``)::

    config.yaml            the resolved configuration
    checkpoints/last.ckpt  written atomically at every epoch end (and when a time budget stops training)
    checkpoints/best.ckpt  lowest validation loss
    logs/                  CSV logs (metrics.csv) and, when tensorboard is installed, TensorBoard events

With ``resume: true`` (default) a run whose ``last.ckpt`` exists continues from it, so an interrupted
training loses at most the work since the last checkpoint.
"""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path
from typing import Any

import lightning as L
import yaml
from lightning.pytorch.callbacks import ModelCheckpoint, TQDMProgressBar
from lightning.pytorch.loggers import CSVLogger

from simmf.sources.dataset_dir import DatasetDir
from simmf.training.checkpoint import AtomicCheckpointIO, read_checkpoint
from simmf.training.config import TrainConfig
from simmf.training.data import CliqueSampleDataset, EpochShuffleSampler, make_loader, samples_per_batch
from simmf.training.module import SIMMFModule


@dataclasses.dataclass
class TrainResult:
    out_dir: Path
    last_checkpoint: Path
    best_checkpoint: Path | None
    epochs: int
    steps: int
    wall_time_s: float
    train_samples: int
    val_samples: int
    metrics: dict[str, float]
    batch_size: int = 0  # samples per batch actually used (data.cliques_per_batch may set it)


def train(cfg: TrainConfig) -> TrainResult:
    """Train ``cfg`` (see module docstring). Raises ``ValueError`` for an empty or missing dataset."""

    if not cfg.data.root:
        raise ValueError("train config field 'data.root': a dataset directory is required")
    ds = DatasetDir(cfg.data.root)  # opened once (clear error for a missing / non-dataset path)
    L.seed_everything(cfg.trainer.seed, workers=True, verbose=False)
    out = Path(cfg.out_dir)
    refuse_changed_config(out, cfg)  # before anything is written into an existing run folder
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    mcfg, ccfg = cfg.model_config(), cfg.clique_config()  # resolved once, here
    d = cfg.data
    train_ds = CliqueSampleDataset(ds, d.train_split, mcfg, ccfg, d.sample_stride, d.max_train_samples,
                                   d.scene_cache_size, cfg.trainer.seed, d.keep_built_samples)
    val_ds = None
    if d.val_split and d.val_split in ds.splits:
        val_ds = CliqueSampleDataset(ds, d.val_split, mcfg, ccfg, d.sample_stride, d.max_val_samples,
                                     d.scene_cache_size, cfg.trainer.seed)
    batch_size = d.batch_size
    if d.cliques_per_batch:
        probe_seed = cfg.trainer.seed if d.cliques_probe_seed is None else d.cliques_probe_seed
        batch_size = samples_per_batch(train_ds, d.cliques_per_batch, d.cliques_probe_samples, probe_seed)
    train_dl = make_loader(train_ds, batch_size, True, d.num_workers, cfg.trainer.seed)
    val_dl = make_loader(val_ds, batch_size, False, d.num_workers) if val_ds is not None else None

    ckpt_dir = out / "checkpoints"
    last_cb = ModelCheckpoint(dirpath=ckpt_dir, filename="last", save_top_k=1, every_n_epochs=1,
                              save_on_train_epoch_end=True, enable_version_counter=False)
    step_cb = ModelCheckpoint(dirpath=ckpt_dir, filename="last", save_top_k=1,
                              every_n_train_steps=max(cfg.trainer.checkpoint_every_n_steps, 1),
                              enable_version_counter=False)
    callbacks: list[Any] = [last_cb, step_cb]
    if cfg.trainer.keep_every_n_steps > 0:  # kept for learning curves: step-<N>.ckpt, never overwritten
        callbacks.append(ModelCheckpoint(dirpath=ckpt_dir, filename="step-{step}", auto_insert_metric_name=False,
                                         every_n_train_steps=cfg.trainer.keep_every_n_steps, save_top_k=-1,
                                         enable_version_counter=False))
    best_cb = None
    if val_dl is not None:
        best_cb = ModelCheckpoint(dirpath=ckpt_dir, filename="best", monitor="val/loss", mode="min", save_top_k=1,
                                  enable_version_counter=False)
        callbacks.append(best_cb)
    if cfg.trainer.progress:
        callbacks.append(TQDMProgressBar(refresh_rate=1))
    last = ckpt_dir / "last.ckpt"
    resume_ckpt = read_checkpoint(last) if cfg.resume and last.exists() else None  # clear error before Lightning
    csv_logger = CSVLogger(out / "logs", name="", version="")
    _continue_csv_log(csv_logger, resume_ckpt)
    sampler = train_dl.sampler if isinstance(train_dl.sampler, EpochShuffleSampler) else None
    callbacks.append(ResumeState(sampler, csv_logger, batch_size, len(train_dl)))
    loggers: list[Any] = [csv_logger]
    try:
        import tensorboard  # noqa: F401
        from lightning.pytorch.loggers import TensorBoardLogger

        # on resume TensorBoard drops the killed run's events after the checkpoint (SummaryWriter purge_step)
        purge = int(resume_ckpt.get("global_step", 0)) if resume_ckpt is not None else None
        loggers.append(TensorBoardLogger(out / "logs", name="", version="tb", purge_step=purge))
    except ImportError:
        pass
    tc = cfg.trainer
    # per-type encoders / edge LSTMs are unused by batches without that type: DDP must allow it
    strategy = "ddp_find_unused_parameters_true" if tc.strategy == "ddp" else tc.strategy
    trainer = L.Trainer(
        accelerator=tc.accelerator, devices=tc.devices, strategy=strategy, num_nodes=tc.num_nodes,
        precision=tc.precision,  # type: ignore[arg-type]
        max_epochs=tc.max_epochs, max_steps=tc.max_steps,
        max_time=datetime.timedelta(seconds=tc.max_time_s) if tc.max_time_s else None,
        log_every_n_steps=tc.log_every_n_steps, check_val_every_n_epoch=tc.check_val_every_n_epoch,
        gradient_clip_val=cfg.optim.grad_clip_value or cfg.optim.grad_clip_norm or None,
        gradient_clip_algorithm="value" if cfg.optim.grad_clip_value else "norm", callbacks=callbacks, logger=loggers,
        plugins=[AtomicCheckpointIO()], enable_progress_bar=tc.progress, enable_model_summary=False,
        deterministic=tc.deterministic, default_root_dir=str(out), num_sanity_val_steps=0,
    )
    module = SIMMFModule(cfg, mcfg)
    resume_from = str(last) if resume_ckpt is not None else None
    trainer.fit(module, train_dl, val_dl, ckpt_path=resume_from)
    wall = module.train_wall_s  # this fit plus the runs it resumed
    if trainer.is_global_zero and not last.exists():  # e.g. stopped by max_time before an epoch ended
        trainer.save_checkpoint(last)
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if getattr(v, "numel", lambda: 1)() == 1}
    best = Path(best_cb.best_model_path) if best_cb is not None and best_cb.best_model_path else None
    return TrainResult(out, last, best, trainer.current_epoch, trainer.global_step, wall, len(train_ds),
                       len(val_ds) if val_ds is not None else 0, metrics, batch_size)


class ResumeState(L.Callback):
    """Makes a killed-and-resumed run train exactly as an uninterrupted one (bit for bit on CPU in one
    process). Stored in every checkpoint: the global RNG states (torch, CUDA, numpy, random) and the
    position in the shuffled epoch (:class:`~simmf.training.data.EpochShuffleSampler`); restored on
    resume (the resumed epoch skips the samples already trained on). The CSV log is flushed at every
    step so that :func:`_continue_csv_log` finds the rows of the steps before the checkpoint on disk
    (a kill in the moment between a step checkpoint and the next step's start loses that one row).
    With DDP the sampler position is not restored (Lightning wraps the sampler): a mid-epoch resume
    there replays that epoch's order from its start."""

    def __init__(self, sampler: EpochShuffleSampler | None, csv_logger: CSVLogger | None, batch_size: int,
                 batches_per_epoch: int) -> None:
        self.sampler = sampler
        self.csv_logger = csv_logger
        self.batch_size = int(batch_size)
        self.batches_per_epoch = int(batches_per_epoch)
        self._trainer: L.Trainer | None = None

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self._trainer = trainer

    def _flush_csv(self) -> None:
        if self.csv_logger is not None and self._trainer is not None and self._trainer.is_global_zero:
            self.csv_logger.experiment.save()  # the rows buffered so far (Lightning flushes every 100 steps)

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        self._flush_csv()  # the previous step's row is on disk before this step can be interrupted

    def state_dict(self) -> dict[str, Any]:
        import random

        import numpy as np
        import torch

        self._flush_csv()
        t = self._trainer
        done = int(getattr(t.fit_loop.epoch_loop.batch_progress.current, "processed", 0)) if t is not None else 0
        epoch = self.sampler.epoch if self.sampler is not None else (t.current_epoch if t is not None else 0)
        if done >= self.batches_per_epoch:  # saved at the epoch's end: resume at the next one
            epoch, done = epoch + 1, 0
        return {"epoch": epoch, "batches_done": done, "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else [],
                "numpy_rng": _numpy_state_to_plain(np.random.get_state()),  # noqa: NPY002 (the global one)
                "python_rng": list(random.getstate())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        import random

        import numpy as np
        import torch

        torch.set_rng_state(state["torch_rng"])
        if state.get("cuda_rng") and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        np.random.set_state(_numpy_state_from_plain(state["numpy_rng"]))  # noqa: NPY002
        py = state["python_rng"]
        random.setstate((py[0], tuple(py[1]), py[2]))
        if self.sampler is not None and (self._trainer is None or self._trainer.world_size == 1):
            self.sampler.resume_at(int(state["epoch"]), int(state["batches_done"]) * self.batch_size)


def _numpy_state_to_plain(st: Any) -> dict[str, Any]:
    """numpy's legacy RNG state as plain values (a checkpoint loads with ``weights_only=True``)."""
    import torch

    return {"name": st[0], "keys": torch.as_tensor(st[1].astype("int64")), "pos": int(st[2]),
            "has_gauss": int(st[3]), "gauss": float(st[4])}


def _numpy_state_from_plain(d: dict[str, Any]) -> Any:
    import numpy as np

    return (d["name"], d["keys"].numpy().astype(np.uint32), d["pos"], d["has_gauss"], d["gauss"])


def _continue_csv_log(csv_logger: CSVLogger, resume_ckpt: dict[str, Any] | None) -> None:
    """On resume keep ``metrics.csv`` (Lightning's CSV writer deletes it when it starts): its header and
    the rows of the steps before the checkpoint's (the killed run's later rows are redone); the run
    then appends."""
    import csv
    import io

    from lightning.fabric.utilities.rank_zero import rank_zero_only

    f = Path(csv_logger.log_dir) / "metrics.csv"
    if resume_ckpt is None or not f.is_file() or getattr(rank_zero_only, "rank", 0) != 0:  # DDP: rank 0 logs
        return
    step = int(resume_ckpt.get("global_step", 0))
    text = f.read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    header = text.splitlines()[0].split(",") if text else []

    def before(r: dict[str, str]) -> bool:
        try:
            return int(float(r.get("step") or 0)) < step
        except ValueError:
            return False

    kept = [r for r in rows if before(r)]
    writer = csv_logger.experiment  # created now; it removes the old file
    if header:
        out = io.StringIO()
        w = csv.DictWriter(out, fieldnames=header, lineterminator="\n")
        w.writeheader()
        w.writerows(kept)
        data = out.getvalue().encode()
        from simmf.scene.cache import atomic_write_bytes

        atomic_write_bytes(f, lambda fh: fh.write(data))
        writer.metrics_keys = list(header)


#: train config fields that may change between runs into one folder: how long and on what it runs, logging
RUN_CONTROL_FIELDS = frozenset({
    "name", "out_dir", "resume", "data.num_workers", "data.scene_cache_size", "trainer.max_epochs",
    "trainer.max_steps", "trainer.max_time_s", "trainer.accelerator", "trainer.devices", "trainer.strategy",
    "trainer.num_nodes", "trainer.precision", "trainer.progress", "trainer.log_every_n_steps",
    "trainer.checkpoint_every_n_steps", "trainer.keep_every_n_steps", "trainer.deterministic",
})


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) and v else {f"{prefix}{k}": v})
    return out


def refuse_changed_config(out: Path, cfg: TrainConfig) -> None:
    """``ValueError`` when ``out/checkpoints/last.ckpt`` was trained with another configuration than ``cfg``
    (any field but :data:`RUN_CONTROL_FIELDS`, the resolved model config included; fields an older
    simmf did not record are not compared), so a folder's config.yaml always matches its checkpoints."""
    last = out / "checkpoints" / "last.ckpt"
    if not last.is_file():
        return
    meta = read_checkpoint(last)["simmf"]
    old = {**_flat(meta["train_config"]), **{f"(model) {k}": v for k, v in _flat(meta["model_config"]).items()}}
    new = {**_flat(cfg.to_dict()), **{f"(model) {k}": v for k, v in _flat(cfg.model_config().to_dict()).items()}}
    for d in (old, new):
        if d.get("data.root"):
            d["data.root"] = str(Path(d["data.root"]).resolve())
    diff = [k for k in new if k in old and k not in RUN_CONTROL_FIELDS and old[k] != new[k]]
    if diff:
        shown = "; ".join(f"{k}: {old[k]!r} -> {new[k]!r}" for k in diff[:3]) + (
            f" (and {len(diff) - 3} more)" if len(diff) > 3 else "")
        raise ValueError(f"{out}: this run folder holds checkpoints trained with another configuration ({shown}); "
                         f"use another --out, or delete {out} to start over")


def export_checkpoint(src: str | Path, dst: str | Path, dataset: str | None = None,
                      mode_selection: str | None = None, selection_pool: int | None = None) -> Path:
    """Write a weights-only copy of a training checkpoint (no optimizer / loop state) atomically: what
    :class:`~simmf.predictor.Predictor` needs, a third of the size. The copy records the training dataset's
    adapter name: ``dataset``, else the one the checkpoint holds, else the manifest under its ``data.root``
    (read now, while the data is still there). ``mode_selection`` / ``selection_pool`` set the copy's
    inference-time joint-mode selection (``latent.eval_selection`` / ``eval_pool``; weights unchanged)."""
    import os

    import torch

    from simmf.training.checkpoint import dataset_source

    ck = read_checkpoint(src)
    meta = dict(ck["simmf"])
    found = dataset or meta.get("dataset") or dataset_source(meta["train_config"].get("data", {}).get("root"))
    if found:
        meta["dataset"] = str(found)
    if mode_selection is not None or selection_pool is not None:
        from simmf.model.config import from_dict

        latent = dict(meta["model_config"].get("latent", {}))
        if mode_selection is not None:
            latent["eval_selection"] = mode_selection
        if selection_pool is not None:
            latent["eval_pool"] = int(selection_pool)
        meta["model_config"] = {**meta["model_config"], "latent": latent}
        from_dict(meta["model_config"])  # a clear ConfigError before anything is written
    slim = {"state_dict": ck["state_dict"], "simmf": meta, "global_step": ck.get("global_step", 0),
            "epoch": ck.get("epoch", 0)}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    torch.save(slim, tmp)
    os.replace(tmp, dst)
    return dst
