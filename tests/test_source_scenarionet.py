"""ScenarioNet adapter: real nuScenes-mini scenario pickles (skipped when absent) + synthetic bad input."""

from __future__ import annotations

import functools
import math
import os
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely

from builders import scenarionet_sd as sdb
from simmf.maps.elements import DividerKind
from simmf.scene.types import AgentType
from simmf.sources.base import SceneSource, SourceError
from simmf.sources.scenarionet import (
    NUSCENES_MINI_SPLITS,
    ScenarioNetSource,
    backward_velocities,
    hole_free_parts,
    polygons_from_rings,
    safe_load_pickle,
    split_polygon_boundaries,
    successors_from_geometry,
)

SHARED_DATA = Path(os.environ.get("SIMMF_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
MINI = SHARED_DATA / "nuscenes-mini-scenarionet"


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


# ============================================================================ reference kernels
def ref_backward_velocities(pos: np.ndarray, valid: np.ndarray, t: np.ndarray, max_gap: float) -> np.ndarray:
    out = np.zeros((*pos.shape[:2], 2))
    for i in range(pos.shape[0]):
        last = None
        for k in range(pos.shape[1]):
            if not valid[i, k]:
                continue
            if last is not None and t[k] - t[last] <= max_gap:
                out[i, k] = (pos[i, k] - pos[i, last]) / (t[k] - t[last])
            last = k
    return out


def ref_successors(lines: list[np.ndarray], max_dist: float, max_dh: float) -> list[set[int]]:
    out: list[set[int]] = []
    for a, la in enumerate(lines):
        ha = math.atan2(*(la[-1] - la[-2])[::-1])
        s = set()
        for b, lb in enumerate(lines):
            hb = math.atan2(*(lb[1] - lb[0])[::-1])
            dh = abs((ha - hb + math.pi) % (2 * math.pi) - math.pi)
            if a != b and np.linalg.norm(la[-1] - lb[0]) <= max_dist and dh <= max_dh:
                s.add(b)
        out.append(s)
    return out


def test_backward_velocities_match_reference_and_use_no_future() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(7, 12, 2)).cumsum(axis=1)
    valid = rng.random((7, 12)) > 0.3
    t = np.cumsum(rng.uniform(0.4, 0.6, size=12))
    got = backward_velocities(pos, valid, t, max_gap_s=1.2)
    np.testing.assert_allclose(got, ref_backward_velocities(pos, valid, t, 1.2), atol=1e-12)
    # changing the future never changes the past
    pos2 = pos.copy()
    pos2[:, 8:] += 100.0
    got2 = backward_velocities(pos2, valid, t, 1.2)
    np.testing.assert_array_equal(got[:, :8], got2[:, :8])


def test_successors_from_geometry_match_brute_force() -> None:
    rng = np.random.default_rng(1)
    lines = []
    for _ in range(40):  # short lanes on a coarse grid so that many ends meet many starts
        p0 = rng.integers(0, 4, size=2).astype(float) * 5
        ang = rng.integers(0, 8) * np.pi / 4
        p1 = p0 + 5 * np.array([np.cos(ang), np.sin(ang)])
        lines.append(np.stack([p0, (p0 + p1) / 2, p1]) + rng.normal(scale=0.05, size=(3, 2)))
    got = successors_from_geometry(lines, 0.5, math.pi / 4)
    ref = ref_successors(lines, 0.5, math.pi / 4)
    assert [set(g) for g in got] == ref
    assert sum(len(r) for r in ref) > 10  # the test exercises real matches


def test_split_polygon_boundaries_known_answers() -> None:
    c = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    ring = np.array([[0, -1.5], [10, -1.5], [10, 1.5], [0, 1.5], [0, -1.5]], dtype=float)
    for r in (ring, ring[::-1]):  # either orientation
        left, right = split_polygon_boundaries(c, r)
        np.testing.assert_allclose(left, [[0, 1.5], [10, 1.5]])
        np.testing.assert_allclose(right, [[0, -1.5], [10, -1.5]])
    # against the driving direction the sides swap
    left, right = split_polygon_boundaries(c[::-1].copy(), ring)
    np.testing.assert_allclose(left, [[10, -1.5], [0, -1.5]])
    # a curved lane (quarter circle, radius 20 m, width 3.5 m, turning left)
    th = np.linspace(0, np.pi / 2, 30)
    arc = lambda r: np.stack([r * np.sin(th), 20 - r * np.cos(th)], axis=1)  # noqa: E731
    ring = np.concatenate([arc(21.75), arc(18.25)[::-1]])
    left, right = split_polygon_boundaries(arc(20.0), ring)
    np.testing.assert_allclose(np.linalg.norm(left - [0, 20], axis=1), 18.25)  # inner edge is on the left
    np.testing.assert_allclose(np.linalg.norm(right - [0, 20], axis=1), 21.75)
    assert np.linalg.norm(left[0] - [0, 1.75]) < 1e-9 and right[-1][0] == pytest.approx(21.75)
    # a ring that is not a strip around the centerline
    assert split_polygon_boundaries(c, np.array([[0, 1], [10, 1], [10, 3], [0, 3]], dtype=float)) is None


def test_hole_free_parts_tile_polygons_with_holes() -> None:
    rng = np.random.default_rng(2)
    u_hole = [(3, 3), (7, 3), (7, 7), (6, 7), (6, 4), (4, 4), (4, 7), (3, 7)]  # non-convex (U-shaped)
    cases = [shapely.Polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [u_hole])]
    for _ in range(5):
        cx, cy = rng.uniform(2, 18, size=(2, 6))
        discs = [shapely.Point(x, y).buffer(rng.uniform(0.3, 1.2)) for x, y in zip(cx, cy, strict=True)]
        holes = shapely.union_all(discs)
        cases.append(shapely.box(0, 0, 20, 20).difference(holes))
    for geom in cases:
        parts = [shapely.Polygon(p) for p in hole_free_parts(geom)]
        assert all(p.is_valid and len(p.interiors) == 0 for p in parts)
        assert sum(p.area for p in parts) == pytest.approx(geom.area, rel=1e-9)
        assert shapely.symmetric_difference(shapely.union_all(parts), geom).area < 1e-6 * geom.area


