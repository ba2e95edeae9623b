"""nuScenes adapter through nuscenes-devkit, on a small database written in nuScenes' own format
(tests/builders/nuscenes_db.py; no nuScenes download exists here)."""

from __future__ import annotations

import json
import math
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from builders.nuscenes_db import (
    DEFAULT_TIMES,
    AgentSpec,
    SceneSpec,
    build_nuscenes_db,
    default_scenes,
    straight_road_map,
)

pytest.importorskip("nuscenes")

from simmf.maps.elements import DividerKind
from simmf.scene.types import AgentType
from simmf.sources.base import SceneSource, SourceError
from simmf.sources.nuscenes import (
    NUSCENES_CATEGORY_MAP,
    NuScenesSource,
    quaternion_yaw,
    segment_kind_runs,
)


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_nuscenes_db(tmp_path_factory.mktemp("nusc"), default_scenes())


@pytest.fixture(scope="module")
def src(db: Path) -> NuScenesSource:
    s = NuScenesSource(db)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s.get_map("boston-seaport")
    return s


@pytest.fixture(scope="module")
def scene(src: NuScenesSource):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the dangling-connectivity warning is tested on its own
        return src.load_scene("scene-0061")


def _devkit_nusc(db: Path):
    from nuscenes.nuscenes import NuScenes

    return NuScenes("v1.0-mini", str(db), verbose=False)


def test_category_table_covers_the_23_nuscenes_categories() -> None:
    assert len(NUSCENES_CATEGORY_MAP) == 23
    keep = {c: t for c, t in NUSCENES_CATEGORY_MAP.items() if t is not None}
    assert {c for c, t in keep.items() if t == AgentType.VEHICLE} == {
        c for c in NUSCENES_CATEGORY_MAP
        if c.startswith("vehicle.") and c not in ("vehicle.bicycle", "vehicle.motorcycle")
    }
    assert {c for c, t in keep.items() if t == AgentType.PEDESTRIAN} == {
        c for c in NUSCENES_CATEGORY_MAP
        if c.startswith("human.pedestrian.") and c not in ("human.pedestrian.stroller", "human.pedestrian.wheelchair")
    }


def test_splits_are_the_official_mini_and_prediction_splits(src: NuScenesSource, db: Path) -> None:
    from nuscenes.eval.prediction.splits import get_prediction_challenge_split
    from nuscenes.utils.splits import mini_train, mini_val

    assert isinstance(src, SceneSource)
    assert src.splits() == ["mini_train", "mini_val", "pred_mini_train", "pred_mini_val"]
    assert src.scene_keys("mini_train") == [s for s in sorted(mini_train) if s == "scene-0061"]
    assert src.scene_keys("mini_val") == [s for s in sorted(mini_val) if s == "scene-0103"]
    sc = src.load_scene("scene-0103")
    assert sc.metadata["prediction_challenge"] == get_prediction_challenge_split("mini_val", str(db))
    with pytest.raises(KeyError, match="no split 'train'"):
        src.scene_keys("train")


def test_categories_parked_and_drops(scene, src: NuScenesSource) -> None:
    got = dict(zip(scene.agent_ids.tolist(), scene.types.tolist(), strict=True))
    assert got == {
        "ego": AgentType.VEHICLE, "bus": AgentType.VEHICLE, "car-b": AgentType.VEHICLE,
        "car-gap": AgentType.VEHICLE, "car-start": AgentType.VEHICLE,
        "ped": AgentType.PEDESTRIAN, "police": AgentType.PEDESTRIAN,
    }
    report = src.drop_report()
    for key, n in {
        "category:animal": 1, "category:human.pedestrian.stroller": 1, "category:movable_object.trafficcone": 1,
        "category:vehicle.bicycle": 1, "vehicle:always_parked": 1, "track:too_few_points": 1,
        "map:lane_graph:dangling_connectivity": 2,
    }.items():
        assert report[key] == n, key
    np.testing.assert_allclose(scene.sizes[scene.index_of("bus")], [11.0, 2.9])  # nuScenes size is (w, l, h)
    assert scene.metadata["categories"][scene.index_of("bus")] == "vehicle.bus.rigid"


@pytest.mark.filterwarnings("ignore:.*connectivity tokens name no lane")
def test_options_cyclists_and_parked_modes(db: Path) -> None:
    s = NuScenesSource(db, include_cyclists=True, parked_vehicles="keep").load_scene("scene-0061")
    assert s.types[s.index_of("bike")] == AgentType.CYCLIST and "car-parked" in s.agent_ids
    src = NuScenesSource(db, parked_vehicles="drop_annotations")
    s = src.load_scene("scene-0061")
    assert "car-parked" not in s.agent_ids  # every annotation dropped -> too few points
    assert s.valid[s.index_of("car-start")].tolist() == [False] * 4 + [True] * 6
    assert src.drop_report()["annotation:parked"] == 10 + 4
    with pytest.raises(ValueError, match="parked_vehicles"):
        NuScenesSource(db, parked_vehicles="maybe")


