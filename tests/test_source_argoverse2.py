"""Argoverse 2 adapter on the 4 real scenarios in shared/data/argoverse2-motion-forecasting."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import shapely

from conftest import shared_data_dir
from simmf.maps import DividerKind
from simmf.scene import AgentType
from simmf.sources.argoverse2 import AV2_MARK_KINDS, Argoverse2Source, read_scenario, road_edge_polylines
from simmf.sources.base import SourceError

pytestmark = pytest.mark.realdata

TRAIN = "train/0a0a2bb7-c4f4-44cd-958a-9ee15cb34aca"
VAL = "val/00a0ec58-1fb9-4a2b-bfd7-f4e5da7a9eff"
TEST = "test/0a0af725-fbc3-41de-b969-3be718f694e2"
API = "av2-api/0a1e6f0a-1817-4a98-b02e-db8c9327d151"


@pytest.fixture(scope="module")
def root() -> Path:
    return shared_data_dir("argoverse2-motion-forecasting")


@pytest.fixture(scope="module")
def native(root: Path) -> Argoverse2Source:
    return Argoverse2Source(root, dt=0.1, include_bike_lanes=True)


def test_splits_and_keys(root: Path) -> None:
    src = Argoverse2Source(root)
    assert src.splits() == ["train", "val", "test", "av2-api"]
    assert src.scene_keys("train") == [TRAIN]
    assert src.scene_keys("av2-api") == [API]
    with pytest.raises(KeyError, match="no split 'nope'"):
        src.scene_keys("nope")


def test_agent_types_and_drops(root: Path) -> None:
    """Counts from SOURCE.md: every track of a mapped type is kept at 10 Hz; the rest are counted drops."""
    src = Argoverse2Source(root, dt=0.1)
    expected = {
        TRAIN: {"vehicle": 29, "pedestrian": 5, "cyclist": 2},
        VAL: {"vehicle": 59, "pedestrian": 3, "cyclist": 1},  # the motorcyclist
        TEST: {"vehicle": 15, "pedestrian": 0, "cyclist": 0},
        API: {"vehicle": 32, "pedestrian": 12, "cyclist": 0},
    }
    for key, counts in expected.items():
        s = src.load_scene(key)
        got = {t.name.lower(): len(s.agents_of_type(t)) for t in AgentType}
        assert got == counts, key
    agent_drops = {k: v for k, v in src.drop_report().items() if not k.startswith("map:")}
    assert agent_drops == {
        "agent_type:background": 2 + 5 + 2,
        "agent_type:riderless_bicycle": 2 + 4,
        "agent_type:static": 5 + 4 + 8,
    }


def test_resampling_dt(root: Path, native: Argoverse2Source) -> None:
    s = Argoverse2Source(root).load_scene(TRAIN)  # default dt 0.5 s
    assert s.dt == 0.5 and s.num_timesteps == 22
    np.testing.assert_allclose(np.diff(s.timestamps), 0.5)
    ci = s.metadata["current_index"]
    assert ci == 9 and s.metadata["native_timesteps"][ci] == 49  # the last observed step stays a sample
    full = native.load_scene(TRAIN)
    assert full.num_timesteps == 110 and full.metadata["current_index"] == 49
    # the 0.5 s scene is the 10 Hz scene sampled at steps 4, 9, ..., 109 (same agents)
    idx = [full.index_of(a) for a in s.agent_ids]
    sub = full.states[idx][:, 4::5]
    np.testing.assert_array_equal(full.valid[idx][:, 4::5], s.valid)
    np.testing.assert_allclose(sub[s.valid], s.states[s.valid])
    # the test split has the 5 s history only: 10 samples ending at step 49
    t = Argoverse2Source(root).load_scene(TEST)
    assert t.num_timesteps == 10 and t.metadata["current_index"] == 9
    with pytest.raises(SourceError, match="option 'dt'"):
        Argoverse2Source(root, dt=0.0)  # dt=0.25 resamples (tests/test_scene_resample.py)


def test_matches_av2_reader(root: Path, native: Argoverse2Source) -> None:
    """The vectorised reader gives the same states as av2's own object-per-state loader."""
    from av2.datasets.motion_forecasting.scenario_serialization import load_argoverse_scenario_parquet

    for key in (TRAIN, API):
        sid = key.split("/")[1]
        sc = load_argoverse_scenario_parquet(root / key / f"scenario_{sid}.parquet")
        s = native.load_scene(key)
        by_id = {t.track_id: t for t in sc.tracks}
        for i, aid in enumerate(s.agent_ids):
            tr = by_id[str(aid)]
            steps = np.array([o.timestep for o in tr.object_states])
            ref = np.array([[*o.position, o.heading, *o.velocity] for o in tr.object_states])
            np.testing.assert_array_equal(np.flatnonzero(s.valid[i]), steps)
            np.testing.assert_allclose(s.states[i, steps], ref, rtol=1e-6, atol=1e-4)
        assert s.metadata["focal_track_id"] == sc.focal_track_id
        assert s.metadata["city"] == sc.city_name