def test_polygons_from_rings_even_odd() -> None:
    outer = np.array(shapely.box(0, 0, 10, 10).exterior.coords)
    hole = np.array(shapely.box(2, 2, 8, 8).exterior.coords)
    island = np.array(shapely.box(4, 4, 6, 6).exterior.coords)
    other = np.array(shapely.box(20, 0, 21, 1).exterior.coords)
    polys = polygons_from_rings([hole, outer, island, other])
    assert sorted(round(p.area, 6) for p in polys) == [1.0, 4.0, 64.0]
    assert sorted(len(p.interiors) for p in polys) == [0, 0, 1]


# ============================================================================ safe unpickling
class _Evil:
    def __reduce__(self) -> tuple:
        return (os.system, ("echo pwned",))


def test_restricted_unpickler_refuses_code_and_accepts_numpy(tmp_path: Path) -> None:
    bad = tmp_path / "evil.pkl"
    bad.write_bytes(pickle.dumps({"x": _Evil()}))
    with pytest.raises(SourceError, match=r"evil\.pkl.*global '(posix|nt)\.system' is not allowed"):
        safe_load_pickle(bad)
    good = tmp_path / "good.pkl"
    obj = {"a": np.arange(3.0), "s": {1, 2}, "f": frozenset({"x"}), "n": np.float64(2.5), "t": (1, [2])}
    good.write_bytes(pickle.dumps(obj, protocol=4))
    back = safe_load_pickle(good)
    np.testing.assert_array_equal(back["a"], obj["a"])
    assert back["s"] == {1, 2} and back["n"] == 2.5 and back["t"] == (1, [2])
    trunc = tmp_path / "trunc.pkl"
    trunc.write_bytes(good.read_bytes()[:20])
    with pytest.raises(SourceError, match=r"trunc\.pkl"):
        safe_load_pickle(trunc)


# ============================================================================ synthetic scenarios
def _src(tmp_path: Path, *sds: dict, **kw: object) -> ScenarioNetSource:
    for sd in sds:
        sdb.write(tmp_path, sd)
    return ScenarioNetSource(tmp_path, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda sd: sd.pop("tracks"), "lacks the top-level key 'tracks'"),
        (lambda sd: sd["metadata"]["ts"].__setitem__(3, np.nan), r"field 'metadata\.ts' contains NaN"),
        (lambda sd: sd["metadata"]["ts"].__setitem__(3, sd["metadata"]["ts"][2]), "duplicated timestamps"),
        (lambda sd: sd.__setitem__("tracks", {}), "empty recording"),
        (lambda sd: sd["tracks"]["ego"]["state"].pop("heading"), r"track 'ego': field 'state\.heading' is missing"),
        (lambda sd: sd["tracks"]["ego"].__setitem__("type", "HOVERCRAFT"), "'HOVERCRAFT' is neither mapped"),
        (lambda sd: sd["metadata"].__setitem__("sdc_id", "nobody"), "sdc_id"),
        (lambda sd: sd["tracks"]["ego"]["state"].__setitem__("valid", np.ones(5)), "expected 21 steps"),
    ],
)
def test_bad_input_raises_naming_the_field(tmp_path: Path, mutate, match: str) -> None:
    sd = sdb.scenario()
    mutate(sd)
    src = _src(tmp_path, sd, split_scheme="all")
    with pytest.raises(SourceError, match=match):
        src.load_scene("synthetic-0")