def test_ego_from_ego_pose_and_2hz_keyframes(scene, db: Path) -> None:
    nusc = _devkit_nusc(db)
    assert scene.dt == 0.5 and scene.num_timesteps == len(DEFAULT_TIMES)
    np.testing.assert_allclose(scene.timestamps, 0.5 * np.arange(len(DEFAULT_TIMES)))  # nominal grid
    real = np.diff(scene.metadata["sample_timestamps_us"]) * 1e-6
    np.testing.assert_allclose(real, np.diff(DEFAULT_TIMES), atol=1e-6)  # jittered real keyframes kept
    e = scene.ego_index
    assert scene.agent_ids[e] == "ego" and scene.is_ego.sum() == 1 and scene.valid[e].all()
    for k, stok in enumerate(scene.metadata["sample_tokens"]):
        sample = nusc.get("sample", stok)
        pose = nusc.get("ego_pose", nusc.get("sample_data", sample["data"]["LIDAR_TOP"])["ego_pose_token"])
        np.testing.assert_allclose(scene.positions[e, k], pose["translation"][:2], atol=1e-4)
    np.testing.assert_allclose(scene.sizes[e], [4.084, 1.73], atol=1e-5)


def test_velocities_are_backward_differences_of_real_times(scene) -> None:
    t = np.asarray(DEFAULT_TIMES)
    car = scene.index_of("car-b")
    np.testing.assert_allclose(scene.velocities[car, 1:], np.tile([8.0, 0.0], (len(t) - 1, 1)), atol=1e-4)
    assert np.all(scene.velocities[car, 0] == 0)  # first annotation: no past
    gap = scene.index_of("car-gap")  # annotated at keyframes 0, 1, 2, 4, 5, 6
    assert scene.valid[gap].tolist() == [True, True, True, False, True, True, True, False, False, False]
    x = scene.positions[gap, :, 0].astype(np.float64)
    assert scene.velocities[gap, 4, 0] == pytest.approx((x[4] - x[2]) / (t[4] - t[2]), abs=1e-4)
    start = scene.index_of("car-start")  # still until keyframe 3, then 6 m/s
    np.testing.assert_allclose(scene.velocities[start, :4, 0], 0.0, atol=1e-6)
    assert scene.velocities[start, 4, 0] == pytest.approx(6.0, abs=1e-4)  # past only: a central
    # difference at keyframe 3 would have mixed in the future motion
    assert math.cos(scene.headings[gap, 0] - math.pi) == pytest.approx(1.0)  # westbound


def test_quaternion_yaw_matches_devkit() -> None:
    from nuscenes.eval.common.utils import quaternion_yaw as devkit_yaw
    from pyquaternion import Quaternion

    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ref = [devkit_yaw(Quaternion(*qq)) for qq in q]
    np.testing.assert_allclose(np.cos(quaternion_yaw(q) - ref), 1.0, atol=1e-9)


def test_map_connectivity_dangling_filtered_with_counted_warning(scene, src: NuScenesSource, db: Path) -> None:
    fresh = NuScenesSource(db)
    with pytest.warns(UserWarning, match="2 connectivity tokens name no lane or lane_connector; dropped"):
        fresh.get_map("boston-seaport")
    assert fresh.drop_report() == {"map:lane_graph:dangling_connectivity": 2}
    m = scene.map
    lane = {ln.lane_id: ln for ln in m.lanes}
    assert set(lane) == {"lane-A", "lane-B", "lane-D", "lane-E", "conn-C"}
    assert lane["lane-A"].successors == ("conn-C",)  # 'ghost-lane-1' removed
    assert lane["conn-C"].successors == ("lane-D",) and lane["conn-C"].predecessors == ("lane-A",)
    assert lane["lane-D"].predecessors == ("conn-C",)  # 'ghost-lane-2' removed
    assert lane["lane-E"].successors == () and lane["conn-C"].is_intersection and not lane["lane-A"].is_intersection
    assert lane["lane-A"].left_neighbors == ("lane-B",) and lane["lane-B"].right_neighbors == ("lane-A",)
    assert lane["lane-E"].left_neighbors == ()  # opposite direction across the road divider
    np.testing.assert_allclose(lane["lane-A"].left_boundary, [[0, 1.75], [25, 1.75], [50, 1.75]])
    np.testing.assert_allclose(lane["lane-E"].left_boundary, [[110, 5.75], [0, 5.75]])  # westbound: left is -y
    np.testing.assert_allclose(lane["conn-C"].right_boundary, [[50, -1.75], [60, -1.75]])  # from its polygon
    stats = src.map_stats("boston-seaport")
    assert stats["lane_graph:dangling_connectivity"] == 2 and stats["lane:not_in_connectivity"] == 1
    # centerlines equal the devkit's discretisation (duplicates removed)
    from nuscenes.map_expansion.map_api import NuScenesMap

    nmap = NuScenesMap(str(src.root), "boston-seaport")
    ref = np.asarray(nmap.discretize_lanes(["lane-E"], 1.0)["lane-E"])[:, :2]
    np.testing.assert_allclose(lane["lane-E"].centerline, ref)
    assert np.allclose(lane["lane-E"].centerline[0], [110, 7.5]) and len(ref) == 111
    # the map is built once per location and shared by every scene on it
    assert src.load_scene("scene-0103").map is m


