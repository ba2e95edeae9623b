"""Training: typed config (YAML preset + overrides), clique sample datasets, the Lightning module,
atomic checkpoints, and :func:`train`."""

from simmf.training.checkpoint import CheckpointError, load_checkpoint
from simmf.training.config import TrainConfig, load_train_config

__all__ = ["CheckpointError", "TrainConfig", "load_checkpoint", "load_train_config"]
