"""Argoverse 2 motion forecasting adapter: scenario parquet + log map archive JSON -> Scene + VectorMap.

Layout (the official one)::

    ROOT/<split>/<scenario_id>/scenario_<scenario_id>.parquet
    ROOT/<split>/<scenario_id>/log_map_archive_<scenario_id>.json

Every sub-folder of ``ROOT`` that holds scenario folders is a split (``train``, ``val``, ``test`` in
the release). Scene keys are ``"<split>/<scenario_id>"``; the scene id is the scenario id.

Tracks (10 Hz, 110 steps: 50 observed + 60 future; 50 observed only in the test split) are read
with pyarrow/pandas in one vectorised pass (av2's ``load_argoverse_scenario_parquet`` builds one
Python object per state; a test checks both give the same numbers) and resampled to ``dt``
(default 0.5 s; any multiple of 0.1 s, e.g. the native 0.1 s) on a grid that contains the last
observed step 49, so the "current" time of every scenario stays a sample
(``metadata["current_index"]``). Positions, headings and the dataset's velocities are taken at the
sampled steps, not averaged. Any other ``dt`` (e.g. 0.25 s) reads the 10 Hz scene and calls
:meth:`Scene.resample` on a grid through step 49 (``metadata["native_timesteps"]`` is then None).

Object types are mapped explicitly (:data:`AV2_TYPE_MAP`); dropped types are counted in
:meth:`Argoverse2Source.drop_report`. The ego (track ``"AV"``) has ``is_ego``; the focal track id,
the city, each agent's raw type and track category (``object_category``, one per agent; AV2's
``TrackCategory`` numbers) and the ids of all tracks the multi-agent challenge scores
(``scored_track_ids``: category SCORED_TRACK or FOCAL_TRACK, also when the adapter dropped the track)
are kept in ``metadata``. AV2 gives no object sizes: sizes are per-type defaults
(:data:`AV2_DEFAULT_SIZES`, m).

The map is read with ``av2.map.map_api.ArgoverseStaticMap``: lane segments (centerlines from
``get_lane_segment_centerline``), successors / predecessors (dangling ids removed and counted),
left / right neighbours (kept when they run the same way; AV2 also names the opposite-direction
lane across the centre line as a neighbour, which is not a lane change), lane boundaries as
dividers by mark type (:data:`AV2_MARK_KINDS`; shared boundaries deduplicated), pedestrian
crossings, drivable areas, and optionally the drivable-area outline as ``CURB`` road edges (the
map is tiled on a 30 m grid: outline pieces on tile lines are crop artefacts and are not edges).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from simmf.maps.elements import Divider, DividerKind, Lane, PolygonElement
from simmf.maps.geometry import line_key
from simmf.maps.vector_map import VectorMap, drop_dangling_references
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType, map_agent_type
from simmf.sources.base import DropCounter, SourceError, check_dt, require_dir, stride_for_dt

#: Native sampling period of AV2 tracks (s).
AV2_NATIVE_DT = 0.1
#: Last observed timestep of an AV2 scenario (0-based; 5 s of history at 10 Hz).
AV2_CURRENT_TIMESTEP = 49

#: AV2 object types -> :class:`AgentType`; ``None`` drops the track (counted).
AV2_TYPE_MAP: dict[str, AgentType | None] = {
    "vehicle": AgentType.VEHICLE,
    "bus": AgentType.VEHICLE,
    "pedestrian": AgentType.PEDESTRIAN,
    "cyclist": AgentType.CYCLIST,
    "motorcyclist": AgentType.CYCLIST,
    "static": None,
    "background": None,
    "construction": None,
    "riderless_bicycle": None,
    "unknown": None,
}

#: AV2's ``TrackCategory`` values (``object_category``): 0 TRACK_FRAGMENT, 1 UNSCORED_TRACK, 2 SCORED_TRACK,
#: 3 FOCAL_TRACK. The multi-agent challenge scores every track of category >= 2.
AV2_SCORED_CATEGORY, AV2_FOCAL_CATEGORY = 2, 3

#: Default ``(length, width)`` (m) per AV2 object type (the dataset has no sizes).
AV2_DEFAULT_SIZES: dict[str, tuple[float, float]] = {
    "vehicle": (4.6, 1.9),
    "bus": (12.0, 2.6),
    "pedestrian": (0.6, 0.6),
    "cyclist": (1.8, 0.7),
    "motorcyclist": (2.2, 0.9),
}

#: AV2 lane mark types -> :class:`DividerKind`.
AV2_MARK_KINDS: dict[str, DividerKind] = {
    "DASHED_WHITE": DividerKind.DASHED,
    "DASHED_YELLOW": DividerKind.DASHED,
    "SOLID_WHITE": DividerKind.SOLID,
    "SOLID_YELLOW": DividerKind.SOLID,
    "SOLID_BLUE": DividerKind.SOLID,
    "DOUBLE_SOLID_WHITE": DividerKind.DOUBLE_SOLID,
    "DOUBLE_SOLID_YELLOW": DividerKind.DOUBLE_SOLID,
    "DOUBLE_DASH_WHITE": DividerKind.DOUBLE_DASHED,
    "DOUBLE_DASH_YELLOW": DividerKind.DOUBLE_DASHED,
    "DASH_SOLID_WHITE": DividerKind.SOLID_DASHED,
    "DASH_SOLID_YELLOW": DividerKind.SOLID_DASHED,
    "SOLID_DASH_WHITE": DividerKind.SOLID_DASHED,
    "SOLID_DASH_YELLOW": DividerKind.SOLID_DASHED,
    "NONE": DividerKind.VIRTUAL,
    "UNKNOWN": DividerKind.UNKNOWN,
}

REQUIRED_COLUMNS: tuple[str, ...] = (
    "observed", "track_id", "object_type", "object_category", "timestep", "position_x", "position_y",
    "heading", "velocity_x", "velocity_y", "scenario_id", "start_timestamp", "num_timestamps",
    "focal_track_id", "city",
)
_STATE_COLUMNS = ("position_x", "position_y", "heading", "velocity_x", "velocity_y")
_TILE_M = 30.0  # AV2 drivable areas are cut on a 30 m grid


def _import_av2_map() -> Any:
    try:
        from av2.map.map_api import ArgoverseStaticMap
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the Argoverse 2 adapter reads maps with the av2 package: pip install 'simmf[av2]' "
            f"(av2==0.3.6) ({e})"
        ) from e
    return ArgoverseStaticMap


class Argoverse2Source:
    """Argoverse 2 motion forecasting scenarios (see the module docstring).

    Options: ``dt`` (s, default 0.5; multiples of 0.1 sub-sample, others resample), ``include_bike_lanes``
    (BIKE lane segments as lanes; default False: vehicle and bus lanes only, bike-lane boundaries still become
    dividers),
    ``road_edges`` (drivable-area outline as ``CURB`` dividers; default True), ``min_track_points``
    (tracks with fewer valid samples at ``dt`` are dropped; default 2), ``map_cache_size`` (maps kept
    in memory, default 8: each AV2 scenario has its own local map).
    """

    name = "argoverse2"

    def __init__(
        self,
        root: Path,
        dt: float = 0.5,
        include_bike_lanes: bool = False,
        road_edges: bool = True,
        min_track_points: int = 2,
        map_cache_size: int = 8,
    ) -> None:
        self.root = require_dir(root, "Argoverse 2")
        self.dt = check_dt(dt)
        if min_track_points < 1:
            raise SourceError(f"option 'min_track_points' must be >= 1, got {min_track_points}")
        self.include_bike_lanes = bool(include_bike_lanes)
        self.road_edges = bool(road_edges)
        self.min_track_points = int(min_track_points)
        self.map_cache_size = max(int(map_cache_size), 1)
        self._drops = DropCounter()
        self._maps: OrderedDict[str, VectorMap] = OrderedDict()
        self._splits: dict[str, list[str]] | None = None

    # ------------------------------------------------------------------ protocol
    def _scan(self) -> dict[str, list[str]]:
        if self._splits is None:
            found: dict[str, list[str]] = {}
            for d in sorted(p for p in self.root.iterdir() if p.is_dir()):
                ids = sorted(s.name for s in d.iterdir() if s.is_dir() and (s / f"scenario_{s.name}.parquet").is_file())
                if ids:
                    found[d.name] = ids
            if not found:
                raise SourceError(
                    f"Argoverse 2 root {str(self.root)!r}: no '<split>/<scenario_id>/scenario_<scenario_id>.parquet' "
                    f"files found"
                )
            order = {"train": 0, "val": 1, "test": 2}
            self._splits = dict(sorted(found.items(), key=lambda kv: (order.get(kv[0], 3), kv[0])))
        return self._splits

    def splits(self) -> list[str]:
        return list(self._scan())

    def scene_keys(self, split: str) -> list[str]:
        sp = self._scan()
        if split not in sp:
            raise KeyError(f"Argoverse 2 root {str(self.root)!r}: no split {split!r}; available {list(sp)}")
        return [f"{split}/{sid}" for sid in sp[split]]

    def drop_report(self) -> dict[str, int]:
        return self._drops.as_dict()

    def _paths(self, key: str) -> tuple[str, Path, Path]:
        split, sep, sid = key.partition("/")
        if not sep or not sid:
            raise KeyError(f"Argoverse 2 scene key {key!r}: expected '<split>/<scenario_id>'")
        d = self.root / split / sid
        return sid, d / f"scenario_{sid}.parquet", d / f"log_map_archive_{sid}.json"

    def load_scene(self, key: str) -> Scene:
        """The scenario ``key`` (``"<split>/<scenario_id>"``) at ``dt``, on its local map."""
        sid, parquet, map_json = self._paths(key)
        if not parquet.is_file():
            raise SourceError(f"{parquet}: scenario file not found")
        if not map_json.is_file():
            raise SourceError(f"{map_json}: map archive not found (every scenario folder needs one)")
        scene = read_scenario(parquet, self.dt, self.min_track_points, self._drops)
        if scene.scene_id != sid:
            raise SourceError(f"{parquet}: field 'scenario_id' is {scene.scene_id!r}, but the folder is {sid!r}")
        vmap = self.get_map(map_json)
        return scene.replace(map=vmap, map_id=vmap.map_id, metadata={**scene.metadata, "split": key.partition("/")[0]})

    # ------------------------------------------------------------------ maps
    def get_map(self, map_json: Path) -> VectorMap:
        """The :class:`VectorMap` of a ``log_map_archive_<id>.json`` (LRU-cached per map id)."""
        map_id = "av2:" + map_json.stem.removeprefix("log_map_archive_")
        if map_id in self._maps:
            self._maps.move_to_end(map_id)
            return self._maps[map_id]
        vmap = read_map(map_json, map_id, self.include_bike_lanes, self.road_edges, self._drops)
        self._maps[map_id] = vmap
        while len(self._maps) > self.map_cache_size:
            self._maps.popitem(last=False)
        return vmap


# ---------------------------------------------------------------------------------- tracks
def read_scenario(
    parquet: Path, dt: float = 0.5, min_track_points: int = 2, drops: DropCounter | None = None
) -> Scene:
    """Read one scenario parquet into a :class:`Scene` at ``dt`` (s) without a map.

    ``states [N, T, 5]``: position (m), heading (rad), the dataset's velocity (m/s), city frame.
    """
    import pandas as pd

    drops = drops if drops is not None else DropCounter()
    dt = check_dt(dt)
    k = round(dt / AV2_NATIVE_DT)
    if k < 1 or abs(k * AV2_NATIVE_DT - dt) > 1e-6:  # not a multiple of 0.1 s: resample the 10 Hz scene
        native = read_scenario(parquet, AV2_NATIVE_DT, 1, drops)
        sc = native.resample(dt, anchor=AV2_CURRENT_TIMESTEP * AV2_NATIVE_DT)
        keep = sc.valid.sum(axis=1) >= min_track_points
        drops.add("track:too_few_points_at_dt", int((~keep).sum()))
        kept = {**sc.metadata, "native_timesteps": None,
                "object_type": [x for x, k_ in zip(sc.metadata["object_type"], keep, strict=True) if k_],
                "object_category": [x for x, k_ in zip(sc.metadata["object_category"], keep, strict=True) if k_]}
        return sc.select_agents(np.flatnonzero(keep)).replace(metadata=kept)
    stride = stride_for_dt(dt, AV2_NATIVE_DT)
    try:
        df = pd.read_parquet(parquet)
    except Exception as e:
        raise SourceError(f"{parquet}: unreadable parquet file ({type(e).__name__}: {e})") from e
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise SourceError(
            f"{parquet}: missing columns {missing}; expected the AV2 scenario schema {list(REQUIRED_COLUMNS)}"
        )
    if len(df) == 0:
        raise SourceError(f"{parquet}: the scenario has no rows")
    sid = str(df["scenario_id"].iloc[0])
    num_ts = int(df["num_timestamps"].iloc[0])
    step = df["timestep"].to_numpy()
    if (step < 0).any() or (step >= num_ts).any():
        raise SourceError(f"{parquet}: field 'timestep' outside [0, num_timestamps={num_ts})")
    if df.duplicated(["track_id", "timestep"]).any():
        dup = df.loc[df.duplicated(["track_id", "timestep"], keep=False), ["track_id", "timestep"]].iloc[0]
        raise SourceError(
            f"{parquet}: duplicated (track_id, timestep) rows, e.g. track {dup['track_id']!r} at timestep "
            f"{int(dup['timestep'])}; each track has at most one row per timestep"
        )
    st = df.loc[:, list(_STATE_COLUMNS)].to_numpy(dtype=np.float64)
    finite = np.isfinite(st).all(axis=1)
    drops.add("row:non_finite_state", int((~finite).sum()))

    # sampled native steps: the grid through the current timestep 49
    # (the test split has rows up to step 49 only: the grid stops at the last step with data)
    phase = AV2_CURRENT_TIMESTEP % stride
    samples = np.arange(phase, int(step.max()) + 1, stride)
    slot = np.full(num_ts, -1, dtype=np.int64)
    slot[samples] = np.arange(samples.size)

    raw_types = df["object_type"].astype(str).to_numpy()
    track_ids, first_row, tix = np.unique(df["track_id"].astype(str).to_numpy(), return_index=True,
                                          return_inverse=True)  # first_row: first row of each track
    ttype = raw_types[first_row]
    if (raw_types != ttype[tix]).any():
        bad = track_ids[tix[raw_types != ttype[tix]][0]]
        raise SourceError(f"{parquet}: track {bad!r} changes field 'object_type' between rows")

    n_all, t = track_ids.size, samples.size
    states = np.full((n_all, t, 5), np.nan, dtype=np.float64)
    valid = np.zeros((n_all, t), dtype=bool)
    keep_row = finite & (slot[step] >= 0)
    states[tix[keep_row], slot[step[keep_row]]] = st[keep_row]
    valid[tix[keep_row], slot[step[keep_row]]] = True

    agent_type = np.full(n_all, -1, dtype=np.int64)
    for k, name in enumerate(ttype):
        try:
            at = map_agent_type(name, AV2_TYPE_MAP)
        except ValueError as e:
            raise SourceError(f"{parquet}: field 'object_type': {e}") from None
        if at is None:
            drops.add(f"agent_type:{name}")
        else:
            agent_type[k] = int(at)
    typed = agent_type >= 0
    short = typed & (valid.sum(axis=1) < min_track_points)
    drops.add("track:too_few_points_at_dt", int(short.sum()))
    keep = np.flatnonzero(typed & ~short)

    cats = df["object_category"].to_numpy()[first_row]
    focal = str(df["focal_track_id"].iloc[0])
    meta: dict[str, Any] = {
        "city": str(df["city"].iloc[0]),
        "focal_track_id": focal,
        "av_track_id": "AV",
        "current_index": int(slot[AV2_CURRENT_TIMESTEP]) if AV2_CURRENT_TIMESTEP <= step.max() else None,
        "native_dt": AV2_NATIVE_DT,
        "native_timesteps": [int(s) for s in samples],
        "start_timestamp_ns": float(df["start_timestamp"].iloc[0]),
        "object_type": [str(x) for x in ttype[keep]],
        "object_category": [int(x) for x in cats[keep]],
        # every track the multi-agent challenge scores (SCORED_TRACK / FOCAL_TRACK), dropped ones included
        "scored_track_ids": sorted(str(a) for a in track_ids[cats >= AV2_SCORED_CATEGORY]),
        "sizes_from": "per-type defaults (AV2 has no object sizes)",
        "velocity_from": "dataset",
    }
    sizes = np.array([AV2_DEFAULT_SIZES[str(x)] for x in ttype[keep]], dtype=np.float32).reshape(-1, 2)
    ids = track_ids[keep]
    st_k = states[keep]
    st_k[~valid[keep]] = np.nan
    return Scene(
        scene_id=sid,
        source="argoverse2",
        dt=float(dt),
        agent_ids=ids.astype(np.str_),
        types=agent_type[keep].astype(np.int8),
        states=st_k.astype(np.float32),
        valid=valid[keep],
        sizes=sizes,
        is_ego=ids == "AV",
        timestamps=samples.astype(np.float64) * AV2_NATIVE_DT,
        metadata=meta,
    )


# ---------------------------------------------------------------------------------- map
def _mark_kind(mark: Any, where: str) -> DividerKind:
    name = getattr(mark, "value", mark)
    try:
        return AV2_MARK_KINDS[str(name)]
    except KeyError:
        raise SourceError(f"{where}: unknown lane mark type {name!r}; known {sorted(AV2_MARK_KINDS)}") from None


def _same_direction(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    return float(np.dot(a[-1] - a[0], b[-1] - b[0])) > 0.0


def road_edge_polylines(areas: Sequence[NDArray[np.float64]], tile_m: float = _TILE_M) -> list[NDArray[np.float64]]:
    """Outline of the union of drivable-area polygons ``[P, 2]`` as polylines, without the pieces that
    lie on the ``tile_m`` grid (crop lines of the tiled AV2 map, not real road edges)."""
    polys = [shapely.Polygon(a) for a in areas if len(a) >= 3]
    polys = [p if p.is_valid else shapely.make_valid(p) for p in polys]
    if not polys:
        return []
    union = shapely.unary_union(polys)
    rings: list[NDArray[np.float64]] = []
    for g in getattr(union, "geoms", [union]):
        if isinstance(g, shapely.Polygon):
            rings += [np.asarray(r.coords)[:, :2] for r in (g.exterior, *g.interiors)]

    def on_grid(v: NDArray[np.float64]) -> NDArray[np.bool_]:
        return np.asarray(np.abs(v / tile_m - np.round(v / tile_m)) * tile_m < 0.02)

    out: list[NDArray[np.float64]] = []
    for r in rings:
        a, b = r[:-1], r[1:]
        crop = (on_grid(a[:, 0]) & on_grid(b[:, 0]) & (np.abs(a[:, 0] - b[:, 0]) < 0.02)) | (
            on_grid(a[:, 1]) & on_grid(b[:, 1]) & (np.abs(a[:, 1] - b[:, 1]) < 0.02)
        )
        if not crop.any():
            out.append(r)
            continue
        # rotate so the ring starts right after a crop segment, then keep the runs between crop segments
        k = int(np.flatnonzero(crop)[0]) + 1
        a, b, crop = np.roll(a, -k, axis=0), np.roll(b, -k, axis=0), np.roll(crop, -k)
        edges = np.flatnonzero(np.diff(np.concatenate([[1], crop.astype(np.int8), [1]])))
        for s0, s1 in zip(edges[::2], edges[1::2], strict=True):  # runs of non-crop segments [s0, s1)
            out.append(np.vstack([a[s0:s1], b[s1 - 1:s1]]))
    return [p for p in out if len(p) >= 2]


def _drop_references(lanes: list[Lane], ids: set[str]) -> tuple[list[Lane], int]:
    """Remove lane-graph references to ``ids``; return the lanes and how many references went."""
    if not ids:
        return lanes, 0
    out, n = [], 0
    for ln in lanes:
        ch: dict[str, Any] = {}
        for f in ("successors", "predecessors", "left_neighbors", "right_neighbors"):
            vals = getattr(ln, f)
            kept = tuple(x for x in vals if x not in ids)
            if len(kept) != len(vals):
                ch[f] = kept
                n += len(vals) - len(kept)
        out.append(dataclasses.replace(ln, **ch) if ch else ln)
    return out, n


def read_map(
    map_json: Path,
    map_id: str,
    include_bike_lanes: bool = False,
    road_edges: bool = True,
    drops: DropCounter | None = None,
) -> VectorMap:
    """Build the :class:`VectorMap` of one AV2 log map archive (see the module docstring)."""
    drops = drops if drops is not None else DropCounter()
    asm_cls = _import_av2_map()
    try:
        avm = asm_cls.from_json(Path(map_json))
    except (KeyError, ValueError, TypeError) as e:
        raise SourceError(f"{map_json}: not an AV2 log map archive ({type(e).__name__}: {e})") from e
    segs = avm.get_scenario_lane_segments()
    allowed = {"VEHICLE", "BUS"} | ({"BIKE"} if include_bike_lanes else set())
    lanes: list[Lane] = []
    dividers: list[Divider] = []
    seen: dict[bytes, int] = {}
    center: dict[str, NDArray[np.float64]] = {}
    kept_ids = {str(s.id) for s in segs if str(getattr(s.lane_type, "value", s.lane_type)) in allowed}
    drops.add("map:lane_type_not_included", len(segs) - len(kept_ids))
    for s in segs:
        where = f"{map_json}: lane segment {s.id}"
        for side, poly, mark in (
            ("left", s.left_lane_boundary.xyz[:, :2], s.left_mark_type),
            ("right", s.right_lane_boundary.xyz[:, :2], s.right_mark_type),
        ):
            kind = _mark_kind(mark, f"{where} {side}_lane_mark_type")
            if len(poly) < 2:
                drops.add("map:degenerate_boundary")
                continue
            key = line_key(np.asarray(poly, dtype=np.float64))
            if key in seen:
                k = seen[key]
                if dividers[k].kind != kind:
                    drops.add("map:conflicting_shared_boundary_mark")
                continue
            seen[key] = len(dividers)
            dividers.append(Divider(f"lb_{s.id}_{side}", kind, np.asarray(poly, dtype=np.float64)))
        lid = str(s.id)
        if lid not in kept_ids:
            continue
        center[lid] = np.asarray(avm.get_lane_segment_centerline(s.id), dtype=np.float64)[:, :2]
    for s in segs:
        lid = str(s.id)
        if lid not in kept_ids:
            continue
        nb: dict[str, tuple[str, ...]] = {}
        for side, nid in (("left_neighbors", s.left_neighbor_id), ("right_neighbors", s.right_neighbor_id)):
            if nid is None:
                nb[side] = ()
            elif str(nid) in center and not _same_direction(center[lid], center[str(nid)]):
                drops.add("map:opposite_direction_neighbor")
                nb[side] = ()
            else:
                nb[side] = (str(nid),)
        lanes.append(
            Lane(
                lane_id=lid,
                centerline=center[lid],
                left_boundary=s.left_lane_boundary.xyz[:, :2],
                right_boundary=s.right_lane_boundary.xyz[:, :2],
                successors=tuple(str(x) for x in s.successors),
                predecessors=tuple(str(x) for x in s.predecessors),
                left_neighbors=nb["left_neighbors"],
                right_neighbors=nb["right_neighbors"],
                is_intersection=bool(s.is_intersection),
            )
        )
    excluded = {str(s.id) for s in segs} - kept_ids
    lanes, n_excluded = _drop_references(lanes, excluded)
    drops.add("map:reference_to_excluded_lane", n_excluded)
    lanes, n_dangling = drop_dangling_references(lanes)
    drops.add("map:dangling_lane_reference", n_dangling)
    crosswalks = [
        PolygonElement(f"pc_{pc.id}", np.asarray(pc.polygon, dtype=np.float64)[:-1, :2])
        for pc in avm.get_scenario_ped_crossings()
    ]
    areas = [
        PolygonElement(f"da_{da.id}", np.asarray(da.xyz, dtype=np.float64)[:-1, :2])
        for da in avm.get_scenario_vector_drivable_areas()
    ]
    if road_edges:
        for i, pl in enumerate(road_edge_polylines([a.polygon for a in areas])):
            dividers.append(Divider(f"edge_{i}", DividerKind.CURB, pl))
    return VectorMap(
        map_id=map_id,
        lanes=tuple(lanes),
        dividers=tuple(dividers),
        crosswalks=tuple(crosswalks),
        drivable_areas=tuple(areas),
        source="argoverse2",
    )


__all__ = [
    "AV2_DEFAULT_SIZES",
    "AV2_FOCAL_CATEGORY",
    "AV2_MARK_KINDS",
    "AV2_SCORED_CATEGORY",
    "AV2_TYPE_MAP",
    "Argoverse2Source",
    "read_map",
    "read_scenario",
    "road_edge_polylines",
    "stride_for_dt",
]