def test_drops_are_counted_and_short_tracks_dropped(tmp_path: Path) -> None:
    n = 21
    one = np.zeros(n)
    one[7] = 1.0  # a single valid source step: no valid 2 Hz step at all
    two = np.zeros(n)
    two[[0, 5]] = 1.0
    nan_track = sdb.track("VEHICLE", (0, 4), (3, 0), n)
    nan_track["state"]["position"][10, 0] = np.nan
    tracks = {
        "ego": sdb.track("VEHICLE", (0, 0), (5, 0), n),
        "cone": sdb.track("TRAFFIC_CONE", (3, 3), (0, 0), n),
        "barrier": sdb.track("TRAFFIC_BARRIER", (3, 4), (0, 0), n),
        "blip": sdb.track("PEDESTRIAN", (1, 1), (1, 0), n, valid=one),
        "short": sdb.track("CYCLIST", (1, 2), (2, 0), n, valid=two),
        "nanny": nan_track,
    }
    src = _src(tmp_path, sdb.scenario(tracks=tracks), split_scheme="all")
    sc = src.load_scene("synthetic-0")
    assert list(sc.agent_ids) == ["ego", "nanny", "short"]  # ego first, then sorted ids
    assert sc.types.tolist() == [AgentType.VEHICLE, AgentType.VEHICLE, AgentType.CYCLIST]
    assert sc.valid[2].tolist() == [True, True, False, False, False]
    assert sc.valid[1].tolist() == [True, True, False, True, True]  # the NaN step (t = 1.0 s) is invalid
    assert src.drop_report() == {
        "agent_type:TRAFFIC_BARRIER": 1, "agent_type:TRAFFIC_CONE": 1, "state:nan_steps": 1, "track:too_few_points": 1,
    }


def test_resampling_interpolates_non_integer_ratios(tmp_path: Path) -> None:
    tracks = {"ego": sdb.track("VEHICLE", (1.0, 2.0), (4.0, -2.0), 21)}
    src = _src(tmp_path, sdb.scenario(tracks=tracks), target_dt=0.25, split_scheme="all")
    sc = src.load_scene("synthetic-0")
    assert sc.dt == 0.25 and sc.num_timesteps == 9
    t = sc.timestamps
    np.testing.assert_allclose(sc.positions[0], np.stack([1 + 4 * t, 2 - 2 * t], axis=1), atol=1e-5)
    np.testing.assert_allclose(sc.velocities[0, 1:], np.tile([4.0, -2.0], (8, 1)), atol=1e-4)
    assert np.all(sc.velocities[0, 0] == 0)  # first step: no past, no future used
    with pytest.raises(SourceError, match="finer than the source step"):
        ScenarioNetSource(tmp_path, target_dt=0.05, split_scheme="all").load_scene("synthetic-0")


