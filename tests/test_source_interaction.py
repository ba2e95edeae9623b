"""INTERACTION adapter on the real recordings and Lanelet2 maps in shared/data/interaction."""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import shared_data_dir
from simmf.maps import DividerKind
from simmf.scene import AgentType
from simmf.sources.base import SourceError
from simmf.sources.interaction import InteractionSource, divider_kind, pair_markings

pytestmark = pytest.mark.realdata

SR = "DR_USA_Roundabout_SR"
EP0 = "DR_USA_Intersection_EP0"
OF = "DR_DEU_Roundabout_OF"


@pytest.fixture(scope="module")
def root() -> Path:
    return shared_data_dir("interaction")


@pytest.fixture(scope="module")
def src(root: Path) -> InteractionSource:
    return InteractionSource(root)


def test_split_by_location(src: InteractionSource) -> None:
    assert src.splits() == ["train", "val", "test"]
    locs = {sp: {k.split("/")[1] for k in src.scene_keys(sp)} for sp in src.splits()}
    assert locs["test"] == {OF} and locs["val"] == {SR}
    assert locs["train"] == {EP0, "DR_USA_Intersection_MA", "DR_DEU_Merging_MT", "DR_CHN_Roundabout_LN"}
    assert not (locs["train"] & (locs["val"] | locs["test"]))
    for sp in src.splits():
        keys = src.scene_keys(sp)
        assert keys == sorted(keys) and all(k.startswith(sp + "/") for k in keys)
    custom = InteractionSource(src.root, test_locations=[EP0], val_locations=[])
    assert {k.split("/")[1] for k in custom.scene_keys("test")} == {EP0}
    assert "val" not in custom.splits()
    with pytest.raises(SourceError, match="share locations"):
        InteractionSource(src.root, test_locations=[SR], val_locations=[SR])


def test_windows(src: InteractionSource) -> None:
    """8 s windows every 8 s at 0.5 s: SR spans frames 1..345, so windows start at frames 1, 81, 161, 241."""
    keys = src.scene_keys("val")
    assert keys == [f"val/{SR}/004/{f:06d}" for f in (1, 81, 161, 241)]
    s = src.load_scene(keys[1])
    assert s.dt == 0.5 and s.num_timesteps == 16
    np.testing.assert_allclose(s.timestamps, 8.1 + 0.5 * np.arange(16))
    overlapping = InteractionSource(src.root, stride_s=4.0, test_locations=[], val_locations=[SR])
    assert len(overlapping.scene_keys("val")) == 7  # starts 1, 41, ..., 241


def test_full_recording_agent_counts(root: Path) -> None:
    """One window over the whole SR recording at 10 Hz holds every track (SOURCE.md: 22 vehicles, 14 peds)."""
    s = InteractionSource(root, dt=0.1, window_s=34.5, test_locations=[], val_locations=[SR])
    keys = s.scene_keys("val")
    assert len(keys) == 1
    sc = s.load_scene(keys[0])
    assert len(sc.agents_of_type(AgentType.VEHICLE)) == 22
    assert len(sc.agents_of_type(AgentType.PEDESTRIAN)) == 14
    assert not sc.is_ego.any()
    # states are the CSV rows at their frames (reference: pandas)
    v = pd.read_csv(root / "recorded_trackfiles" / SR / "vehicle_tracks_004.csv")
    row = v[(v.track_id == 5)].iloc[10]
    i, t = sc.index_of("5"), int(row.frame_id) - 1
    np.testing.assert_allclose(sc.states[i, t], [row.x, row.y, row.psi_rad, row.vx, row.vy], rtol=1e-6)
    np.testing.assert_allclose(sc.sizes[i], [row.length, row.width], rtol=1e-6)


