"""The SIMMF model: typed config and batch, local encoders, global attention, time-dependent joint
latents, closed-loop policy through dynamics, losses. See :mod:`simmf.model.simmf` for the data flow."""

from simmf.model.batch import BatchError, CliqueBatch, build_clique_batch, collate_batches
from simmf.model.config import ConfigError, ModelConfig, load_model_config
from simmf.model.simmf import SIMMF, Prediction

__all__ = [
    "SIMMF",
    "BatchError",
    "CliqueBatch",
    "ConfigError",
    "ModelConfig",
    "Prediction",
    "build_clique_batch",
    "collate_batches",
    "load_model_config",
]