def test_stored_lane_graph_and_waymo_style_features(tmp_path: Path) -> None:
    line = lambda x0, x1, y=0.0: np.array([[x0, y, 0.0], [(x0 + x1) / 2, y, 0.0], [x1, y, 0.0]])  # noqa: E731
    feats = {
        "1": {"type": "LANE_SURFACE_STREET", "polyline": line(0, 10), "exit_lanes": ["2", "999"],
              "entry_lanes": [], "left_neighbor": [{"feature_id": "3"}], "right_neighbor": [], "speed_limit_mph": 25},
        "2": {"type": "LANE_FREEWAY", "polyline": line(10, 20), "entry_lanes": ["1"], "exit_lanes": []},
        "3": {"type": "LANE_SURFACE_STREET", "polyline": line(0, 10, 3.5), "exit_lanes": [], "entry_lanes": []},
        "4": {"type": "LANE_BIKE_LANE", "polyline": line(0, 10, -3.0)},
        "5": {"type": "ROAD_LINE_SOLID_DOUBLE_YELLOW", "polyline": line(0, 20, 5.5)},
        "6": {"type": "ROAD_LINE_BROKEN_SINGLE_WHITE", "polyline": line(0, 20, 1.75)},
        "7": {"type": "ROAD_EDGE_BOUNDARY", "polyline": line(0, 20, -1.75)},
        "8": {"type": "ROAD_EDGE_MEDIAN", "polyline": line(0, 20, 6.0)},
        "9": {"type": "CROSSWALK", "polygon": np.array([[12, -2], [14, -2], [14, 6], [12, 6]], dtype=float)},
        "10": {"type": "ROAD_EDGE_SIDEWALK", "polygon": np.array([[0, -4], [20, -4], [20, -2], [0, -2]], dtype=float)},
        "11": {"type": "STOP_SIGN", "position": np.zeros(3), "lane": ["1"]},
        "12": {"type": "ROAD_LINE_SOLID_SINGLE_YELLOW", "polyline": line(0, 20, 5.0)},
    }
    src = _src(tmp_path, sdb.scenario(map_features=feats), split_scheme="all")
    assert src.splits() == ["all"] and src.scene_keys("all") == ["synthetic-0"]
    sc = src.load_scene("synthetic-0")
    m = sc.map
    assert sorted(ln.lane_id for ln in m.lanes) == ["1", "2", "3"]  # the bike lane is dropped
    lane = {ln.lane_id: ln for ln in m.lanes}
    assert lane["1"].successors == ("2",) and lane["2"].predecessors == ("1",)
    assert lane["1"].left_neighbors == ("3",)
    assert lane["1"].speed_limit == pytest.approx(25 * 0.44704)
    kinds = {d.divider_id: d.kind for d in m.dividers}
    assert kinds == {"5": DividerKind.DOUBLE_SOLID, "6": DividerKind.DASHED, "7": DividerKind.CURB,
                     "8": DividerKind.ROAD_DIVIDER, "12": DividerKind.SOLID}  # no nuScenes semantics for waymo
    assert [c.element_id for c in m.crosswalks] == ["9"] and [w.element_id for w in m.walkways] == ["10"]
    assert m.index.crosswalk_at([[13.0, 0.0]]).tolist() == [0]
    assert src.drop_report() == {"map:lane:bike_lane": 1, "map:lane_graph:dangling_reference": 1}
    assert sc.metadata["map_stats"]["ignored:STOP_SIGN"] == 1
    # the same lanes without stored links: successors are rebuilt from geometry
    for f in feats.values():
        f.pop("exit_lanes", None), f.pop("entry_lanes", None)
    sdb.write(tmp_path, sdb.scenario(map_features=feats))
    sc2 = ScenarioNetSource(tmp_path, split_scheme="all").load_scene("synthetic-0")
    assert {ln.lane_id: ln.successors for ln in sc2.map.lanes} == {"1": ("2",), "2": (), "3": ()}


def test_summary_and_mapping_layout_and_explicit_splits(tmp_path: Path) -> None:
    sdb.write(tmp_path / "part_a", sdb.scenario("s-1"), "one.pkl")
    sdb.write(tmp_path / "part_b", sdb.scenario("s-2"), "two.pkl")
    (tmp_path / "dataset_summary.pkl").write_bytes(pickle.dumps({
        "one.pkl": {"id": "s-1", "dataset": "waymo"}, "two.pkl": {"id": "s-2", "dataset": "waymo"}}))
    (tmp_path / "dataset_mapping.pkl").write_bytes(pickle.dumps({"one.pkl": "part_a", "two.pkl": "part_b"}))
    src = ScenarioNetSource(tmp_path, splits={"train": ["s-2"], "val": ["s-1"]})
    assert isinstance(src, SceneSource)
    assert src.splits() == ["train", "val"] and src.scene_keys("train") == ["s-2"]
    assert src.load_scene("s-1").metadata["file"] == str(Path("part_a") / "one.pkl")
    (tmp_path / "part_b" / "two.pkl").unlink()
    with pytest.raises(SourceError, match=r"lists scenario file 'two\.pkl' but .* does not exist"):
        ScenarioNetSource(tmp_path).splits()


def test_discovery_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="not a directory"):
        ScenarioNetSource(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="no ScenarioNet scenario pickles"):
        ScenarioNetSource(tmp_path / "empty").splits()
    sdb.write(tmp_path / "dup", sdb.scenario("same"), "a.pkl")
    sdb.write(tmp_path / "dup", sdb.scenario("same"), "b.pkl")
    with pytest.raises(SourceError, match="'same' appears in two files"):
        ScenarioNetSource(tmp_path / "dup").splits()
    with pytest.raises(ValueError, match="target_dt"):
        ScenarioNetSource(tmp_path, target_dt=0)


