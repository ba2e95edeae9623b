"""Training configuration: a typed :class:`TrainConfig`, loaded from a YAML preset (``configs/train``)
plus ``key=value`` overrides from the command line, validated once.

Unknown keys and values of the wrong type raise :class:`~simmf.config_io.ConfigError` naming the
field. The model itself is configured by name (``model: simmf | wo_T | wo_A | scept`` or a YAML
path) plus ``model_overrides``; the clique former by ``cliques`` (a
:meth:`~simmf.cliques.config.CliqueConfig.preset` name) plus ``clique_overrides``.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from simmf.cliques.config import CliqueConfig
from simmf.config_io import ConfigError, build_dataclass, deep_update, expand_dotted, to_plain
from simmf.model.config import ModelConfig, load_model_config


@dataclasses.dataclass
class DataConfig:
    """Where samples come from. A sample is one (scene, timestep) with all its cliques as targets."""

    root: str = ""
    train_split: str = "train"
    val_split: str = "val"
    sample_stride: int = 2  # timesteps between consecutive samples of a scene
    max_train_samples: int | None = None
    max_val_samples: int | None = 128
    batch_size: int = 8  # samples per batch
    # ScePT batches by cliques (256): when set, batch_size becomes round(cliques_per_batch / mean cliques per
    # sample) (logged in train_result), the mean measured on cliques_probe_samples training samples (0: all of
    # them), drawn with cliques_probe_seed (null: the trainer seed, which until 2026-12-24 made the batch size
    # depend on the training seed: 64 samples gave zara1 batches of 21, 20 and 30 samples for seeds 0-2)
    cliques_per_batch: int | None = None
    cliques_probe_samples: int = 0
    cliques_probe_seed: int | None = 0
    num_workers: int = 0
    scene_cache_size: int = 16  # scenes kept in memory per worker (larger datasets stream from disk)
    keep_built_samples: bool = False  # workers keep built batches across epochs (same batches, less CPU)


@dataclasses.dataclass
class OptimConfig:
    lr: float = 3e-3
    weight_decay: float = 0.0
    lr_decay_per_epoch: float = 0.95
    lr_decay_per_step: float = 1.0  # ScePT: 0.9999 per iteration
    grad_clip_norm: float | None = 1.0
    grad_clip_value: float | None = None  # ScePT clips each gradient value to +-1.0 (use instead of the norm)


@dataclasses.dataclass
class TrainerConfig:
    max_epochs: int = 10
    max_steps: int = -1
    max_time_s: float | None = None  # wall-clock budget; training stops cleanly (checkpoint kept)
    accelerator: str = "cpu"
    devices: int = 1
    strategy: str = "auto"  # "ddp" for multi-GPU / multi-node (gloo on CPU)
    num_nodes: int = 1
    precision: str = "32-true"
    log_every_n_steps: int = 10
    checkpoint_every_n_steps: int = 100  # last.ckpt is also rewritten at every epoch end
    keep_every_n_steps: int = 0  # > 0: also keep checkpoints/step-<N>.ckpt every N steps (learning curves)
    check_val_every_n_epoch: int = 1
    progress: bool = True
    seed: int = 0
    deterministic: bool = False


@dataclasses.dataclass
class TrainConfig:
    name: str = "simmf"
    model: str = "simmf"
    model_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    cliques: str = "simmf"
    clique_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    data: DataConfig = dataclasses.field(default_factory=DataConfig)
    optim: OptimConfig = dataclasses.field(default_factory=OptimConfig)
    trainer: TrainerConfig = dataclasses.field(default_factory=TrainerConfig)
    out_dir: str = "runs/train"
    resume: bool = True

    def __post_init__(self) -> None:
        def need(cond: bool, field: str, msg: str) -> None:
            if not cond:
                raise ConfigError(f"train config field '{field}': {msg}")

        need(self.data.sample_stride >= 1, "data.sample_stride", "must be >= 1")
        need(self.data.batch_size >= 1, "data.batch_size", "must be >= 1")
        need(self.data.num_workers >= 0, "data.num_workers", "must be >= 0")
        need(self.optim.lr > 0, "optim.lr", "must be > 0")
        need(0 < self.optim.lr_decay_per_epoch <= 1, "optim.lr_decay_per_epoch", "must be in (0, 1]")
        need(0 < self.optim.lr_decay_per_step <= 1, "optim.lr_decay_per_step", "must be in (0, 1]")
        need(not (self.optim.grad_clip_norm and self.optim.grad_clip_value), "optim.grad_clip_value",
             "set either grad_clip_norm or grad_clip_value, not both")
        need(self.data.cliques_per_batch is None or self.data.cliques_per_batch >= 1, "data.cliques_per_batch",
             "must be >= 1 (or null)")
        need(self.data.cliques_probe_samples >= 0, "data.cliques_probe_samples", "must be >= 0 (0: every sample)")
        need(self.trainer.max_epochs >= 1 or self.trainer.max_steps > 0, "trainer.max_epochs", "must be >= 1")
        need(self.trainer.devices >= 1, "trainer.devices", "must be >= 1")
        need(self.trainer.max_time_s is None or self.trainer.max_time_s > 0, "trainer.max_time_s", "must be > 0")

    def model_config(self) -> ModelConfig:
        return load_model_config(self.model, self.model_overrides)

    def clique_config(self) -> CliqueConfig:
        return CliqueConfig.preset(self.cliques, **self.clique_overrides)

    def to_dict(self) -> dict[str, Any]:
        return dict(to_plain(self))


def train_preset_dir() -> Path:
    """``simmf/configs/train`` inside the package (``configs/`` at the repository root links to it)."""
    return Path(__file__).resolve().parents[1] / "configs" / "train"


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["trainer.max_epochs=3", "model_overrides.latent.num_categories=4"]`` -> nested dict (YAML values)."""
    out: dict[str, Any] = {}
    for it in items:
        if "=" not in it:
            raise ConfigError(f"override {it!r}: expected key=value")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as e:
            raise ConfigError(f"override {it!r}: value is not valid YAML ({e})") from None
    return expand_dotted(out, "train config")


def load_train_config(preset: str | Path = "synthetic", overrides: Mapping[str, Any] | Sequence[str] | None = None
                      ) -> TrainConfig:
    """Load ``configs/train/<preset>.yaml`` (or a YAML path), apply overrides, validate."""
    p = Path(preset)
    if p.suffix not in (".yaml", ".yml"):
        p = train_preset_dir() / f"{preset}.yaml"
        if not p.exists():
            known = sorted(q.stem for q in train_preset_dir().glob("*.yaml"))
            raise ConfigError(f"unknown train preset {str(preset)!r}; known {known} (or pass a .yaml path)")
    if not p.exists():
        raise ConfigError(f"train config file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"train config {p}: invalid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"train config {p}: top level must be a mapping")
    if overrides:
        ov = parse_overrides(overrides) if isinstance(overrides, Sequence) else expand_dotted(overrides, "train config")
        deep_update(data, copy.deepcopy(ov))
    cfg = build_dataclass(TrainConfig, data, "", what="train config")
    cfg.model_config()  # validate the model part now, not at the first batch
    cfg.clique_config()
    return cfg


def train_config_from_dict(data: Mapping[str, Any]) -> TrainConfig:
    return build_dataclass(TrainConfig, dict(data), "", what="train config")
