"""On-disk cache: one ``.npz`` file per scene and one per map, written atomically.

Format (``FORMAT_VERSION`` = 1), a numpy ``.npz`` archive (uncompressed zip of ``.npy`` arrays):

* ``meta``: a 0-d unicode array holding JSON with ``format`` (``"simmf-scene"`` or
  ``"simmf-map"``), ``format_version`` and the scalar fields (ids, dt, source, map_id, element ids,
  lane graph, divider kinds);
* scene files: ``agent_ids``, ``types``, ``states``, ``valid``, ``sizes``, ``is_ego``,
  ``timestamps`` exactly as in :class:`~simmf.scene.Scene`;
* map files: ``<layer>_points`` (all polylines of a layer concatenated, ``[P, 2]`` float64) and
  ``<layer>_offsets`` (``[E + 1]`` int64 start offsets) for the layers ``lane_center``,
  ``lane_left``, ``lane_right``, ``divider``, ``crosswalk``, ``walkway``, ``drivable``.

Writes go to a temporary file in the target directory and are renamed into place, so a crash
never leaves a half-written file under the final name. Reading a file of another format version, a
truncated file or a file of the wrong kind raises :class:`CacheError` naming the path.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from simmf.scene.scene import Scene

if TYPE_CHECKING:
    from simmf.maps.vector_map import VectorMap

FORMAT_VERSION = 1
SCENE_FORMAT = "simmf-scene"
MAP_FORMAT = "simmf-map"
_SCENE_ARRAYS = ("agent_ids", "types", "states", "valid", "sizes", "is_ego", "timestamps")


class CacheError(RuntimeError):
    """A cache file is missing, truncated, of another format version, or of the wrong kind."""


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


def _write_npz(path: str | os.PathLike[str], meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> Path:
    payload = {"meta": np.array(json.dumps(meta)), **arrays}
    return atomic_write_bytes(path, lambda f: np.savez(f, **payload))


def _read_npz(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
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
    return _write_npz(path, meta, {k: np.asarray(getattr(scene, k)) for k in _SCENE_ARRAYS})


def load_scene(path: str | os.PathLike[str], vector_map: VectorMap | None = None) -> Scene:
    """Read a scene file; attach ``vector_map`` (checked against the stored ``map_id``)."""
    meta, arrays = _read_npz(path, SCENE_FORMAT)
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


# ---------------------------------------------------------------------------------- maps
def _pack(polys: list[NDArray[np.float64] | None]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    sizes = [0 if p is None else len(p) for p in polys]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    pts = [p for p in polys if p is not None]
    return (np.concatenate(pts) if pts else np.zeros((0, 2))), off


def _unpack(points: NDArray[np.float64], off: NDArray[np.int64]) -> list[NDArray[np.float64] | None]:
    return [points[a:b] if b > a else None for a, b in zip(off[:-1], off[1:], strict=True)]


def save_map(vmap: VectorMap, path: str | os.PathLike[str]) -> Path:
    """Write a :class:`~simmf.maps.VectorMap` to ``path`` (see module docstring)."""
    lanes = vmap.lanes
    meta = {
        "format": MAP_FORMAT,
        "format_version": FORMAT_VERSION,
        "map_id": vmap.map_id,
        "source": vmap.source,
        "lanes": [
            {
                "id": ln.lane_id,
                "successors": list(ln.successors),
                "predecessors": list(ln.predecessors),
                "left_neighbors": list(ln.left_neighbors),
                "right_neighbors": list(ln.right_neighbors),
                "is_intersection": ln.is_intersection,
                "speed_limit": ln.speed_limit,
            }
            for ln in lanes
        ],
        "dividers": [{"id": d.divider_id, "kind": d.kind.name} for d in vmap.dividers],
        "crosswalks": [e.element_id for e in vmap.crosswalks],
        "walkways": [e.element_id for e in vmap.walkways],
        "drivable_areas": [e.element_id for e in vmap.drivable_areas],
    }
    arrays: dict[str, NDArray[Any]] = {}
    for name, polys in (
        ("lane_center", [ln.centerline for ln in lanes]),
        ("lane_left", [ln.left_boundary for ln in lanes]),
        ("lane_right", [ln.right_boundary for ln in lanes]),
        ("divider", [d.polyline for d in vmap.dividers]),
        ("crosswalk", [e.polygon for e in vmap.crosswalks]),
        ("walkway", [e.polygon for e in vmap.walkways]),
        ("drivable", [e.polygon for e in vmap.drivable_areas]),
    ):
        pts, off = _pack(list(polys))
        arrays[f"{name}_points"] = pts
        arrays[f"{name}_offsets"] = off
    return _write_npz(path, meta, arrays)


def load_map(path: str | os.PathLike[str]) -> VectorMap:
    """Read a map file written by :func:`save_map`."""
    from simmf.maps.elements import Divider, Lane, PolygonElement
    from simmf.maps.vector_map import VectorMap

    meta, arrays = _read_npz(path, MAP_FORMAT)
    try:
        layer = {
            name: _unpack(arrays[f"{name}_points"], arrays[f"{name}_offsets"])
            for name in ("lane_center", "lane_left", "lane_right", "divider", "crosswalk", "walkway", "drivable")
        }
    except KeyError as e:
        raise CacheError(f"{path}: map file lacks array {e}") from e
    lanes = tuple(
        Lane(
            lane_id=m["id"],
            centerline=layer["lane_center"][i],
            left_boundary=layer["lane_left"][i],
            right_boundary=layer["lane_right"][i],
            successors=tuple(m["successors"]),
            predecessors=tuple(m["predecessors"]),
            left_neighbors=tuple(m["left_neighbors"]),
            right_neighbors=tuple(m["right_neighbors"]),
            is_intersection=bool(m["is_intersection"]),
            speed_limit=m["speed_limit"],
        )
        for i, m in enumerate(meta["lanes"])
    )
    return VectorMap(
        map_id=meta["map_id"],
        source=meta.get("source", ""),
        lanes=lanes,
        dividers=tuple(
            Divider(d["id"], d["kind"], layer["divider"][i]) for i, d in enumerate(meta["dividers"])  # type: ignore[arg-type]
        ),
        crosswalks=tuple(PolygonElement(e, layer["crosswalk"][i]) for i, e in enumerate(meta["crosswalks"])),  # type: ignore[arg-type]
        walkways=tuple(PolygonElement(e, layer["walkway"][i]) for i, e in enumerate(meta["walkways"])),  # type: ignore[arg-type]
        drivable_areas=tuple(
            PolygonElement(e, layer["drivable"][i]) for i, e in enumerate(meta["drivable_areas"])  # type: ignore[arg-type]
        ),
    )