# ============================================================================ real data
@pytest.fixture(scope="module")
def mini() -> ScenarioNetSource:
    if not MINI.is_dir():
        pytest.skip(f"real data folder {MINI} not present (set SIMMF_SHARED_DATA to the shared/data directory)")
    return ScenarioNetSource(MINI)


@functools.cache
def _raw(key: str) -> dict:
    for p in sorted(MINI.rglob("*.pkl")):
        if p.name.startswith("dataset_"):
            continue
        sd = safe_load_pickle(p)
        if sd["id"] == key:
            return sd
    raise KeyError(key)


@functools.cache
def _scene(key: str):
    return ScenarioNetSource(MINI).load_scene(key)


@pytest.mark.realdata
def test_real_discovery_and_official_mini_splits(mini: ScenarioNetSource) -> None:
    nusc_splits = pytest.importorskip("nuscenes.utils.splits")

    assert NUSCENES_MINI_SPLITS["mini_train"] == tuple(nusc_splits.mini_train)
    assert NUSCENES_MINI_SPLITS["mini_val"] == tuple(nusc_splits.mini_val)
    assert mini.splits() == ["mini_train", "mini_val"]
    keys = mini.scene_keys("mini_train") + mini.scene_keys("mini_val")
    assert len(keys) == 10 and len(set(keys)) == 10
    assert mini.scene_keys("mini_train") == sorted(nusc_splits.mini_train)
    assert mini.scene_keys("mini_val") == ["scene-0103", "scene-0916"]
    with pytest.raises(KeyError, match="no split 'train'"):
        mini.scene_keys("train")


@pytest.mark.realdata
def test_real_scene_0061_tracks(mini: ScenarioNetSource) -> None:
    sc = _scene("scene-0061")
    sd = _raw("scene-0061")
    assert sc.dt == 0.5 and sc.num_timesteps == 39  # 191 steps at 10 Hz = 19 s -> 39 keyframes
    np.testing.assert_allclose(sc.timestamps, 0.5 * np.arange(39))
    counts = {t.name: int((sc.types == t).sum()) for t in AgentType}
    assert counts == {"VEHICLE": 23, "PEDESTRIAN": 58, "CYCLIST": 5}  # ego included; 2 singletons dropped
    assert sc.metadata["map_location"] == "singapore-onenorth"
    assert sc.metadata["scenario_token"] == "cc8c0bf57f984915a77078b10eb33198"
    # the ego (SDC)
    assert sc.is_ego.sum() == 1 and sc.agent_ids[sc.ego_index] == "ego" and sc.valid[sc.ego_index].all()
    np.testing.assert_allclose(sc.sizes[sc.ego_index], [4.08, 1.73], atol=1e-5)
    # keyframes are taken exactly: positions / headings equal the source at [::5]
    for aid in sc.agent_ids[:15]:
        i = sc.index_of(aid)
        st = sd["tracks"][aid]["state"]
        v = st["valid"][::5] > 0
        assert sc.valid[i].tolist() == v.tolist()
        np.testing.assert_allclose(sc.positions[i][v], st["position"][::5, :2][v], atol=1e-3)
        np.testing.assert_allclose(_wrap(sc.headings[i][v] - st["heading"][::5][v]), 0, atol=1e-5)
    # velocities: backward differences of the keyframes (reference loop)
    ref = ref_backward_velocities(sc.positions.astype(np.float64), sc.valid, sc.timestamps, 1.5)
    np.testing.assert_allclose(np.nan_to_num(sc.velocities), ref, atol=1e-3)
    assert 3.0 < float(np.median(sc.speeds[sc.ego_index][1:])) < 6.0


@pytest.mark.realdata
def test_real_agent_counts_all_scenes_match_brute_force(mini: ScenarioNetSource) -> None:
    for key in ["scene-0103", "scene-0655", "scene-1077"]:
        sd, sc = _raw(key), _scene(key)
        ref = {t.name: 0 for t in AgentType}
        for tr in sd["tracks"].values():
            if tr["type"] in ref and (tr["state"]["valid"][::5] > 0).sum() >= 2:
                ref[tr["type"]] += 1
        assert {t.name: int((sc.types == t).sum()) for t in AgentType} == ref
    assert _scene("scene-0655").num_agents == 118 and int((_scene("scene-1077").types == 1).sum()) == 0