def test_ego_and_focal(native: Argoverse2Source) -> None:
    for key in (TRAIN, VAL, TEST, API):
        s = native.load_scene(key)
        assert s.is_ego.sum() == 1 and s.agent_ids[s.ego_index] == "AV"
        focal = s.index_of(s.metadata["focal_track_id"])
        assert s.metadata["object_category"][focal] == 3  # FOCAL_TRACK
        assert s.types[s.ego_index] == AgentType.VEHICLE


def test_track_categories_kept(root: Path) -> None:
    """Each kept agent's AV2 ``object_category`` and the ids of every SCORED/FOCAL track equal the raw parquet's,
    also through the 0.5 s grid and the Scene.resample path (0.25 s)."""
    raw_cat = {}
    for key in (TRAIN, VAL, TEST, API):
        df = pd.read_parquet(next((root / key).glob("scenario_*.parquet")))
        raw_cat[key] = df.groupby("track_id")["object_category"].first().to_dict()
    want_scored = {TRAIN: ["89205", "89247", "89320"], VAL: ["72146"], TEST: ["9024"], API: ["138951", "139344"]}
    for dt in (0.1, 0.5, 0.25):
        src = Argoverse2Source(root, dt=dt)
        for key, cats in raw_cat.items():
            s = src.load_scene(key)
            assert s.metadata["object_category"] == [cats[str(a)] for a in s.agent_ids], (key, dt)
            assert s.metadata["scored_track_ids"] == sorted(a for a, c in cats.items() if c >= 2)
            assert s.metadata["scored_track_ids"] == want_scored[key]  # SOURCE.md scenarios, by hand


def test_lanes_and_graph(root: Path, native: Argoverse2Source) -> None:
    lanes_all = {TRAIN: 53, VAL: 63, TEST: 134, API: 71}  # SOURCE.md lane counts (every lane type)
    for key, n in lanes_all.items():
        m = native.load_scene(key).map
        assert m is not None and len(m.lanes) == n
        raw = json.loads(next((root / key).glob("log_map_archive_*.json")).read_text())["lane_segments"]
        li = m.lane_index
        n_links = 0
        for ln in m.lanes:
            # every kept successor exists in the raw data and connects end -> start
            assert set(ln.successors) <= {str(x) for x in raw[ln.lane_id]["successors"]}
            for succ in ln.successors:
                nxt = m.lanes[li[succ]]
                assert np.linalg.norm(ln.centerline[-1] - nxt.centerline[0]) < 0.05
                assert ln.lane_id in nxt.predecessors
                n_links += 1
            for nb in (*ln.left_neighbors, *ln.right_neighbors):  # neighbours run the same way
                other = m.lanes[li[nb]].centerline
                assert np.dot(ln.centerline[-1] - ln.centerline[0], other[-1] - other[0]) > 0
        assert n_links > 0.7 * len(m.lanes)
    vehicle_only = Argoverse2Source(root).load_scene(TRAIN).map
    raw = json.loads(next((root / TRAIN).glob("log_map_archive_*.json")).read_text())["lane_segments"]
    assert len(vehicle_only.lanes) == sum(v["lane_type"] != "BIKE" for v in raw.values()) == 30


