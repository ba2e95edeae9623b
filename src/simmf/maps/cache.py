"""Map cache files (``format = "simmf-map"``); see :mod:`simmf.scene.cache` for the container.

Arrays: ``<layer>_points`` (all polylines of a layer concatenated, ``[P, 2]`` float64) and
``<layer>_offsets`` (``[E + 1]`` int64 start offsets) for the layers ``lane_center``, ``lane_left``,
``lane_right``, ``divider``, ``crosswalk``, ``walkway``, ``drivable``; ``meta`` JSON holds element ids,
the lane graph and divider kinds.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps.elements import Divider, Lane, PolygonElement
from simmf.maps.vector_map import VectorMap
from simmf.scene.cache import FORMAT_VERSION, CacheError, read_npz, write_npz

MAP_FORMAT = "simmf-map"


def _pack(polys: list[NDArray[np.float64] | None]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    sizes = [0 if p is None else len(p) for p in polys]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    pts = [p for p in polys if p is not None]
    return (np.concatenate(pts) if pts else np.zeros((0, 2))), off


def _unpack(points: NDArray[np.float64], off: NDArray[np.int64]) -> list[NDArray[np.float64] | None]:
    return [points[a:b] if b > a else None for a, b in itertools.pairwise(off)]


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
    return write_npz(path, meta, arrays)


def load_map(path: str | os.PathLike[str]) -> VectorMap:
    """Read a map file written by :func:`save_map`."""
    meta, arrays = read_npz(path, MAP_FORMAT)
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
            centerline=layer["lane_center"][i],  # type: ignore[arg-type]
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
