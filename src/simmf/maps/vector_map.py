"""The :class:`VectorMap`: all map elements of one location, plus a lazily built spatial index."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps.elements import Divider, DividerKind, Lane, PolygonElement

if TYPE_CHECKING:
    from simmf.maps.index import MapIndex


class MapValidationError(ValueError):
    """A map has inconsistent elements; the message names the element and field."""


@dataclasses.dataclass(frozen=True, eq=False)
class VectorMap:
    """Lanes + lane graph, dividers by kind, crosswalks, walkways/sidewalks and drivable area.

    Construction validates ids (unique per layer) and the lane graph (every successor,
    predecessor and neighbour id must name a lane of this map). Adapters that read datasets with
    dangling references filter them first and warn with a count (see
    :func:`drop_dangling_references`).
    """

    map_id: str
    lanes: tuple[Lane, ...] = ()
    dividers: tuple[Divider, ...] = ()
    crosswalks: tuple[PolygonElement, ...] = ()
    walkways: tuple[PolygonElement, ...] = ()
    drivable_areas: tuple[PolygonElement, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        for f in ("lanes", "dividers", "crosswalks", "walkways", "drivable_areas"):
            object.__setattr__(self, f, tuple(getattr(self, f)))
        where = f"map {self.map_id!r}"
        for f, key in (
            ("lanes", "lane_id"),
            ("dividers", "divider_id"),
            ("crosswalks", "element_id"),
            ("walkways", "element_id"),
            ("drivable_areas", "element_id"),
        ):
            ids = [getattr(e, key) for e in getattr(self, f)]
            if len(set(ids)) != len(ids):
                dup = sorted({i for i in ids if ids.count(i) > 1})[:5]
                raise MapValidationError(f"{where}: field '{f}' has duplicate ids {dup}")
        lane_ids = {ln.lane_id for ln in self.lanes}
        for k, ln in enumerate(self.lanes):
            for f in ("successors", "predecessors", "left_neighbors", "right_neighbors"):
                missing = [x for x in getattr(ln, f) if x not in lane_ids]
                if missing:
                    raise MapValidationError(
                        f"{where}: lanes[{k}] ({ln.lane_id!r}) field '{f}' names unknown lane ids {missing}"
                    )

    @functools.cached_property
    def lane_index(self) -> dict[str, int]:
        """Lane id -> position in :attr:`lanes`."""
        return {ln.lane_id: i for i, ln in enumerate(self.lanes)}

    @functools.cached_property
    def index(self) -> MapIndex:
        """Spatial index, built on first use and reused (see :class:`~simmf.maps.index.MapIndex`)."""
        from simmf.maps.index import MapIndex

        return MapIndex(self)

    def dividers_of_kind(self, kinds: Sequence[DividerKind]) -> list[Divider]:
        ks = set(kinds)
        return [d for d in self.dividers if d.kind in ks]

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` over every element (m)."""
        pts: list[NDArray[np.float64]] = [ln.centerline for ln in self.lanes]
        pts += [d.polyline for d in self.dividers]
        pts += [p.polygon for p in (*self.crosswalks, *self.walkways, *self.drivable_areas)]
        if not pts:
            return (0.0, 0.0, 0.0, 0.0)
        a = np.concatenate(pts)
        return (float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 0].max()), float(a[:, 1].max()))

    def __repr__(self) -> str:
        return (
            f"VectorMap(id={self.map_id!r}, lanes={len(self.lanes)}, dividers={len(self.dividers)}, "
            f"crosswalks={len(self.crosswalks)}, walkways={len(self.walkways)}, "
            f"drivable_areas={len(self.drivable_areas)})"
        )


def drop_dangling_references(lanes: Sequence[Lane]) -> tuple[list[Lane], int]:
    """Remove lane-graph references to lanes not in ``lanes``; return the lanes and how many were removed.

    Datasets (nuScenes' map expansion is a known case) reference tokens that exist in no lane
    record; adapters call this and warn with the count instead of failing.
    """
    ids = {ln.lane_id for ln in lanes}
    out: list[Lane] = []
    dropped = 0
    for ln in lanes:
        changes: dict[str, Any] = {}
        for f in ("successors", "predecessors", "left_neighbors", "right_neighbors"):
            vals = getattr(ln, f)
            kept = tuple(x for x in vals if x in ids)
            dropped += len(vals) - len(kept)
            if len(kept) != len(vals):
                changes[f] = kept
        out.append(dataclasses.replace(ln, **changes) if changes else ln)
    return out, dropped
