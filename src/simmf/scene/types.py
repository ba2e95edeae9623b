"""Agent types shared by every dataset adapter, the clique former and the model."""

from __future__ import annotations

import enum
from collections.abc import Mapping

import numpy as np


class AgentType(enum.IntEnum):
    """Agent categories. Stored as ``int8`` in :class:`~simmf.scene.Scene` arrays."""

    VEHICLE = 0
    PEDESTRIAN = 1
    CYCLIST = 2

    @classmethod
    def parse(cls, value: str | int | AgentType) -> AgentType:
        """Parse a name (case-insensitive) or an integer code; raise ``ValueError`` naming the value."""
        if isinstance(value, AgentType):
            return value
        if isinstance(value, (int, np.integer)):
            value = int(value)
            try:
                return cls(value)
            except ValueError:
                raise ValueError(
                    f"unknown agent type code {value!r}; expected one of {[int(t) for t in cls]}"
                ) from None
        try:
            return cls[str(value).strip().upper()]
        except KeyError:
            raise ValueError(
                f"unknown agent type {value!r}; expected one of {[t.name for t in cls]}"
            ) from None


#: Sentinel used in category mappings for categories a dataset adapter drops on purpose.
DROP = None


def map_agent_type(category: str, mapping: Mapping[str, AgentType | None]) -> AgentType | None:
    """Map a dataset category to an :class:`AgentType`, or ``None`` when the mapping drops it.

    The mapping is explicit: a category that is neither mapped nor listed as dropped raises
    ``ValueError``, so that a new category in a dataset release is never silently lost.
    Keys are matched exactly first, then by the longest prefix ending in ``.`` (nuScenes style,
    e.g. ``"vehicle."`` covers ``"vehicle.car"``).
    """
    if category in mapping:
        return mapping[category]
    best: str | None = None
    for key in mapping:
        if key.endswith(".") and category.startswith(key) and (best is None or len(key) > len(best)):
            best = key
    if best is not None:
        return mapping[best]
    raise ValueError(
        f"agent category {category!r} is neither mapped to an AgentType nor listed as dropped; "
        f"known keys: {sorted(mapping)}"
    )