def test_map_divider_kinds_and_areas(scene) -> None:
    m = scene.map
    kinds = {
        d.divider_id: (d.kind, d.polyline.tolist()) for d in m.dividers if not d.divider_id.startswith("road_edge")
    }
    assert kinds == {
        "rd-1": (DividerKind.ROAD_DIVIDER, [[0, 5.5], [110, 5.5]]),
        "ld-AB:0": (DividerKind.SOLID, [[0, 1.75], [25, 1.75]]),
        "ld-AB:1": (DividerKind.DOUBLE_DASHED, [[25, 1.75], [50, 1.75]]),
        "ld-Dright": (DividerKind.VIRTUAL, [[60, -1.75], [110, -1.75]]),
    }
    edges = m.dividers_of_kind([DividerKind.CURB])
    assert len(edges) == 2  # drivable outline: one exterior and the island
    idx = m.index
    assert idx.crosswalk_at([[82.0, 0.0], [70.0, 0.0]]).tolist() == [0, -1]
    assert idx.walkway_at([[10.0, -3.0]]).tolist() == [0]
    on = idx.on_drivable([[25.0, 10.5], [25.0, 9.0], [115.0, 0.0], [50.0, -3.0]])
    assert on.tolist() == [False, True, True, False]  # island (hole), road, second polygon, walkway
    # an agent on the road is assigned its lane, heading-aware
    lane, _, _ = idx.lane_of([[30.0, 3.4], [30.0, 7.4]], [0.0, math.pi])
    assert [m.lanes[i].lane_id for i in lane] == ["lane-B", "lane-E"]


def test_segment_kind_runs() -> None:
    nodes = ["a", "b", "c", "d"]
    segs = [{"node_token": "a", "segment_type": "NIL"}, {"node_token": "c", "segment_type": "DOUBLE_SOLID_WHITE"}]
    assert segment_kind_runs(nodes, segs) == [(0, 2, DividerKind.VIRTUAL), (2, 3, DividerKind.DOUBLE_SOLID)]
    c: Counter[str] = Counter()
    weird = [{"node_token": "a", "segment_type": "SINGLE_WAVY_PURPLE"}]
    assert segment_kind_runs(nodes, weird, c) == [(0, 3, DividerKind.UNKNOWN)]
    assert c == {"lane_divider:unknown_segment_type:SINGLE_WAVY_PURPLE": 1}
    off_line = [{"node_token": "zz", "segment_type": "SINGLE_SOLID_WHITE"}]
    assert segment_kind_runs(nodes, off_line) == [(0, 3, DividerKind.SOLID)]


@pytest.mark.filterwarnings("ignore:.*connectivity tokens name no lane")
def test_trainval_and_prediction_challenge_splits(tmp_path: Path) -> None:
    from nuscenes.eval.prediction.splits import get_prediction_challenge_split

    base = default_scenes()[1]
    specs = [SceneSpec(name, base.location, base.times_s, base.ego, base.agents, t0_us=base.t0_us + i * 10**8)
             for i, name in enumerate(["scene-0001", "scene-0003", "scene-0301"])]
    for i, sp in enumerate(specs):  # instance tokens are unique per database
        sp.agents = [AgentSpec(f"{a.instance}-{i}", a.category, a.poses, a.attributes, a.size) for a in sp.agents]
    root = build_nuscenes_db(tmp_path, specs, version="v1.0-trainval")
    src = NuScenesSource(root, version="v1.0-trainval")
    assert src.splits() == ["train", "val", "pred_train", "pred_train_val", "pred_val"]
    assert src.scene_keys("train") == ["scene-0001", "scene-0301"] and src.scene_keys("val") == ["scene-0003"]
    # the challenge holds out the first 200 train scenes as train_val (scene-0001 .. scene-0300)
    assert src.scene_keys("pred_train_val") == ["scene-0001"] and src.scene_keys("pred_train") == ["scene-0301"]
    for split, name in (("train_val", "scene-0001"), ("train", "scene-0301"), ("val", "scene-0003")):
        assert src.load_scene(name).metadata["prediction_challenge"] == get_prediction_challenge_split(split, str(root))