def test_dividers_by_mark_type(root: Path, native: Argoverse2Source) -> None:
    for key in (TRAIN, VAL, TEST, API):
        m = native.load_scene(key).map
        raw = json.loads(next((root / key).glob("log_map_archive_*.json")).read_text())["lane_segments"]
        by_geom = {}
        for d in m.dividers:
            if d.divider_id.startswith("lb_"):
                k = np.round(d.polyline, 2)
                by_geom[k.tobytes()] = d.kind
                by_geom[k[::-1].tobytes()] = d.kind
        for v in raw.values():  # every raw lane boundary is a divider of the mapped kind
            for side in ("left", "right"):
                pts = np.round(np.array([[q["x"], q["y"]] for q in v[f"{side}_lane_boundary"]]), 2)
                assert by_geom[pts.tobytes()] == AV2_MARK_KINDS[v[f"{side}_lane_mark_type"]]
        geoms = [np.round(d.polyline, 2).tobytes() for d in m.dividers]
        assert len(set(geoms)) == len(geoms)  # shared boundaries are deduplicated
    kinds = Counter(d.kind for d in native.load_scene(VAL).map.dividers)
    assert kinds[DividerKind.DOUBLE_SOLID] > 0 and kinds[DividerKind.VIRTUAL] > 0  # NONE -> VIRTUAL
    assert AV2_MARK_KINDS["DASH_SOLID_YELLOW"] == DividerKind.SOLID_DASHED


def test_road_edges_and_areas(native: Argoverse2Source) -> None:
    m = native.load_scene(VAL).map
    assert len(m.drivable_areas) == 2 and len(m.crosswalks) == 4
    union = shapely.unary_union([shapely.Polygon(a.polygon) for a in m.drivable_areas])
    edges = [d for d in m.dividers if d.kind == DividerKind.CURB]
    assert edges
    for d in edges:
        assert union.boundary.distance(shapely.LineString(d.polyline)) < 1e-6
        a, b = d.polyline[:-1], d.polyline[1:]
        on = (np.abs(a / 30 - np.round(a / 30)) < 1e-3) & (np.abs(b / 30 - np.round(b / 30)) < 1e-3)
        same = np.abs(a - b) < 1e-3
        assert not (on & same).any(), "an edge piece lies on a 30 m tile line (a crop artefact)"
    # a hand-made L-shaped area cut by the grid keeps only its real outline
    sq = [np.array([[0.0, 0], [30, 0], [30, 30], [0, 30]]), np.array([[30.0, 0], [45, 0], [45, 30], [30, 30]])]
    lines = road_edge_polylines(sq)
    total = sum(float(np.linalg.norm(np.diff(pl, axis=0), axis=1).sum()) for pl in lines)
    assert total == pytest.approx(30.0)  # only the x = 45 side: x = 0, y = 0 and y = 30 are tile lines


def test_pedestrian_on_crosswalk(native: Argoverse2Source) -> None:
    s = native.load_scene(TRAIN)
    i = s.index_of("89247")
    assert s.types[i] == AgentType.PEDESTRIAN
    on = s.map.index.crosswalk_at(s.positions[i][s.valid[i]])
    assert (on >= 0).sum() > 5


def _copy(root: Path, key: str, tmp: Path) -> Path:
    dst = tmp / key
    shutil.copytree(root / key, dst)
    return dst


def test_bad_input(root: Path, tmp_path: Path) -> None:
    sid = TRAIN.split("/")[1]
    d = _copy(root, TRAIN, tmp_path)
    pq = d / f"scenario_{sid}.parquet"
    df = pd.read_parquet(pq)
    df.drop(columns=["heading"]).to_parquet(pq)
    with pytest.raises(SourceError, match=r"missing columns \['heading'\]"):
        read_scenario(pq)
    pd.concat([df, df.iloc[:1]]).to_parquet(pq)
    with pytest.raises(SourceError, match="duplicated"):
        read_scenario(pq)
    bad = df.copy()
    bad.loc[bad["track_id"] == bad["track_id"].iloc[0], "object_type"] = "spaceship"
    bad.to_parquet(pq)
    with pytest.raises(SourceError, match=r"object_type.*spaceship"):
        read_scenario(pq)
    nan = df.copy()
    nan.loc[nan.index[:4], "position_x"] = np.nan
    nan.to_parquet(pq)
    from simmf.sources.base import DropCounter

    drops = DropCounter()
    s = read_scenario(pq, 0.1, drops=drops)
    assert drops.as_dict()["row:non_finite_state"] == 4 and np.isfinite(s.states[s.valid]).all()
    (d / f"log_map_archive_{sid}.json").unlink()
    with pytest.raises(SourceError, match="map archive not found"):
        Argoverse2Source(tmp_path).load_scene(TRAIN)
    with pytest.raises(SourceError, match="not a directory"):
        Argoverse2Source(tmp_path / "absent")
