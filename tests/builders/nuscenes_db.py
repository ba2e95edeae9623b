"""Build a tiny nuScenes database in nuScenes' own on-disk format, for tests that go through the devkit.

Written files (what ``nuscenes.NuScenes`` and ``nuscenes.map_expansion.map_api.NuScenesMap`` read)::

    ROOT/<version>/{category,attribute,visibility,instance,sensor,calibrated_sensor,ego_pose,log,
                    scene,sample,sample_data,sample_annotation,map}.json
    ROOT/maps/basemap.png                        (the ``map`` table's raster; 10 x 10 px, never decoded)
    ROOT/maps/expansion/<location>.json           (map expansion, ``version`` 1.3 by default)
    ROOT/maps/prediction/prediction_scenes.json   (prediction-challenge tokens per scene name)

:func:`straight_road_map` is a 110 m straight road in the map-expansion JSON format (see
:data:`ROAD` for the geometry); :func:`default_scenes` puts a cast of agents on it that exercises the
category table, the parked-vehicle rule, single-annotation tracks, an annotation gap and jittered
keyframe timestamps. :func:`build_nuscenes_db` writes any list of :class:`SceneSpec`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Geometry of :func:`straight_road_map` (m). Eastbound lanes A (y=0) and B (y=3.5, left of A) on
#: x in [0, 50]; connector C continues A on [50, 60]; lane D on [60, 110]; westbound lane E (y=7.5)
#: from x=110 to 0; road divider at y=5.5; lane divider A|B at y=1.75 with a SINGLE_SOLID_WHITE
#: segment on [0, 25] and DOUBLE_DASHED_WHITE on [25, 50]; a NIL lane divider at y=-1.75 on
#: [60, 110]; crosswalk x in [80, 84] across D; walkway y in [-4, -1.75]; drivable area
#: x in [0, 110], y in [-1.75, 12] with an island (hole) x in [20, 30], y in [10, 11], plus a second
#: drivable polygon x in [110, 120], y in [-1.75, 1.75].
ROAD = {
    "lane_width": 3.5,
    "lanes": {
        "lane-A": ((0.0, 0.0), (50.0, 0.0)),
        "lane-B": ((0.0, 3.5), (50.0, 3.5)),
        "lane-D": ((60.0, 0.0), (110.0, 0.0)),
        "lane-E": ((110.0, 7.5), (0.0, 7.5)),
    },
    "connectors": {"conn-C": ((50.0, 0.0), (60.0, 0.0))},
    "dangling_tokens": ("ghost-lane-1", "ghost-lane-2"),
}

EGO_TOKEN_PREFIX = "ep"


def _quat(yaw: float) -> list[float]:
    """nuScenes quaternion ``[w, x, y, z]`` of a rotation by ``yaw`` (rad) about +z."""
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


# ================================================================================ map expansion
class _MapWriter:
    def __init__(self) -> None:
        self.node: list[dict[str, Any]] = []
        self.line: list[dict[str, Any]] = []
        self.polygon: list[dict[str, Any]] = []
        self._n = 0

    def nodes(self, pts: Sequence[tuple[float, float]]) -> list[str]:
        toks = []
        for x, y in pts:
            self._n += 1
            tok = f"node-{self._n}"
            self.node.append({"token": tok, "x": float(x), "y": float(y)})
            toks.append(tok)
        return toks

    def add_line(self, tok: str, pts: Sequence[tuple[float, float]]) -> list[str]:
        nodes = self.nodes(pts)
        self.line.append({"token": tok, "node_tokens": nodes})
        return nodes

    def add_polygon(
        self, tok: str, ext: Sequence[tuple[float, float]], holes: Sequence[Sequence[tuple[float, float]]] = ()
    ) -> str:
        self.polygon.append({
            "token": tok,
            "exterior_node_tokens": self.nodes(ext),
            "holes": [{"node_tokens": self.nodes(h)} for h in holes],
        })
        return tok


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _arcline(start: tuple[float, float], end: tuple[float, float]) -> list[dict[str, Any]]:
    yaw = math.atan2(end[1] - start[1], end[0] - start[0])
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    return [{
        "start_pose": [start[0], start[1], yaw],
        "end_pose": [end[0], end[1], yaw],
        "shape": "LSL",
        "radius": 999.999,
        "segment_length": [0.0, length, 0.0],
    }]


def straight_road_map(version: str = "1.3") -> dict[str, Any]:
    """The map-expansion JSON of :data:`ROAD` (one dict, as in ``maps/expansion/<location>.json``)."""
    w = _MapWriter()
    hw = ROAD["lane_width"] / 2  # type: ignore[operator]

    def seg(nodes: list[str], types: Sequence[str]) -> list[dict[str, str]]:
        return [{"node_token": n, "segment_type": t} for n, t in zip(nodes, types, strict=True)]

    # lane dividers: A|B (solid then double dashed), the NIL line right of D
    ab_nodes = w.add_line("line-div-AB", [(0.0, 1.75), (25.0, 1.75), (50.0, 1.75)])
    d_right = w.add_line("line-div-Dright", [(60.0, -1.75), (110.0, -1.75)])
    lane_divider = [
        {"token": "ld-AB", "line_token": "line-div-AB",
         "lane_divider_segments": seg(ab_nodes, ["SINGLE_SOLID_WHITE", "DOUBLE_DASHED_WHITE", "DOUBLE_DASHED_WHITE"])},
        {"token": "ld-Dright", "line_token": "line-div-Dright",
         "lane_divider_segments": seg(d_right, ["NIL", "NIL"])},
    ]
    w.add_line("line-road-div", [(0.0, 5.5), (110.0, 5.5)])
    road_divider = [{"token": "rd-1", "line_token": "line-road-div", "road_segment_token": ""}]

    # lane edge nodes that are not divider records
    a_right = w.nodes([(0.0, -1.75), (50.0, -1.75)])
    b_left = w.nodes([(0.0, 5.25), (50.0, 5.25)])
    d_left = w.nodes([(60.0, 1.75), (110.0, 1.75)])
    e_left = w.nodes([(110.0, 5.75), (0.0, 5.75)])  # westbound: left is -y
    e_right = w.nodes([(110.0, 9.25), (0.0, 9.25)])
    edge_line = w.add_line("line-edge", [(0.0, -1.75), (0.0, 1.75)]) and "line-edge"

    def lane(tok: str, poly: list[tuple[float, float]], left: list[dict[str, str]],
             right: list[dict[str, str]]) -> dict[str, Any]:
        return {
            "token": tok, "polygon_token": w.add_polygon(f"poly-{tok}", poly), "lane_type": "CAR",
            "from_edge_line_token": edge_line, "to_edge_line_token": edge_line,
            "left_lane_divider_segments": left, "right_lane_divider_segments": right,
        }

    lanes = [
        lane("lane-A", _rect(0, -hw, 50, hw), seg(ab_nodes, ["SINGLE_SOLID_WHITE"] + ["DOUBLE_DASHED_WHITE"] * 2),
             seg(a_right, ["NIL", "NIL"])),
        lane("lane-B", _rect(0, 1.75, 50, 5.25), seg(b_left, ["NIL", "NIL"]),
             seg(ab_nodes, ["SINGLE_SOLID_WHITE"] + ["DOUBLE_DASHED_WHITE"] * 2)),
        lane("lane-D", _rect(60, -hw, 110, hw), seg(d_left, ["NIL", "NIL"]), seg(d_right, ["NIL", "NIL"])),
        lane("lane-E", _rect(0, 5.75, 110, 9.25), seg(e_left, ["NIL", "NIL"]), seg(e_right, ["NIL", "NIL"])),
    ]
    lane_connector = [{"token": "conn-C", "polygon_token": w.add_polygon("poly-conn-C", _rect(50, -hw, 60, hw))}]
    ped_crossing = [{"token": "pc-1", "polygon_token": w.add_polygon("poly-pc-1", _rect(80, -hw, 84, hw))}]
    walkway = [{"token": "ww-1", "polygon_token": w.add_polygon("poly-ww-1", _rect(0, -4, 110, -1.75))}]
    drivable_area = [{
        "token": "da-1",
        "polygon_tokens": [
            w.add_polygon("poly-da-1", _rect(0, -1.75, 110, 12), holes=[_rect(20, 10, 30, 11)]),
            w.add_polygon("poly-da-2", _rect(110, -1.75, 120, 1.75)),
        ],
    }]
    arclines = {tok: _arcline(*ends) for tok, ends in {**ROAD["lanes"], **ROAD["connectors"]}.items()}  # type: ignore[dict-item]
    ghost1, ghost2 = ROAD["dangling_tokens"]  # type: ignore[misc]
    connectivity = {
        "lane-A": {"incoming": [], "outgoing": ["conn-C", ghost1]},
        "conn-C": {"incoming": ["lane-A"], "outgoing": ["lane-D"]},
        "lane-D": {"incoming": ["conn-C", ghost2], "outgoing": []},
        "lane-B": {"incoming": [], "outgoing": []},
        # lane-E is absent from connectivity on purpose
    }
    return {
        "version": version,
        "canvas_edge": [200.0, 200.0],
        "node": w.node, "line": w.line, "polygon": w.polygon,
        "drivable_area": drivable_area, "road_segment": [], "road_block": [], "lane": lanes,
        "ped_crossing": ped_crossing, "walkway": walkway, "stop_line": [], "carpark_area": [],
        "road_divider": road_divider, "lane_divider": lane_divider, "traffic_light": [],
        "arcline_path_3": arclines, "connectivity": connectivity, "lane_connector": lane_connector,
    }


# ================================================================================ database
@dataclasses.dataclass
class AgentSpec:
    """One annotated instance. ``poses``: sample index -> ``(x, y, yaw)`` (m, rad); ``attributes``:
    sample index -> attribute names (default: none); ``size``: nuScenes order ``(width, length, height)``."""

    instance: str
    category: str
    poses: dict[int, tuple[float, float, float]]
    attributes: dict[int, list[str]] = dataclasses.field(default_factory=dict)
    size: tuple[float, float, float] = (1.9, 4.6, 1.6)


@dataclasses.dataclass
class SceneSpec:
    """A scene: ``times_s`` are keyframe times (s from the first), ``ego`` the ego pose per keyframe."""

    name: str
    location: str
    times_s: list[float]
    ego: list[tuple[float, float, float]]
    agents: list[AgentSpec]
    t0_us: int = 1_533_000_000_000_000


ATTRIBUTES = ("vehicle.moving", "vehicle.parked", "vehicle.stopped", "pedestrian.moving",
              "pedestrian.standing", "cycle.with_rider", "cycle.without_rider")


def build_nuscenes_db(
    root: Path,
    scenes: Sequence[SceneSpec],
    version: str = "v1.0-mini",
    map_version: str = "1.3",
    maps: dict[str, dict[str, Any]] | None = None,
    prediction: dict[str, list[str]] | None = None,
) -> Path:
    """Write ``scenes`` (and the maps of their locations) as a nuScenes database under ``root``.

    ``maps``: location -> map-expansion JSON (default: :func:`straight_road_map` for every location).
    ``prediction``: scene name -> ``"<instance>_<sample>"`` tokens for ``prediction_scenes.json``
    (default: every VEHICLE-category instance at its middle annotation). Returns ``root``.
    """
    root = Path(root)
    tables: dict[str, list[dict[str, Any]]] = {k: [] for k in (
        "category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose",
        "log", "scene", "sample", "sample_data", "sample_annotation", "map")}
    tables["attribute"] = [{"token": f"attr-{a}", "name": a, "description": a} for a in ATTRIBUTES]
    tables["visibility"] = [{"token": "4", "level": "v80-100", "description": "visibility of whole object"}]
    tables["sensor"] = [{"token": "sensor-lidar", "channel": "LIDAR_TOP", "modality": "lidar"}]
    tables["calibrated_sensor"] = [{"token": "cs-lidar", "sensor_token": "sensor-lidar",
                                    "translation": [0.9, 0.0, 1.8], "rotation": [1.0, 0.0, 0.0, 0.0],
                                    "camera_intrinsic": []}]
    categories: dict[str, str] = {}
    pred: dict[str, list[str]] = {}
    locations = sorted({s.location for s in scenes})
    for sc in scenes:
        if len(sc.times_s) != len(sc.ego):
            raise ValueError(f"scene {sc.name}: {len(sc.times_s)} times but {len(sc.ego)} ego poses")
        log_tok = f"log-{sc.name}"
        tables["log"].append({"token": log_tok, "logfile": f"log-{sc.name}", "vehicle": "n015",
                              "date_captured": "2018-07-24", "location": sc.location})
        stoks = [f"{sc.name}-s{k:02d}" for k in range(len(sc.times_s))]
        for k, tok in enumerate(stoks):
            t = sc.times_s[k]
            ts = round(sc.t0_us + t * 1e6) if math.isfinite(t) else t
            tables["sample"].append({
                "token": tok, "timestamp": ts, "scene_token": f"scene-tok-{sc.name}",
                "prev": stoks[k - 1] if k else "", "next": stoks[k + 1] if k + 1 < len(stoks) else "",
            })
            x, y, yaw = sc.ego[k]
            tables["ego_pose"].append({"token": f"{EGO_TOKEN_PREFIX}-{tok}", "timestamp": ts,
                                       "translation": [x, y, 0.0], "rotation": _quat(yaw)})
            tables["sample_data"].append({
                "token": f"sd-{tok}", "sample_token": tok, "ego_pose_token": f"{EGO_TOKEN_PREFIX}-{tok}",
                "calibrated_sensor_token": "cs-lidar", "timestamp": ts, "fileformat": "pcd", "is_key_frame": True,
                "height": 0, "width": 0, "filename": f"samples/LIDAR_TOP/{tok}.pcd.bin",
                "prev": f"sd-{stoks[k - 1]}" if k else "", "next": f"sd-{stoks[k + 1]}" if k + 1 < len(stoks) else "",
            })
        tables["scene"].append({"token": f"scene-tok-{sc.name}", "log_token": log_tok, "nbr_samples": len(stoks),
                                "first_sample_token": stoks[0] if stoks else "",
                                "last_sample_token": stoks[-1] if stoks else "",
                                "name": sc.name, "description": "synthetic test scene"})
        pred.setdefault(sc.name, [])
        for ag in sc.agents:
            cat_tok = categories.setdefault(ag.category, f"cat-{ag.category}")
            ks = sorted(ag.poses)
            ann = [f"ann-{sc.name}-{ag.instance}-{k}" for k in ks]
            tables["instance"].append({"token": ag.instance, "category_token": cat_tok, "nbr_annotations": len(ks),
                                       "first_annotation_token": ann[0], "last_annotation_token": ann[-1]})
            for j, k in enumerate(ks):
                x, y, yaw = ag.poses[k]
                tables["sample_annotation"].append({
                    "token": ann[j], "sample_token": stoks[k], "instance_token": ag.instance,
                    "visibility_token": "4",
                    "attribute_tokens": [f"attr-{a}" for a in ag.attributes.get(k, [])],
                    "translation": [x, y, 1.0], "size": list(ag.size), "rotation": _quat(yaw),
                    "prev": ann[j - 1] if j else "", "next": ann[j + 1] if j + 1 < len(ann) else "",
                    "num_lidar_pts": 10, "num_radar_pts": 0,
                })
            if ag.category.startswith("vehicle.") and ag.category not in ("vehicle.bicycle", "vehicle.motorcycle"):
                pred[sc.name].append(f"{ag.instance}_{stoks[ks[len(ks) // 2]]}")
    tables["category"] = [{"token": tok, "name": name, "description": name} for name, tok in categories.items()]
    tables["map"] = [{"token": "map-raster", "log_tokens": [lg["token"] for lg in tables["log"]],
                      "category": "semantic_prior", "filename": "maps/basemap.png"}]

    (root / version).mkdir(parents=True, exist_ok=True)
    for name, rows in tables.items():
        (root / version / f"{name}.json").write_text(json.dumps(rows))
    (root / "maps" / "expansion").mkdir(parents=True, exist_ok=True)
    from PIL import Image

    Image.new("L", (10, 10)).save(root / "maps" / "basemap.png")
    for loc in locations:
        mp = (maps or {}).get(loc) or straight_road_map(map_version)
        (root / "maps" / "expansion" / f"{loc}.json").write_text(json.dumps(mp))
    (root / "maps" / "prediction").mkdir(parents=True, exist_ok=True)
    (root / "maps" / "prediction" / "prediction_scenes.json").write_text(
        json.dumps(prediction if prediction is not None else pred)
    )
    return root


# ================================================================================ default cast
#: Keyframe times with realistic jitter (nuScenes keyframes are 0.45 to 0.55 s apart).
DEFAULT_TIMES = [0.0, 0.5, 1.0, 1.55, 2.0, 2.45, 3.0, 3.5, 4.0, 4.5]


def _track(times: Sequence[float], x0: float, y0: float, vx: float, vy: float,
           ks: Sequence[int] | None = None) -> dict[int, tuple[float, float, float]]:
    yaw = math.atan2(vy, vx) if (vx or vy) else 0.0
    return {k: (x0 + vx * times[k], y0 + vy * times[k], yaw) for k in (ks if ks is not None else range(len(times)))}


def default_scenes() -> list[SceneSpec]:
    """Two scenes on ``boston-seaport``: ``scene-0061`` (official mini_train) and ``scene-0103``
    (mini_val). Instances of scene-0061 (token: category, behaviour):

    * ``car-b``: vehicle.car, east on lane B at 8 m/s, ``vehicle.moving`` -> VEHICLE;
    * ``car-parked``: vehicle.car, still, ``vehicle.parked`` at every keyframe -> dropped (parked);
    * ``car-start``: vehicle.car, parked for keyframes 0-3 then drives 6 m/s -> VEHICLE;
    * ``car-gap``: vehicle.car, west on lane E at 6 m/s, missing at keyframe 3 -> VEHICLE;
    * ``bus``: vehicle.bus.rigid on lane D at 4 m/s -> VEHICLE;
    * ``ped``: human.pedestrian.adult on the walkway at 1.2 m/s -> PEDESTRIAN;
    * ``police``: human.pedestrian.police_officer standing -> PEDESTRIAN;
    * ``stroller``: human.pedestrian.stroller -> dropped (category);
    * ``bike``: vehicle.bicycle at 4 m/s -> dropped (or CYCLIST with ``include_cyclists``);
    * ``cone``: movable_object.trafficcone -> dropped; ``dog``: animal -> dropped;
    * ``truck-once``: vehicle.truck annotated at keyframe 5 only -> dropped (single point).

    The ego drives east on lane A -> C -> D at 5 m/s.
    """
    t = DEFAULT_TIMES
    n = len(t)
    moving = {k: ["vehicle.moving"] for k in range(n)}
    start_attrs = {k: ["vehicle.parked"] if k < 4 else ["vehicle.moving"] for k in range(n)}
    start_poses = {k: ((12.0 if k < 4 else 12.0 + 6.0 * (t[k] - t[3])), 0.3, 0.0) for k in range(n)}
    agents = [
        AgentSpec("car-b", "vehicle.car", _track(t, 5.0, 3.5, 8.0, 0.0), moving),
        AgentSpec("car-parked", "vehicle.car", _track(t, 30.0, -1.2, 0.0, 0.0),
                  {k: ["vehicle.parked"] for k in range(n)}),
        AgentSpec("car-start", "vehicle.car", start_poses, start_attrs),
        AgentSpec("car-gap", "vehicle.car", _track(t, 100.0, 7.5, -6.0, 0.0, [0, 1, 2, 4, 5, 6]), moving),
        AgentSpec("bus", "vehicle.bus.rigid", _track(t, 62.0, 0.0, 4.0, 0.0), moving, size=(2.9, 11.0, 3.4)),
        AgentSpec("ped", "human.pedestrian.adult", _track(t, 10.0, -3.0, 1.2, 0.0),
                  {k: ["pedestrian.moving"] for k in range(n)}, size=(0.7, 0.8, 1.8)),
        AgentSpec("police", "human.pedestrian.police_officer", _track(t, 40.0, -3.5, 0.0, 0.0),
                  {k: ["pedestrian.standing"] for k in range(n)}, size=(0.6, 0.6, 1.8)),
        AgentSpec("stroller", "human.pedestrian.stroller", _track(t, 20.0, -3.0, 1.0, 0.0), size=(0.6, 1.0, 1.0)),
        AgentSpec("bike", "vehicle.bicycle", _track(t, 0.0, -1.0, 4.0, 0.0),
                  {k: ["cycle.with_rider"] for k in range(n)}, size=(0.6, 1.8, 1.5)),
        AgentSpec("cone", "movable_object.trafficcone", _track(t, 45.0, -1.6, 0.0, 0.0), size=(0.4, 0.4, 0.7)),
        AgentSpec("dog", "animal", _track(t, 70.0, -3.0, 0.5, 0.0), size=(0.3, 0.8, 0.5)),
        AgentSpec("truck-once", "vehicle.truck", {5: (90.0, 0.0, 0.0)}, {5: ["vehicle.moving"]}, size=(2.5, 7.0, 3.0)),
    ]
    ego = [(2.0 + 5.0 * tk, 0.0, 0.0) for tk in t]
    s1 = SceneSpec("scene-0061", "boston-seaport", list(t), ego, agents)
    t2 = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
    s2 = SceneSpec(
        "scene-0103", "boston-seaport", t2, [(60.0 + 3.0 * tk, 0.0, 0.0) for tk in t2],
        [AgentSpec("car-val", "vehicle.car", _track(t2, 70.0, 0.0, 3.0, 0.0),
                   {k: ["vehicle.moving"] for k in range(len(t2))})],
        t0_us=1_533_100_000_000_000,
    )
    return [s1, s2]
