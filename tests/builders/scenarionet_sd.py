"""Small ScenarioNet scenario-description dicts (the format of ScenarioNet's converters), for tests of
bad input and of formats the real nuScenes files do not exercise (Waymo-style stored lane graphs,
crosswalks, sidewalks, road edges)."""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def track(
    kind: str, xy0: tuple[float, float], v: tuple[float, float], n: int, dt: float = 0.1,
    valid: np.ndarray | None = None, size: tuple[float, float] = (4.5, 1.9), category: str = "vehicle.car",
) -> dict[str, Any]:
    """A constant-velocity track of ``n`` steps: ``position [n, 3]``, ``heading``, ``velocity``
    (forward differences, as ScenarioNet stores them), ``valid``, ``length`` / ``width`` ``[n, 1]``."""
    t = dt * np.arange(n)
    pos = np.zeros((n, 3))
    pos[:, 0] = xy0[0] + v[0] * t
    pos[:, 1] = xy0[1] + v[1] * t
    val = np.ones(n) if valid is None else np.asarray(valid, dtype=np.float64)
    return {
        "type": kind,
        "state": {
            "position": pos,
            "heading": np.full(n, np.arctan2(v[1], v[0])),
            "velocity": np.tile(np.asarray(v, dtype=np.float64), (n, 1)),
            "valid": val,
            "length": np.full((n, 1), size[0]),
            "width": np.full((n, 1), size[1]),
            "height": np.full((n, 1), 1.5),
        },
        "metadata": {"type": category, "object_id": "x", "track_length": n},
    }


def scenario(
    sid: str = "synthetic-0", n: int = 21, dt: float = 0.1, dataset: str = "waymo",
    tracks: Mapping[str, Any] | None = None, map_features: Mapping[str, Any] | None = None,
    sdc: str | None = "ego",
) -> dict[str, Any]:
    """A scenario dict with an ego driving +x at 5 m/s unless ``tracks`` is given."""
    trs = dict(tracks) if tracks is not None else {"ego": track("VEHICLE", (0.0, 0.0), (5.0, 0.0), n, dt)}
    meta: dict[str, Any] = {"dataset": dataset, "id": sid, "scenario_id": sid, "sample_rate": dt,
                            "ts": dt * np.arange(n), "map": "synthetic-town", "coordinate": "right-handed"}
    if sdc is not None:
        meta["sdc_id"] = sdc
    return {"id": sid, "version": f"{dataset}-test", "length": n, "metadata": meta, "tracks": trs,
            "dynamic_map_states": {}, "map_features": dict(map_features or {})}


def write(root: Path, sd: Mapping[str, Any], name: str | None = None) -> Path:
    """Pickle ``sd`` as ``root / name`` (default ``sd_<id>.pkl``)."""
    root.mkdir(parents=True, exist_ok=True)
    p = root / (name or f"sd_{sd['id']}.pkl")
    p.write_bytes(pickle.dumps(dict(sd), protocol=4))
    return p
