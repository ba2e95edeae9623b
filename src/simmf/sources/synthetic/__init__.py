"""The embedded synthetic driving world: procedural road layouts as :class:`~simmf.maps.VectorMap` s
and a vectorised multi-agent traffic simulation (IDM car following, MOBIL lane changes, right of way at
intersections and merges, pedestrians crossing at crosswalks) producing ordinary
:class:`~simmf.scene.Scene` s. simmf's default dataset (``simmf generate``).

Public API: :class:`SyntheticConfig`, :func:`build_map`, :func:`generate_scene`,
:func:`generate_scenes`, :func:`generate_dataset`, :func:`populate_scene`.
"""

from simmf.sources.synthetic.layout import LAYOUTS, build_map
from simmf.sources.synthetic.world import (
    Simulation,
    SyntheticConfig,
    generate_dataset,
    generate_scene,
    generate_scenes,
    populate_scene,
)

__all__ = [
    "LAYOUTS",
    "Simulation",
    "SyntheticConfig",
    "build_map",
    "generate_dataset",
    "generate_scene",
    "generate_scenes",
    "populate_scene",
]
