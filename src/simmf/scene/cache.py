"""On-disk cache: one ``.npz`` file per scene and one per map, written atomically.

Format (``FORMAT_VERSION`` = 1), a numpy ``.npz`` archive (uncompressed zip of ``.npy`` arrays):

* ``meta``: a 0-d unicode array holding JSON with ``format`` (``"simmf-scene"`` or
  ``"simmf-map"``), ``format_version`` and the scalar fields (ids, dt, source, map_id, element ids,
  lane graph, divider kinds);
* scene files: ``agent_ids``, ``types``, ``states``, ``valid``, ``sizes``, ``is_ego``,
  ``timestamps`` exactly as in :class:`~simmf.scene.Scene`;
* map files: see :mod:`simmf.maps.cache`.

Writes go to a temporary file in the target directory and are renamed into place, so a crash
never leaves a half-written file under the final name. Reading a file of another format version, a
truncated file or a file of the wrong kind raises :class:`CacheError` naming the path.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from simmf.scene.scene import Scene

if TYPE_CHECKING:  # typing only: the scene layer never imports maps at run time
    from simmf.maps.vector_map import VectorMap

FORMAT_VERSION = 1
SCENE_FORMAT = "simmf-scene"
_SCENE_ARRAYS = ("agent_ids", "types", "states", "valid", "sizes", "is_ego", "timestamps")


class CacheError(RuntimeError):
    """A cache file is missing, truncated, of another format version, or of the wrong kind."""


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive advisory lock (``fcntl.flock``) on the file ``path`` (created, with its folder, if
    missing) for the ``with`` block: processes taking the same lock run their blocks one at a time."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def atomic_write_bytes(path: str | os.PathLike[str], write: Any) -> Path:
    """Call ``write(fileobj)`` on a temp file next to ``path``, fsync, then rename onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_npz(path: str | os.PathLike[str], meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> Path:
    payload = {"meta": np.array(json.dumps(meta)), **arrays}
    return atomic_write_bytes(path, lambda f: np.savez(f, **payload))


def read_npz(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    path = Path(path)
    if not path.is_file():
        raise CacheError(f"{path}: cache file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise CacheError(f"{path}: unreadable or truncated cache file ({type(e).__name__}: {e})") from e
    if "meta" not in arrays:
        raise CacheError(f"{path}: not a simmf cache file (no 'meta' entry)")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except json.JSONDecodeError as e:
        raise CacheError(f"{path}: corrupted 'meta' entry ({e})") from e
    if meta.get("format") != kind:
        raise CacheError(f"{path}: expected a {kind!r} file, found {meta.get('format')!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CacheError(
            f"{path}: cache format version {meta.get('format_version')!r} but this simmf reads "
            f"version {FORMAT_VERSION}; re-run the preprocessing to rebuild the cache"
        )
    return meta, arrays


# ---------------------------------------------------------------------------------- scenes
def save_scene(scene: Scene, path: str | os.PathLike[str]) -> Path:
    """Write ``scene`` (without its map; the map is referenced by ``map_id``) to ``path``."""
    meta = {
        "format": SCENE_FORMAT,
        "format_version": FORMAT_VERSION,
        "scene_id": scene.scene_id,
        "source": scene.source,
        "dt": scene.dt,
        "map_id": scene.map_id,
        "metadata": scene.metadata,
    }
    return write_npz(path, meta, {k: np.asarray(getattr(scene, k)) for k in _SCENE_ARRAYS})


def load_scene(path: str | os.PathLike[str], vector_map: VectorMap | None = None,
               map_resolver: Callable[[str], VectorMap] | None = None) -> Scene:
    """Read a scene file; attach ``vector_map`` (checked against the stored ``map_id``), or the map that
    ``map_resolver(map_id)`` returns when the file names one."""
    meta, arrays = read_npz(path, SCENE_FORMAT)
    if vector_map is None and map_resolver is not None and meta.get("map_id"):
        vector_map = map_resolver(meta["map_id"])
    missing = [k for k in _SCENE_ARRAYS if k not in arrays]
    if missing:
        raise CacheError(f"{path}: scene file lacks arrays {missing}")
    if vector_map is not None and meta["map_id"] is not None and vector_map.map_id != meta["map_id"]:
        raise CacheError(f"{path}: scene is on map {meta['map_id']!r}, got map {vector_map.map_id!r}")
    return Scene(
        scene_id=meta["scene_id"],
        source=meta["source"],
        dt=float(meta["dt"]),
        map=vector_map,
        map_id=meta["map_id"],
        metadata=meta.get("metadata", {}),
        **{k: arrays[k] for k in _SCENE_ARRAYS},
    )
