"""Samples for training and evaluation: one sample is a (scene, timestep) of a dataset directory with
all its cliques as prediction targets.

:class:`SampleIndex` enumerates the samples (timesteps with a full history window behind them and at
least one agent with future ground truth); :class:`CliqueSampleDataset` turns a sample into a
:class:`~simmf.model.batch.CliqueBatch` inside a DataLoader worker: it loads the scene from the cache
(a small per-worker LRU, so datasets larger than RAM stream from disk), forms the semantic cliques at
that timestep (states at ``t`` only — no future information) and builds the batch.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Iterator, Sequence

import numpy as np
from torch.utils.data import DataLoader, Dataset, Sampler

from simmf.cliques.config import CliqueConfig
from simmf.cliques.former import CliqueFormer
from simmf.model.batch import CliqueBatch, build_clique_batch, collate_batches
from simmf.model.config import ModelConfig
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir


@dataclasses.dataclass(frozen=True)
class Sample:
    scene_id: str
    t: int


class SampleIndex:
    """All (scene, timestep) samples of one split.

    ``t`` runs from ``history_steps - 1`` (a full history window fits) to the last timestep with at
    least ``min_future_steps`` of future, every ``stride`` steps; a sample is kept when some agent is
    valid at ``t`` and has future ground truth.
    """

    def __init__(self, ds: DatasetDir, split: str, history_steps: int, horizon_steps: int, stride: int = 2,
                 min_future_steps: int = 1, max_samples: int | None = None, seed: int = 0) -> None:
        self.split = split
        samples: list[Sample] = []
        for sid in ds.scene_ids(split):
            sc = ds.load(split, sid)
            t_last = sc.num_timesteps - 1 - min_future_steps
            for t in range(history_steps - 1, t_last + 1, stride):
                fut = sc.valid[:, t + 1:t + 1 + horizon_steps].any(axis=1)
                if (sc.valid[:, t] & fut).any():
                    samples.append(Sample(sid, t))
        if max_samples is not None and len(samples) > max_samples:
            rng = np.random.default_rng(seed)
            keep = np.sort(rng.choice(len(samples), size=max_samples, replace=False))
            samples = [samples[i] for i in keep]
        self.samples = samples

    def __len__(self) -> int:
        return len(self.samples)


class CliqueSampleDataset(Dataset[CliqueBatch]):
    """Map-style dataset of :class:`CliqueBatch` es, one per sample (see module docstring)."""

    def __init__(self, root: str | DatasetDir, split: str, model_config: ModelConfig, clique_config: CliqueConfig,
                 stride: int = 2, max_samples: int | None = None, scene_cache_size: int = 16, seed: int = 0,
                 keep_built: bool = False) -> None:
        ds = root if isinstance(root, DatasetDir) else DatasetDir(root)  # an open one is reused (one per training)
        self.root = str(ds.root)
        self.split = split
        self.model_config = model_config
        self.clique_config = clique_config
        self.scene_cache_size = scene_cache_size
        tm = model_config.time
        self.index = SampleIndex(ds, split, tm.history_frames, tm.horizon_steps, stride, 1, max_samples, seed)
        if len(self.index) == 0:
            raise ValueError(f"{root}: split {split!r} has no samples with a {tm.history_frames}-step history and "
                             f"future ground truth (no valid agents?)")
        self._ds: DatasetDir | None = ds  # workers reopen it (see __getstate__)
        self._scenes: OrderedDict[str, Scene] = OrderedDict()
        self._former = CliqueFormer(clique_config)
        # keep_built: samples are deterministic (no augmentation), so each worker keeps the batches it has
        # built and later epochs skip clique formation and batch building (memory grows with the split)
        self.keep_built = keep_built
        self._built: dict[int, CliqueBatch] = {}

    def __len__(self) -> int:
        return len(self.index)

    def scene(self, scene_id: str) -> Scene:
        if self._ds is None:  # opened lazily: each worker process has its own reader and map cache
            self._ds = DatasetDir(self.root)
        if scene_id in self._scenes:
            self._scenes.move_to_end(scene_id)
            return self._scenes[scene_id]
        sc = self._ds.load(self.split, scene_id)
        self._scenes[scene_id] = sc
        while len(self._scenes) > self.scene_cache_size:
            self._scenes.popitem(last=False)
        return sc

    def cliques(self, scene: Scene, t: int) -> np.ndarray:
        return self._former.form(scene, t).clique_ids

    def __getitem__(self, i: int) -> CliqueBatch:
        if i in self._built:
            return self._built[i]
        s = self.index.samples[i]
        sc = self.scene(s.scene_id)
        b = build_clique_batch(sc, s.t, self.cliques(sc, s.t), self.model_config)
        if self.keep_built:
            self._built[i] = b
        return b

    def __getstate__(self) -> dict[str, object]:  # workers start with empty caches
        d = dict(self.__dict__)
        d["_ds"] = None
        d["_scenes"] = OrderedDict()
        d["_built"] = {}
        return d


def samples_per_batch(dataset: CliqueSampleDataset, cliques_per_batch: int, probe: int = 0, seed: int = 0) -> int:
    """The batch size (samples) that holds ``cliques_per_batch`` cliques on average: the mean number of
    cliques with a target agent, measured on every sample of ``dataset`` (``probe = 0`` or ``>= len``) or on
    ``probe`` samples drawn with ``seed``."""
    n = len(dataset)
    if n == 0:
        raise ValueError("samples_per_batch: the training dataset has no samples")
    if probe <= 0 or probe >= n:
        pick = np.arange(n)
    else:
        pick = np.random.default_rng(seed).choice(n, size=probe, replace=False)
    counts = []
    for i in pick.tolist():
        s = dataset.index.samples[i]
        ids = dataset.cliques(dataset.scene(s.scene_id), s.t)
        counts.append(len(np.unique(ids[ids >= 0])))
    mean = max(float(np.mean(counts)), 1e-9)
    return max(1, round(cliques_per_batch / mean))


def collate(items: Sequence[CliqueBatch]) -> CliqueBatch:
    return collate_batches(list(items))


class EpochShuffleSampler(Sampler[int]):
    """Shuffled sample order that depends only on ``(seed, epoch)``, so a resumed run sees the orders an
    uninterrupted one sees: Lightning calls :meth:`set_epoch` at each epoch start. :meth:`resume_at`
    makes the next pass over ``epoch`` start after its first ``skip`` samples (those already trained
    on before the checkpoint); ``len`` stays the full epoch, as Lightning counts batches per epoch."""

    def __init__(self, n: int, seed: int = 0) -> None:
        self.n = int(n)
        self.seed = int(seed)
        self.epoch = 0
        self._resume: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def resume_at(self, epoch: int, skip: int) -> None:
        self.epoch = int(epoch)
        self._resume = (int(epoch), int(skip))

    def order(self, epoch: int) -> list[int]:
        import torch

        g = torch.Generator()
        g.manual_seed(self.seed * 1_000_003 + int(epoch))
        return torch.randperm(self.n, generator=g).tolist()

    def __iter__(self) -> Iterator[int]:
        skip = 0
        if self._resume is not None and self._resume[0] == self.epoch:
            skip = self._resume[1]
        if self._resume is not None and self._resume[0] <= self.epoch:
            self._resume = None  # once
        yield from self.order(self.epoch)[skip:]

    def __len__(self) -> int:
        return self.n


def make_loader(dataset: CliqueSampleDataset, batch_size: int, shuffle: bool, num_workers: int,
                seed: int = 0) -> DataLoader[CliqueBatch]:
    """A DataLoader over ``dataset``; shuffled with :class:`EpochShuffleSampler` (resumable)."""
    import torch

    g = torch.Generator()
    g.manual_seed(seed)
    sampler = EpochShuffleSampler(len(dataset), seed) if shuffle else None
    return DataLoader(dataset, batch_size=batch_size, sampler=sampler, num_workers=num_workers, collate_fn=collate,
                      persistent_workers=num_workers > 0, generator=g)
