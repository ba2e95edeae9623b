"""Dataset adapters (each turns a dataset into :class:`~simmf.scene.Scene` s on
:class:`~simmf.maps.VectorMap` s), the synthetic driving world, and the on-disk dataset directory."""

from simmf.sources.dataset_dir import DatasetDir, DatasetWriter, write_dataset

__all__ = ["DatasetDir", "DatasetWriter", "write_dataset"]
