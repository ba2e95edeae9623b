"""Typed map elements. Coordinates are world-frame metres; polylines are ``[P, 2]`` float64."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
from numpy.typing import NDArray


class DividerKind(enum.IntEnum):
    """Physical / painted kind of a line separating lanes or roads."""

    DASHED = 0
    SOLID = 1
    DOUBLE_SOLID = 2
    DOUBLE_DASHED = 3
    SOLID_DASHED = 4
    ROAD_DIVIDER = 5  # median / road divider between carriageways
    CURB = 6
    GUARD_RAIL = 7
    VIRTUAL = 8  # no physical marking (e.g. inside intersections)
    UNKNOWN = 9

    @classmethod
    def parse(cls, value: str | int | DividerKind) -> DividerKind:
        if isinstance(value, DividerKind):
            return value
        if isinstance(value, int):
            return cls(value)
        try:
            return cls[str(value).strip().upper()]
        except KeyError:
            raise ValueError(f"unknown divider kind {value!r}; expected one of {[k.name for k in cls]}") from None


#: Divider kinds that count as physical separators for the clique former's barrier criterion.
BARRIER_KINDS_DEFAULT: frozenset[DividerKind] = frozenset(
    {DividerKind.ROAD_DIVIDER, DividerKind.CURB, DividerKind.GUARD_RAIL, DividerKind.DOUBLE_SOLID}
)


def polyline_headings(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Heading (rad) of each vertex of a polyline ``[P, 2]``: direction of the outgoing segment
    (incoming for the last vertex). Returns ``[P]``."""
    d = np.diff(points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([h, h[-1:]])


def polyline_length(points: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _as_polyline(name: str, pts: object, min_points: int = 2) -> NDArray[np.float64]:
    a = np.asarray(pts, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < min_points:
        raise ValueError(f"{name} must have shape [P>={min_points}, 2], got {list(a.shape)}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN/inf coordinates")
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Lane:
    """A lane (or lane connector through an intersection) with its direction of travel.

    ``centerline`` runs in the driving direction. ``successors``/``predecessors`` and
    ``left_neighbors``/``right_neighbors`` hold lane ids (neighbours: same direction, reachable by a
    lane change). ``speed_limit`` is in m/s when known.
    """

    lane_id: str
    centerline: NDArray[np.float64]
    left_boundary: NDArray[np.float64] | None = None
    right_boundary: NDArray[np.float64] | None = None
    successors: tuple[str, ...] = ()
    predecessors: tuple[str, ...] = ()
    left_neighbors: tuple[str, ...] = ()
    right_neighbors: tuple[str, ...] = ()
    is_intersection: bool = False
    speed_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "centerline", _as_polyline(f"lane {self.lane_id!r} centerline", self.centerline))
        for side in ("left_boundary", "right_boundary"):
            b = getattr(self, side)
            if b is not None:
                object.__setattr__(self, side, _as_polyline(f"lane {self.lane_id!r} {side}", b))
        for f in ("successors", "predecessors", "left_neighbors", "right_neighbors"):
            object.__setattr__(self, f, tuple(str(x) for x in getattr(self, f)))

    @property
    def headings(self) -> NDArray[np.float64]:
        return polyline_headings(self.centerline)

    @property
    def length(self) -> float:
        return polyline_length(self.centerline)


@dataclasses.dataclass(frozen=True, eq=False)
class Divider:
    """A lane divider or road divider polyline with its :class:`DividerKind`."""

    divider_id: str
    kind: DividerKind
    polyline: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", DividerKind.parse(self.kind))
        object.__setattr__(self, "polyline", _as_polyline(f"divider {self.divider_id!r} polyline", self.polyline))


@dataclasses.dataclass(frozen=True, eq=False)
class PolygonElement:
    """A polygon area (crosswalk, walkway / sidewalk, drivable area piece); exterior ring ``[P>=3, 2]``."""

    element_id: str
    polygon: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "polygon", _as_polyline(f"polygon {self.element_id!r}", self.polygon, min_points=3)
        )