def test_resampled_window_matches_csv(root: Path, src: InteractionSource) -> None:
    key = src.scene_keys("val")[1]  # frames 81, 86, ..., 156
    s = src.load_scene(key)
    p = pd.read_csv(root / "recorded_trackfiles" / SR / "pedestrian_tracks_004.csv")
    frames = 81 + 5 * np.arange(16)
    for aid in s.agent_ids[s.types == AgentType.PEDESTRIAN]:
        rows = p[(p.track_id == aid) & p.frame_id.isin(frames)].sort_values("frame_id")
        i = s.index_of(aid)
        cols = ((rows.frame_id.to_numpy() - 81) // 5).astype(int)
        np.testing.assert_array_equal(np.flatnonzero(s.valid[i]), cols)
        np.testing.assert_allclose(s.states[i, cols][:, [0, 1, 3, 4]], rows[["x", "y", "vx", "vy"]].to_numpy(),
                                   rtol=1e-6)
        fast = np.hypot(rows.vx, rows.vy).to_numpy() >= 0.2
        np.testing.assert_allclose(s.states[i, cols[fast], 2], np.arctan2(rows.vy, rows.vx).to_numpy()[fast],
                                   atol=1e-5)


def test_map_lanes_graph(src: InteractionSource) -> None:
    for loc, n, n_succ in ((SR, 46, 42), (EP0, 59, 52), (OF, 48, 45), ("DR_CHN_Roundabout_LN", 94, 87)):
        m = src.get_map(loc)
        assert len(m.lanes) == n and sum(bool(ln.successors) for ln in m.lanes) == n_succ  # SOURCE.md
        li = m.lane_index
        for ln in m.lanes:
            for s in ln.successors:  # lanelets that follow share the boundary end points
                assert np.linalg.norm(ln.centerline[-1] - m.lanes[li[s]].centerline[0]) < 1e-6
                assert ln.lane_id in m.lanes[li[s]].predecessors
            for nb in ln.left_neighbors:  # a left neighbour's right boundary is this lane's left boundary
                assert np.allclose(m.lanes[li[nb]].right_boundary[[0, -1]], ln.left_boundary[[0, -1]])
    assert sum(len(ln.left_neighbors) for ln in src.get_map(EP0).lanes) == 15
    assert src.get_map(SR).lanes[0].speed_limit == pytest.approx(25 * 0.44704)  # 25 mph


def test_map_dividers_and_crosswalks(src: InteractionSource) -> None:
    kinds = Counter(d.kind for d in src.get_map(SR).dividers)
    # SOURCE.md line types of SR: curbstone 29, line_thin solid 23 / dashed 6 / solid_solid 4, virtual 36
    assert kinds == {DividerKind.CURB: 29, DividerKind.SOLID: 23, DividerKind.DASHED: 6,
                     DividerKind.DOUBLE_SOLID: 4, DividerKind.VIRTUAL: 36}
    assert Counter(d.kind for d in src.get_map("DR_CHN_Merging_ZS").dividers)[DividerKind.GUARD_RAIL] == 34
    # 8 pedestrian_marking lines at SR and 12 at OF are the two edges of 4 and 6 crossings
    assert len(src.get_map(SR).crosswalks) == 4 and len(src.get_map(OF).crosswalks) == 6
    assert divider_kind("line_thick", "dashed") == DividerKind.DASHED
    assert divider_kind("fence", None) == DividerKind.GUARD_RAIL
    assert divider_kind("stop_line", None) is None
    with pytest.raises(ValueError, match="unknown line string type"):
        divider_kind("laser_fence", None)


def test_pair_markings_brute_force() -> None:
    a = np.array([[0.0, 0], [0, 10]])
    b = a + np.array([3.0, 0])  # parallel, 3 m apart: one crossing
    c = np.array([[50.0, 0], [60, 0]])  # far away
    d = np.array([[0.0, 20], [0.2, 20]])  # too short
    e = np.array([[1.5, 30.0], [1.5, 40]])  # parallel but no overlap along the axis
    pairs, unpaired = pair_markings([a, b, c, d, e])
    assert pairs == [(0, 1)] and unpaired == [2, 3, 4]


def test_pedestrian_on_crosswalk(root: Path) -> None:
    s = InteractionSource(root, dt=0.1, window_s=34.5, test_locations=[], val_locations=[SR])
    sc = s.load_scene(s.scene_keys("val")[0])
    i = sc.index_of("P1")
    on = sc.map.index.crosswalk_at(sc.positions[i][sc.valid[i]])
    assert (on >= 0).sum() > 10  # P1 walks over a crossing of the SR roundabout


def test_map_in_track_frame(src: InteractionSource) -> None:
    """Every recording's vehicles drive on its map's lanelets (the frame check passes for all)."""
    for sp in src.splits():
        for key in src.scene_keys(sp)[:1]:
            s = src.load_scene(key)
            veh = s.agents_of_type(AgentType.VEHICLE)
            p = s.positions[veh][s.valid[veh]]
            lane, _, _ = s.map.index.lane_of(p, max_dist_m=3.0)
            assert (lane >= 0).mean() > 0.9


def _fake_root(root: Path, tmp: Path, loc: str = SR, map_from: str | None = None) -> Path:
    (tmp / "maps").mkdir(parents=True)
    shutil.copy(root / "maps" / f"{map_from or loc}.osm", tmp / "maps" / f"{loc}.osm")
    shutil.copytree(root / "recorded_trackfiles" / loc, tmp / "recorded_trackfiles" / loc)
    return tmp


def test_map_frame_mismatch(root: Path, tmp_path: Path) -> None:
    r = _fake_root(root, tmp_path, SR, map_from=EP0)
    s = InteractionSource(r)
    with pytest.raises(SourceError, match=r"does not match the frame of .*vehicle_tracks_004\.csv"):
        s.load_scene(s.scene_keys("val")[0])


def test_bad_input(root: Path, tmp_path: Path) -> None:
    r = _fake_root(root, tmp_path)
    d = r / "recorded_trackfiles" / SR
    v = pd.read_csv(d / "vehicle_tracks_004.csv")
    v.drop(columns=["psi_rad"]).to_csv(d / "vehicle_tracks_004.csv", index=False)
    with pytest.raises(SourceError, match=r"vehicle_tracks_004\.csv: missing columns \['psi_rad'\]"):
        InteractionSource(r).splits()
    pd.concat([v, v.iloc[[3]]]).to_csv(d / "vehicle_tracks_004.csv", index=False)
    with pytest.raises(SourceError, match="duplicated"):
        InteractionSource(r).splits()
    nan = v.copy()
    nan.loc[7, "x"] = np.nan
    nan.to_csv(d / "vehicle_tracks_004.csv", index=False)
    with pytest.raises(SourceError, match="field 'x' is NaN"):
        InteractionSource(r).splits()
    v.iloc[:0].to_csv(d / "vehicle_tracks_004.csv", index=False)  # empty recording: header only
    (d / "pedestrian_tracks_004.csv").write_text("track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy\n")
    s = InteractionSource(r)
    assert s.splits() == [] and s.drop_report() == {"recording:empty": 1}
    v.to_csv(d / "vehicle_tracks_004.csv", index=False)
    (r / "maps" / f"{SR}.osm").unlink()
    s = InteractionSource(r)
    with pytest.raises(SourceError, match="map file not found"):
        s.load_scene(s.scene_keys("val")[0])
    with pytest.raises(SourceError, match="option 'dt'"):
        InteractionSource(r, dt=0.33)


def test_pedestrian_bicycle_type(root: Path) -> None:
    s = InteractionSource(root, dt=0.1, window_s=34.5, test_locations=[], val_locations=[SR],
                          pedestrian_bicycle_type="speed", cyclist_speed_m_s=3.0)
    sc = s.load_scene(s.scene_keys("val")[0])
    p = pd.read_csv(root / "recorded_trackfiles" / SR / "pedestrian_tracks_004.csv")
    p90 = p.assign(s=np.hypot(p.vx, p.vy)).groupby("track_id").s.quantile(0.9)
    expect = {tid for tid, q in p90.items() if q > 3.0}
    got = {str(a) for a in sc.agent_ids[sc.types == AgentType.CYCLIST]}
    assert got == expect
    assert len(got) + len(sc.agents_of_type(AgentType.PEDESTRIAN)) == 14
