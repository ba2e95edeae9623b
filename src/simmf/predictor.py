"""The online API: load a trained model once, then predict scene snapshots.

>>> p = Predictor.from_checkpoint("model.ckpt")          # doctest: +SKIP
>>> out = p.predict(scene)                               # doctest: +SKIP   (last timestep)
>>> out.trajectories.shape                               # doctest: +SKIP   [A, K, T, 2], world frame, m

A snapshot is an ordinary :class:`~simmf.scene.Scene` whose last timestep (or ``t``) is "now": agents
that appeared recently (partial histories) or disappeared (not valid at ``t``) are handled by the
validity masks; only agents valid at ``t`` are predicted.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
import torch
from numpy.typing import NDArray

from simmf.cliques.config import CliqueConfig
from simmf.cliques.former import CliqueFormer
from simmf.model.batch import build_clique_batch
from simmf.model.inference import forecast
from simmf.model.simmf import SIMMF
from simmf.scene.scene import Scene
from simmf.training.checkpoint import load_checkpoint_with_metadata
from simmf.training.config import TrainConfig


@dataclasses.dataclass
class OnlinePrediction:
    """Joint multimodal forecast of the agents valid at ``t`` (``A`` agents, ``K`` modes, ``T`` steps).

    ``trajectories [A, K, T, 2]`` world x, y (m); ``headings [A, K, T]`` (rad); ``probabilities [A, K]``
    (sum to 1 per agent, renormalised over the valid modes as :func:`~simmf.model.inference.forecast` does;
    mode ``k`` of all agents of one clique is one joint world with one
    probability); ``clique_ids [A]``; ``dt`` (s) between steps; ``timings`` in milliseconds
    (``cliques_ms``: clique formation, ``batch_ms``: batch building with the map rasters, ``model_ms``: the
    model's predict call).
    """

    scene_id: str
    t: int
    agent_ids: list[str]
    agent_index: NDArray[np.int64]
    trajectories: NDArray[np.float64]
    headings: NDArray[np.float64]
    probabilities: NDArray[np.float64]
    clique_ids: NDArray[np.int64]
    dt: float
    timings: dict[str, float]

    def for_agent(self, agent_id: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(trajectories [K, T, 2], probabilities [K])`` of one agent."""
        try:
            i = self.agent_ids.index(agent_id)
        except ValueError:
            raise KeyError(f"agent {agent_id!r} was not predicted at t={self.t} (not valid then?)") from None
        return self.trajectories[i], self.probabilities[i]

    def most_likely(self) -> NDArray[np.float64]:
        """``[A, T, 2]``: each agent's trajectory in its clique's most likely joint mode."""
        k = np.argmax(self.probabilities, axis=1)
        return self.trajectories[np.arange(len(k)), k]


#: name -> weights-only checkpoint under ``simmf/resources`` (model cards: ``docs/models/<name>.md``)
PRETRAINED: dict[str, str] = {"synthetic": "synthetic_simmf.ckpt", "eth_ucy": "eth_ucy_scept.ckpt",
                              "interaction": "interaction_simmf.ckpt", "nuscenes_mini": "nuscenes_mini_simmf.ckpt"}


class Predictor:
    """A model plus its clique former, ready for repeated low-latency calls."""

    def __init__(self, model: SIMMF, clique_config: CliqueConfig, num_modes: int = 10,
                 device: str | torch.device = "cpu", train_config: TrainConfig | None = None,
                 dataset: str | None = None) -> None:
        self.model = model.to(device).eval()
        self.train_config = train_config  # what the model was trained with, when it came from a checkpoint
        self.dataset = dataset  # the training dataset's adapter name, when the checkpoint recorded it
        self.former = CliqueFormer(clique_config)
        self.num_modes = num_modes
        self.device = torch.device(device)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], num_modes: int = 10,
                        device: str | torch.device = "cpu") -> Predictor:
        """Load a training checkpoint (clear error when truncated or of another version)."""
        model, tc, meta = load_checkpoint_with_metadata(path)
        return cls(model, tc.clique_config(), num_modes, device, tc, meta.get("dataset"))

    @classmethod
    def pretrained(cls, name: str = "synthetic", num_modes: int = 10) -> Predictor:
        """A small model shipped inside the package, by name (see :data:`PRETRAINED` and the model cards in
        ``docs/models/``): ``"synthetic"`` (simmf on the synthetic world, 2 Hz), ``"eth_ucy"`` (the ``scept``
        preset trained on the seven ETH/UCY files other than crowds_zara01, 2.5 Hz, pedestrians),
        ``"interaction"`` (simmf on INTERACTION's four training locations, 2 Hz, 1 s observed, 3 s predicted)
        or ``"nuscenes_mini"`` (simmf on nuScenes v1.0-mini's mini_train via ScenarioNet, 2 Hz, 4 s predicted).
        :attr:`dataset` names the training data; :func:`simmf.compat.compatibility_warnings` says when a
        scene does not fit."""
        from importlib.resources import files

        if name not in PRETRAINED:
            raise ValueError(f"unknown pretrained model {name!r}; bundled: {sorted(PRETRAINED)}")
        path = files("simmf") / "resources" / PRETRAINED[name]
        if not path.is_file():
            raise FileNotFoundError(f"this simmf installation has no bundled pretrained model {name!r} "
                                    f"(resources/{PRETRAINED[name]}); train one with `simmf train`")
        return cls.from_checkpoint(str(path), num_modes)

    @property
    def history_steps(self) -> int:
        return int(self.model.config.time.history_frames)

    @property
    def horizon_steps(self) -> int:
        return int(self.model.config.time.horizon_steps)

    def predict(self, scene: Scene, t: int | None = None) -> OnlinePrediction:
        """Forecast every agent valid at ``t`` (default: the last timestep of the snapshot)."""
        t = scene.num_timesteps - 1 if t is None else int(t)
        if not 0 <= t < scene.num_timesteps:
            raise IndexError(f"t={t} outside the snapshot's {scene.num_timesteps} timesteps")
        if abs(scene.dt - self.model.config.time.dt) > 1e-6:
            raise ValueError(f"scene dt {scene.dt} s differs from the model's dt {self.model.config.time.dt} s; "
                             f"resample the scene first")
        t0 = time.perf_counter()
        ids = self.former.form(scene, t).clique_ids
        t1 = time.perf_counter()
        if not (ids >= 0).any():
            empty = np.zeros((0, self.num_modes, self.horizon_steps, 2))
            return OnlinePrediction(scene.scene_id, t, [], np.zeros(0, np.int64), empty, empty[..., 0],
                                    np.zeros((0, self.num_modes)), np.zeros(0, np.int64), scene.dt,
                                    {"cliques_ms": 1e3 * (t1 - t0), "batch_ms": 0.0, "model_ms": 0.0})
        batch = build_clique_batch(scene, t, ids, self.model.config).to(self.device)
        t2 = time.perf_counter()
        f = forecast(self.model, batch, self.num_modes)
        t3 = time.perf_counter()
        idx, traj, head, prob = f.scene_agent, f.trajectories, f.headings, f.probabilities
        bad = ~(np.isfinite(traj).all(axis=(1, 2, 3)) & np.isfinite(head).all(axis=(1, 2))
                & np.isfinite(prob).all(axis=1))
        if bad.any():  # never hand out garbage: a damaged model or out-of-range inputs
            names = [str(scene.agent_ids[i]) for i in idx[bad]]
            raise ValueError(f"scene {scene.scene_id!r} t={t}: the model predicted non-finite (NaN/inf) "
                             f"trajectories for {len(names)} of {len(idx)} agents ({', '.join(names[:5])}"
                             f"{', ...' if len(names) > 5 else ''}); check the checkpoint and the scene's states")
        return OnlinePrediction(
            scene_id=scene.scene_id, t=t, agent_ids=[str(scene.agent_ids[i]) for i in idx], agent_index=idx,
            trajectories=traj, headings=head,
            probabilities=prob, clique_ids=f.clique_ids, dt=scene.dt,
            timings={"cliques_ms": 1e3 * (t1 - t0), "batch_ms": 1e3 * (t2 - t1), "model_ms": 1e3 * (t3 - t2)},
        )
