"""Does a checkpoint fit a scene? Warnings for ``simmf predict`` and the API, and the one resampling step.

A model trained on one dataset still runs on another one's scenes (every adapter produces the same
:class:`~simmf.scene.Scene`), but its numbers then mean little: :func:`compatibility_warnings` names what
differs (training dataset, ``dt``, agent types the model never saw). :func:`match_dt` puts a scene on the
model's time grid with :meth:`Scene.resample`, keeping the chosen "current" time a sample.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simmf.scene.scene import Scene
from simmf.scene.types import AgentType
from simmf.training.checkpoint import dataset_source
from simmf.training.config import TrainConfig


def training_dataset(train_config: TrainConfig | None, recorded: str | None = None) -> str | None:
    """The adapter name (``manifest["source"]``) of the dataset a checkpoint was trained on, when known:
    the name the checkpoint ``recorded`` (``Predictor.dataset``), else the manifest under ``data.root`` if
    it is readable here."""
    if recorded:
        return recorded
    return dataset_source(train_config.data.root if train_config is not None else None)


def compatibility_warnings(model_config: Any, train_config: TrainConfig | None, scene: Scene,
                           dataset: str | None = None) -> list[str]:
    """One sentence per mismatch between a checkpoint (``model_config``: its :class:`ModelConfig`,
    ``train_config``: the :class:`TrainConfig` saved with it, ``dataset``: the training dataset it
    recorded) and ``scene``."""
    out: list[str] = []
    trained = training_dataset(train_config, dataset)
    if trained is None:
        root = train_config.data.root if train_config is not None else None
        out.append(f"the checkpoint does not record its training dataset (data.root "
                   f"{root!r} is not readable here); it may not fit "
                   f"{scene.source!r} scenes")
    elif trained != scene.source:
        out.append(f"a model trained on {trained!r} is predicting a {scene.source!r} scene: expect poor "
                   f"forecasts (train on this dataset for real use)")
    dt = float(model_config.time.dt)
    if abs(dt - scene.dt) > 1e-9:
        out.append(f"scene dt {scene.dt:g} s differs from the model's {dt:g} s: the scene is resampled "
                   f"(Scene.resample) to {dt:g} s")
    known = {AgentType.parse(a) for a in getattr(model_config, "agent_types", [t.name for t in AgentType])}
    present = {AgentType(int(t)) for t in np.unique(scene.types)}
    if present - known:
        out.append(f"the model was not built for agent types {sorted(t.name for t in present - known)} "
                   f"in this scene")
    return out


def match_dt(scene: Scene, t: int, dt: float) -> tuple[Scene, int]:
    """``scene`` on a ``dt`` grid through the time of timestep ``t``, and the new index of that time
    (unchanged when the scene already has ``dt``). Velocities that the adapter computed as backward
    differences (``metadata["velocity_from"]``, e.g. ETH/UCY) are recomputed the same way at ``dt``."""
    if abs(scene.dt - dt) < 1e-9:
        return scene, t
    now = float(scene.timestamps[t])
    backward = str(scene.metadata.get("velocity_from", "")).startswith("backward")
    s = scene.resample(dt, anchor=now, velocity="backward" if backward else "interpolate")
    return s, int(np.argmin(np.abs(s.timestamps - now)))


__all__ = ["compatibility_warnings", "match_dt", "training_dataset"]
