"""Vector maps (lanes with their graph, dividers by kind, crosswalks, walkways, drivable area) and
their spatial indices."""

from simmf.maps.elements import (
    BARRIER_KINDS_DEFAULT,
    Divider,
    DividerKind,
    Lane,
    PolygonElement,
)
from simmf.maps.index import MapIndex
from simmf.maps.vector_map import MapValidationError, VectorMap

__all__ = [
    "BARRIER_KINDS_DEFAULT",
    "Divider",
    "DividerKind",
    "Lane",
    "MapIndex",
    "MapValidationError",
    "PolygonElement",
    "VectorMap",
]