@pytest.mark.realdata
def test_real_map_lanes_successors_dividers(mini: ScenarioNetSource) -> None:
    sc = _scene("scene-0061")
    m = sc.map
    assert m.map_id == "scenarionet:scene-0061"
    assert len(m.lanes) == 460
    assert sum(ln.is_intersection for ln in m.lanes) == 247  # lane connectors (no polygon)
    kinds = {k.name: len(m.dividers_of_kind([k])) for k in DividerKind if m.dividers_of_kind([k])}
    assert kinds == {"DASHED": 72, "ROAD_DIVIDER": 25, "CURB": 29}
    assert len(m.crosswalks) == 0  # this converter version dropped ped_crossing
    # successors exist and connect geometrically; same set as the brute force
    lines = [ln.centerline for ln in m.lanes]
    ref = ref_successors(lines, 0.5, math.pi / 4)
    got = [{m.lane_index[s] for s in ln.successors} for ln in m.lanes]
    assert got == ref
    with_succ = sum(bool(s) for s in got)
    assert 0.85 < with_succ / len(m.lanes) < 0.95
    for ln in m.lanes:
        for s in ln.successors:
            nxt = m.lanes[m.lane_index[s]]
            assert np.linalg.norm(nxt.centerline[0] - ln.centerline[-1]) < 0.5
            assert ln.lane_id in nxt.predecessors
    # boundaries from the lane polygons: left on the left, right on the right, about a lane apart
    bl = [ln for ln in m.lanes if ln.left_boundary is not None]
    assert len(bl) == 213
    widths = []
    for ln in bl:
        mid = shapely.Point(ln.centerline[len(ln.centerline) // 2])
        lb, rb = shapely.LineString(ln.left_boundary), shapely.LineString(ln.right_boundary)
        widths.append(mid.distance(lb) + mid.distance(rb))
        c0, c1 = ln.centerline[0], ln.centerline[1]
        d, r = c1 - c0, ln.left_boundary[0] - c0
        assert d[0] * r[1] - d[1] * r[0] > 0
    assert 3.0 < float(np.median(widths)) < 4.0


@pytest.mark.realdata
def test_real_drivable_area_and_agents_on_lanes(mini: ScenarioNetSource) -> None:
    sc, sd = _scene("scene-0061"), _raw("scene-0061")
    m = sc.map
    rings = [np.asarray(f["polyline"]) for k, f in sd["map_features"].items() if k.startswith("boundary_")]
    ref = functools.reduce(shapely.symmetric_difference, [shapely.Polygon(r) for r in rings])  # even-odd
    pieces = [shapely.Polygon(p.polygon) for p in m.drivable_areas]
    assert sum(p.area for p in pieces) == pytest.approx(ref.area, rel=1e-6)
    assert ref.area == pytest.approx(42613, abs=1)
    ego = sc.ego_index
    assert m.index.on_drivable(sc.positions[ego][sc.valid[ego]]).all()
    lane, dist, _ = m.index.lane_of(sc.positions[ego][sc.valid[ego]], sc.headings[ego][sc.valid[ego]])
    assert (lane >= 0).all() and float(np.median(dist)) < 1.0
    # every moving vehicle is near a lane that points its way
    moving = [i for i in np.flatnonzero((sc.types == AgentType.VEHICLE) & ~sc.is_ego)
              if np.nanmax(sc.speeds[i][sc.valid[i]]) > 3.0]
    assert len(moving) == 7
    for i in moving:
        v = sc.valid[i]
        lane, dist, _ = m.index.lane_of(sc.positions[i][v], sc.headings[i][v], max_dist_m=2.0)
        assert (lane >= 0).mean() > 0.9


@pytest.mark.realdata
def test_real_scene_serialises_and_every_scene_loads(mini: ScenarioNetSource, tmp_path: Path) -> None:
    from simmf.sources.dataset_dir import DatasetDir, DatasetWriter

    w = DatasetWriter(tmp_path / "ds", source="scenarionet")
    sc = _scene("scene-0757")
    w.add(sc, "mini_train")
    back = DatasetDir(tmp_path / "ds").load("mini_train", "scene-0757")
    np.testing.assert_array_equal(back.states, sc.states)
    assert len(back.map.lanes) == len(sc.map.lanes) == 151
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        steps = {key: _scene(key).num_timesteps for key in mini.scene_keys("mini_val")}
    assert steps == {"scene-0103": 40, "scene-0916": 41}
