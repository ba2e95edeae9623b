"""Turn a user's scene reference (a CLI argument) into a :class:`~simmf.scene.Scene`.

Accepted forms:

* ``path/to/dataset/scenes/<split>/<scene>.npz`` — a scene cache file; its map is found through the
  dataset directory that contains it (the nearest parent with a ``manifest.json``);
* ``path/to/dataset`` plus ``split`` and ``index`` (default: first scene of the first split);
* ``synthetic:<layout>:<seed>`` — generated on the fly (e.g. ``synthetic:intersection:3``).
"""

from __future__ import annotations

from pathlib import Path

from simmf.scene.cache import CacheError, load_scene
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir


def resolve_scene(spec: str, split: str | None = None, index: int | str = 0) -> Scene:
    """See module docstring; raises :class:`~simmf.scene.cache.CacheError` / ``ValueError`` with the reason."""
    if spec.startswith("synthetic:"):
        from simmf.sources.synthetic import SyntheticConfig, generate_scene

        parts = spec.split(":")
        if len(parts) != 3 or not parts[2].lstrip("-").isdigit():
            raise ValueError(f"scene reference {spec!r}: expected 'synthetic:<layout>:<seed>'")
        return generate_scene(int(parts[2]), SyntheticConfig(layout=parts[1]))
    p = Path(spec)
    if not p.exists():
        raise CacheError(f"{p}: no such scene file or dataset directory")
    if p.is_dir():
        ds = DatasetDir(p)
        sp = split or ds.splits[0]
        return ds.load(sp, int(index) if isinstance(index, str) and index.isdigit() else index)
    for parent in p.resolve().parents:
        if (parent / "manifest.json").is_file():
            return load_scene(p, map_resolver=DatasetDir(parent).get_map)
    return load_scene(p)