def test_mirrored_lane_sides_are_fixed_from_geometry(tmp_path: Path) -> None:
    mp = straight_road_map()
    lane_b = next(r for r in mp["lane"] if r["token"] == "lane-B")
    lane_b["left_lane_divider_segments"], lane_b["right_lane_divider_segments"] = (
        lane_b["right_lane_divider_segments"], lane_b["left_lane_divider_segments"])
    src = NuScenesSource(build_nuscenes_db(tmp_path, default_scenes()[1:], maps={"boston-seaport": mp}))
    with pytest.warns(UserWarning, match="connectivity"):
        m = src.get_map("boston-seaport")
    b = m.lanes[m.lane_index["lane-B"]]
    np.testing.assert_allclose(b.left_boundary[:, 1], 5.25)
    np.testing.assert_allclose(b.right_boundary[:, 1], 1.75)
    assert src.map_stats("boston-seaport")["lane:boundaries_swapped"] == 1


# ----------------------------------------------------------------------------- bad input
def test_wrong_map_version_and_missing_files(tmp_path: Path) -> None:
    scenes = default_scenes()[1:]
    old = build_nuscenes_db(tmp_path / "old", scenes, map_version="1.0")
    with pytest.raises(SourceError, match=r"version 1\.0 is too old.*>= 1\.3.*nuScenes-map-expansion-v1\.3\.zip"):
        NuScenesSource(old).load_scene("scene-0103")
    with pytest.raises(SourceError, match=r"no 'v1\.0-trainval' table folder \(found \['v1\.0-mini'\]\)"):
        NuScenesSource(old, version="v1.0-trainval")
    (old / "maps" / "expansion" / "boston-seaport.json").unlink()
    with pytest.raises(SourceError, match=r"map expansion file not found.*download"):
        NuScenesSource(old).load_scene("scene-0103")
    (old / "v1.0-mini" / "sample_annotation.json").unlink()
    with pytest.raises(SourceError, match=r"missing nuScenes tables \['sample_annotation'\]"):
        NuScenesSource(old)
    with pytest.raises(SourceError, match="not a directory"):
        NuScenesSource(tmp_path / "nowhere")


@pytest.mark.parametrize(("times", "match"), [
    ([0.0, 0.5, 0.5, 1.0], r"'sample\.timestamp' is duplicated at sample 'scene-0103-s02'"),
    ([0.0, 0.5, float("nan"), 1.5], r"'sample\.timestamp' is NaN"),
])
def test_bad_timestamps(tmp_path: Path, times: list[float], match: str) -> None:
    spec = SceneSpec("scene-0103", "boston-seaport", times, [(0.0, 0.0, 0.0)] * len(times), [])
    src = NuScenesSource(build_nuscenes_db(tmp_path, [spec]))
    with pytest.raises(SourceError, match=match):
        src.load_scene("scene-0103")


@pytest.mark.filterwarnings("ignore:.*connectivity tokens name no lane")
def test_unknown_category_and_empty_scene(tmp_path: Path) -> None:
    t = [0.0, 0.5, 1.0]
    spec = SceneSpec("scene-0103", "boston-seaport", t, [(0.0, 0.0, 0.0)] * 3,
                     [AgentSpec("hover", "vehicle.hovercraft", {0: (1, 1, 0), 1: (2, 1, 0)})])
    src = NuScenesSource(build_nuscenes_db(tmp_path / "a", [spec]))
    with pytest.raises(SourceError, match=r"instance 'hover'.*'vehicle\.hovercraft' is neither mapped"):
        src.load_scene("scene-0103")
    empty = SceneSpec("scene-0103", "boston-seaport", [], [], [])
    src = NuScenesSource(build_nuscenes_db(tmp_path / "b", [empty]))
    with pytest.raises(SourceError, match="empty recording"):
        src.load_scene("scene-0103")


def test_map_json_round_trip_is_plain_json(db: Path) -> None:
    data = json.loads((db / "maps" / "expansion" / "boston-seaport.json").read_text())
    assert data["version"] == "1.3" and data == json.loads(json.dumps(straight_road_map()))
