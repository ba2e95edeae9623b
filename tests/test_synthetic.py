"""The synthetic world: maps, simulation physics and behaviour, determinism, config errors, datasets."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
import shapely

from simmf.maps import BARRIER_KINDS_DEFAULT, DividerKind, VectorMap
from simmf.maps.geometry import segments_intersect
from simmf.scene.types import AgentType
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.synthetic import (
    Simulation,
    SyntheticConfig,
    build_map,
    generate_dataset,
    generate_scene,
    generate_scenes,
    populate_scene,
)
from simmf.sources.synthetic.network import CROSS, MERGE, lane_network
from simmf.sources.synthetic.pedestrians import CROSS as PED_CROSS
from simmf.sources.synthetic.pedestrians import E_CROSS, ped_network
from simmf.sources.synthetic.traffic import Occupancy, make_vehicles
from simmf.sources.synthetic.world import scene_layout

LAYOUTS = ("arterial", "intersection", "merge", "town")
V_MAX_VEHICLE = 16.7 * 1.1 + 0.5  # fastest speed limit x fastest driver factor (m/s)
V_MAX_PED = 2.5


def small_town() -> VectorMap:
    return build_map("town", nx=2, ny=2)


@pytest.fixture(scope="module")
def scenes() -> dict[str, list[Any]]:
    """Two scenes per layout (town: the 2x2 default of SyntheticConfig)."""
    return {lay: [generate_scene(s, SyntheticConfig(layout=lay)) for s in (0, 1)] for lay in LAYOUTS}


def all_scenes(scenes: dict[str, list[Any]]) -> list[Any]:
    return [s for lst in scenes.values() for s in lst]


# ------------------------------------------------------------------------------------ reference kernels
def box_corners(x: np.ndarray, y: np.ndarray, h: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Corners ``[M, 4, 2]`` of oriented boxes."""
    c, s = np.cos(h), np.sin(h)
    dx = np.array([0.5, 0.5, -0.5, -0.5])
    dy = np.array([0.5, -0.5, -0.5, 0.5])
    px = x[:, None] + c[:, None] * dx * length[:, None] - s[:, None] * dy * width[:, None]
    py = y[:, None] + s[:, None] * dx * length[:, None] + c[:, None] * dy * width[:, None]
    return np.stack([px, py], axis=-1)


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between convex quadrilaterals ``[M, 4, 2]``."""
    out = np.ones(a.shape[0], dtype=bool)
    for poly in (a, b):
        for k in range(2):
            e = poly[:, k + 1] - poly[:, k]
            axis = np.stack([-e[:, 1], e[:, 0]], axis=-1)
            pa = (a * axis[:, None]).sum(-1)
            pb = (b * axis[:, None]).sum(-1)
            out &= ~((pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1)))
    return out


def test_box_overlap_matches_shapely() -> None:
    rng = np.random.default_rng(0)
    n = 400
    a = box_corners(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-np.pi, np.pi, n),
                    rng.uniform(1, 5, n), rng.uniform(0.5, 2, n))
    b = box_corners(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-np.pi, np.pi, n),
                    rng.uniform(1, 5, n), rng.uniform(0.5, 2, n))
    ref = np.array([shapely.Polygon(p).intersects(shapely.Polygon(q)) for p, q in zip(a, b, strict=True)])
    assert ref.any() and not ref.all()
    np.testing.assert_array_equal(boxes_overlap(a, b), ref)


def vehicle_overlap_rate(sc: Any) -> float:
    """Fraction of (vehicle, frame) entries whose box overlaps another vehicle's box."""
    veh = np.flatnonzero(sc.types != int(AgentType.PEDESTRIAN))
    st, valid = sc.states.astype(np.float64), sc.valid
    bad = tot = 0
    for t in range(sc.num_timesteps):
        vv = veh[valid[veh, t]]
        tot += vv.size
        if vv.size < 2:
            continue
        corners = box_corners(st[vv, t, 0], st[vv, t, 1], st[vv, t, 2], sc.sizes[vv, 0].astype(float),
                              sc.sizes[vv, 1].astype(float))
        d = np.linalg.norm(st[vv, t, None, :2] - st[None, vv, t, :2], axis=-1)
        i, j = np.nonzero(np.triu(d < 7.0, 1))
        ov = boxes_overlap(corners[i], corners[j])
        hit = np.zeros(vv.size, dtype=bool)
        hit[i[ov]] = True
        hit[j[ov]] = True
        bad += int(hit.sum())
    return bad / max(tot, 1)


# ------------------------------------------------------------------------------------ config
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"layout": "highway"}, "layout"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"sim_dt": 0.3}, "sim_dt"),  # does not divide 0.5
        ({"sim_dt": 1.0}, "sim_dt"),  # larger than dt
        ({"duration_s": 0.5}, "duration_s"),
        ({"duration_s": 10.25}, "duration_s"),
        ({"warmup_s": -1.0}, "warmup_s"),
        ({"vehicle_density": -3.0}, "vehicle_density"),
        ({"pedestrian_density": 1e4}, "pedestrian_density"),
        ({"density_jitter": 1.0}, "density_jitter"),
        ({"cyclist_fraction": 1.5}, "cyclist_fraction"),
        ({"spawn": "yes"}, "spawn"),
        ({"town_size": (0, 2)}, "town_size"),
        ({"town_size": (2,)}, "town_size"),
        ({"roi_radius_m": -5.0}, "roi_radius_m"),
    ],
)
def test_config_validation_names_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=f"SyntheticConfig.{field} "):
        SyntheticConfig(**kwargs)


def test_config_derived_values() -> None:
    cfg = SyntheticConfig(dt=0.5, duration_s=8.0, sim_dt=0.1)
    assert cfg.num_timesteps == 16 and cfg.substeps == 5
    assert json.loads(json.dumps(cfg.as_dict()))["town_size"] == [2, 2]


def test_api_argument_errors() -> None:
    sim = Simulation(build_map("arterial"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="within each lane's length"):
        sim.add_vehicles(np.array([0]), np.array([500.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="lane indices"):
        sim.add_vehicles(np.array([10_000]), np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="unknown synthetic layout"):
        build_map("roundabout")
    with pytest.raises(ValueError, match="no size option"):
        build_map("arterial", nx=3)
    with pytest.raises(ValueError, match="nx"):
        build_map("town", nx=0)
    with pytest.raises(ValueError, match="seed"):
        generate_scene(-1)
    with pytest.raises(ValueError, match="splits"):
        generate_dataset("/nonexistent-never-written", 3, splits=(0.5, 0.1, 0.1), progress=False)
    with pytest.raises(ValueError, match="n_agents"):
        populate_scene(small_town(), 0, 0)
    with pytest.raises(ValueError, match="pedestrian_fraction"):
        populate_scene(small_town(), 10, 0, pedestrian_fraction=1.5)


# ------------------------------------------------------------------------------------ maps
@pytest.mark.parametrize("layout", LAYOUTS)
def test_map_lane_graph_is_valid(layout: str) -> None:
    vm = build_map(layout) if layout != "town" else small_town()
    assert build_map(layout) is build_map(layout), "maps are cached and shared"
    assert vm.map_id.startswith(f"synthetic-{layout}") and vm.map_id.endswith("-v1")
    x0, y0, x1, y1 = vm.bounds()
    ids = {ln.lane_id for ln in vm.lanes}
    for ln in vm.lanes:
        assert ln.length > 1.0
        assert set(ln.successors) <= ids and set(ln.predecessors) <= ids
        for s in ln.successors:  # successors start where the lane ends
            assert np.linalg.norm(vm.lanes[vm.lane_index[s]].centerline[0] - ln.centerline[-1]) < 0.05
        for side in ("left_neighbors", "right_neighbors"):
            for nb in getattr(ln, side):  # neighbours run in the same direction, one lane width apart
                other = vm.lanes[vm.lane_index[nb]]
                assert abs(np.cos(ln.headings[0] - other.headings[0])) > 0.99
        if not ln.successors:  # dead ends only at the map boundary (exits)
            p = ln.centerline[-1]
            assert min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]) < 5.0, ln.lane_id
        if not ln.predecessors:
            p = ln.centerline[0]
            assert min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]) < 5.0, ln.lane_id
    kinds = {d.kind for d in vm.dividers}
    assert {DividerKind.DASHED, DividerKind.CURB} <= kinds
    assert vm.walkways and vm.crosswalks and vm.drivable_areas
    if layout in ("intersection", "town"):
        assert {DividerKind.VIRTUAL, DividerKind.DOUBLE_SOLID, DividerKind.ROAD_DIVIDER} <= kinds
    if layout in ("arterial", "merge"):
        assert DividerKind.ROAD_DIVIDER in kinds


def test_intersection_has_turn_connectors_and_right_of_way() -> None:
    vm = build_map("intersection")
    conn = [ln for ln in vm.lanes if ln.is_intersection]
    turns = np.array([np.angle(np.exp(1j * (np.unwrap(ln.headings)[-1] - ln.headings[0]))) for ln in conn])
    assert (np.abs(turns) < 0.2).sum() == 6  # straight: 2+2 major lanes, 1+1 minor
    assert (turns > 1.2).sum() == 4 and (turns < -1.2).sum() == 4  # one left and one right per approach
    for ln in conn:
        assert len(ln.predecessors) == 1 and len(ln.successors) == 1
    net = lane_network(vm)
    ids = [ln.lane_id for ln in vm.lanes]
    # the minor road is stop-controlled, the major is not
    stop = {ids[i] for i in np.flatnonzero(net.stop_controlled)}
    assert stop and all(x.split(":")[0] in ("N", "S") for x in stop)
    # a major-road left turn yields to the opposing straight movement
    li = vm.lane_index
    c = np.flatnonzero((net.cf_a == li["X:W0>N0"]) & (net.cf_b == li["X:E0>W0"]))
    assert c.size == 1 and net.cf_kind[c[0]] == CROSS and net.cf_a_yields[c[0]]
    c = np.flatnonzero((net.cf_a == li["X:E0>W0"]) & (net.cf_b == li["X:W0>N0"]))
    assert not net.cf_a_yields[c[0]]


def _crossed_kinds(vm: VectorMap, p: np.ndarray, q: np.ndarray) -> list[set[DividerKind]]:
    """Per query segment p -> q, the kinds of dividers it crosses (the paper's orientation test)."""
    qi, si = vm.index.divider_candidates(p, q)
    a, b, kinds, _ = vm.index.divider_segments
    hit = segments_intersect(p[qi], q[qi], a[si], b[si])
    out: list[set[DividerKind]] = [set() for _ in range(len(p))]
    for i, k in zip(qi[hit].tolist(), kinds[si[hit]].tolist(), strict=True):
        out[i].add(DividerKind(k))
    return out


def test_arterial_median_separates_opposite_directions() -> None:
    vm = build_map("arterial")
    xs = np.linspace(5, 395, 60)
    cw_x = [vm.crosswalks[i].polygon[:, 0] for i in range(len(vm.crosswalks))]
    xs = np.array([x for x in xs if all(not (c.min() - 0.5 <= x <= c.max() + 0.5) for c in cw_x)])
    east0 = np.stack([xs, np.full_like(xs, -2.25)], 1)  # eastbound lane next to the median
    east1 = np.stack([xs, np.full_like(xs, -5.75)], 1)
    west0 = np.stack([xs, np.full_like(xs, 2.25)], 1)
    # the lane positions are what lane_of assigns, with the right direction
    lane_e, d_e, _ = vm.index.lane_of(east0, np.zeros(len(xs)))
    lane_w, d_w, _ = vm.index.lane_of(west0, np.full(len(xs), np.pi))
    assert (lane_e >= 0).all() and (lane_w >= 0).all() and d_e.max() < 0.1 and d_w.max() < 0.1
    across = _crossed_kinds(vm, east0, west0)
    assert all(DividerKind.ROAD_DIVIDER in k for k in across)
    same = _crossed_kinds(vm, east0, east1)
    assert all(k == {DividerKind.DASHED} for k in same)
    assert not any(k & BARRIER_KINDS_DEFAULT for k in same)
    outside = _crossed_kinds(vm, east1, east1 + np.array([0.0, -8.0]))
    assert all(DividerKind.CURB in k for k in outside)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_crosswalks_cross_lanes_and_join_sidewalks(layout: str) -> None:
    vm = build_map(layout) if layout != "town" else small_town()
    cl = vm.index.crosswalk_lanes()
    per_cw = np.asarray(cl.sum(axis=1)).ravel()
    assert (per_cw >= 2).all() or layout == "merge"  # the ramp crosswalk spans a one-lane ramp
    assert (per_cw >= 1).all()
    # the walking graph crosses every crosswalk once, across its lanes, from sidewalk to sidewalk
    pn = ped_network(vm)
    net = lane_network(vm)
    cross = np.flatnonzero(pn.e_kind == E_CROSS)
    assert sorted(pn.e_cw[cross].tolist()) == sorted(2 * list(range(len(vm.crosswalks))))
    for e in cross:
        for node in (pn.e_from[e], pn.e_to[e]):
            assert vm.index.walkway_at(pn.node_xy[node])[0] >= 0
        x = np.flatnonzero(net.cx_cw == pn.e_cw[e])
        _, tan = net.position(net.cx_lane[x], 0.5 * (net.cx_s_in[x] + net.cx_s_out[x]))
        assert np.abs(tan @ pn.e_dir[e]).max() < 0.2
    if layout == "arterial":  # mid-block crosswalks span all six lanes
        assert (per_cw == 6).all()


def test_town_is_benchmark_sized() -> None:
    vm = build_map("town")
    n_seg = sum(len(d.polyline) - 1 for d in vm.dividers)
    assert vm.map_id == "synthetic-town-6x6-v1"
    assert len(vm.lanes) > 1000 and n_seg > 5000 and len(vm.crosswalks) >= 4 * 49
    assert build_map("town", seed=1).map_id == "synthetic-town-6x6-s1-v1"


def test_lane_position_matches_shapely_reference() -> None:
    vm = build_map("intersection")
    net = lane_network(vm)
    rng = np.random.default_rng(1)
    lane = rng.integers(0, len(vm.lanes), 300)
    s = rng.random(300) * net.length[lane]
    xy, tan = net.position(lane, s)
    ref = np.array([shapely.get_coordinates(shapely.LineString(vm.lanes[k].centerline).interpolate(v))[0]
                    for k, v in zip(lane.tolist(), s.tolist(), strict=True)])
    assert np.abs(xy - ref).max() < 0.05
    np.testing.assert_allclose(np.linalg.norm(tan, axis=1), 1.0, atol=1e-9)


def test_projection_onto_misaligned_neighbour_lanes() -> None:
    from simmf.maps import Lane

    lanes = (
        Lane("long", np.array([[0.0, 0.0], [120.0, 0.0]]), left_neighbors=("short",)),
        Lane("short", np.array([[50.0, 3.5], [110.0, 3.5]]), right_neighbors=("long",)),
    )
    net = lane_network(VectorMap("misaligned", lanes=lanes))
    xy = np.array([[80.0, 0.0], [55.0, 0.2]])
    s, off = net.project(np.array([1, 1]), xy, np.array([40.0, 27.5]))  # proportional guesses are off
    np.testing.assert_allclose(s, [30.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(off, [-3.5, -3.3], atol=1e-9)


def test_leader_search_matches_brute_force() -> None:
    vm = build_map("arterial")
    net = lane_network(vm)
    rng = np.random.default_rng(2)
    n = 300
    lane = rng.integers(0, 6, n)
    veh = make_vehicles(net, rng, np.arange(n), lane, rng.random(n) * net.length[lane], np.zeros(n), np.zeros(n, bool))
    occ = Occupancy.build(net, veh)
    q_lane = rng.integers(0, 6, 200)
    q_s = rng.random(200) * 60.0
    me = rng.integers(0, n, 200)
    got = occ.ahead(q_lane, q_s, me)
    for r in range(200):
        cand = [(veh.s[k], k) for k in range(n) if veh.lane[k] == q_lane[r] and veh.s[k] > q_s[r] and k != me[r]]
        if not cand:
            assert got[r] == -1
        else:
            assert got[r] >= 0 and occ.owner[got[r]] == min(cand)[1]
    got_b = occ.behind(q_lane, q_s, me)
    for r in range(200):
        cand = [(veh.s[k], k) for k in range(n) if veh.lane[k] == q_lane[r] and veh.s[k] < q_s[r] and k != me[r]]
        if not cand:
            assert got_b[r] == -1
        else:
            assert got_b[r] >= 0 and veh.s[occ.owner[got_b[r]]] == max(cand)[0]


# ------------------------------------------------------------------------------------ scenes
def test_determinism() -> None:
    cfg = SyntheticConfig(layout="mixed", duration_s=5.0)
    a, b = generate_scene(7, cfg), generate_scene(7, cfg)
    assert a.scene_id == b.scene_id and "000007" in a.scene_id
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.agent_ids, b.agent_ids)
    np.testing.assert_array_equal(a.sizes, b.sizes)
    c = generate_scene(8, SyntheticConfig(layout=a.metadata["layout"], duration_s=5.0))
    assert c.states.shape != a.states.shape or not np.array_equal(c.states, a.states, equal_nan=True)


def test_scene_structure(scenes: dict[str, list[Any]]) -> None:
    for lay, lst in scenes.items():
        for sc in lst:
            assert sc.source == "synthetic" and sc.dt == 0.5 and sc.num_timesteps == 20
            assert sc.scene_id == f"synthetic-{lay}-{sc.metadata['seed']:06d}"
            assert sc.map is not None and sc.map_id == sc.map.map_id
            assert sc.map is lst[0].map  # one map object per layout
            ego = sc.ego_index
            assert ego is not None and sc.types[ego] == int(AgentType.VEHICLE) and sc.valid[ego].all()
            veh = sc.types == int(AgentType.VEHICLE)
            ped = sc.types == int(AgentType.PEDESTRIAN)
            assert veh.sum() >= 5 and ped.sum() >= 3
            assert (sc.sizes[veh, 0] >= 4.0).all() and (sc.sizes[veh, 0] <= 5.0).all()
            assert (sc.sizes[veh, 1] >= 1.8).all() and (sc.sizes[veh, 1] <= 2.0).all()
            assert (sc.sizes[ped] >= 0.5).all() and (sc.sizes[ped] <= 0.7).all()
            assert np.isnan(sc.states[~sc.valid]).all()
    # agents enter and leave: some tracks start late or end early
    partial = sum(int((~sc.valid.all(1)).sum()) for sc in all_scenes(scenes))
    assert partial > 10


def test_no_teleporting_and_speed_limits(scenes: dict[str, list[Any]]) -> None:
    for sc in all_scenes(scenes):
        st = sc.states.astype(np.float64)
        both = sc.valid[:, 1:] & sc.valid[:, :-1]
        disp = np.linalg.norm(np.diff(st[..., :2], axis=1), axis=-1)
        vmax = np.where(sc.types == int(AgentType.PEDESTRIAN), V_MAX_PED, V_MAX_VEHICLE)
        assert (disp[both] <= np.repeat(vmax[:, None], disp.shape[1], 1)[both] * sc.dt + 1e-3).all()
        sp = np.hypot(st[..., 3], st[..., 4])
        assert (sp[sc.valid] <= np.repeat(vmax[:, None], sc.num_timesteps, 1)[sc.valid] + 1e-3).all()
        # velocities are consistent with the displacements (trapezoidal integration)
        mean_v = 0.5 * (st[:, 1:, 3:5] + st[:, :-1, 3:5])
        err = np.linalg.norm(np.diff(st[..., :2], axis=1) / sc.dt - mean_v, axis=-1)[both]
        assert np.percentile(err, 95) < 0.3 and err.max() < 2.5


def test_heading_consistent_with_velocity(scenes: dict[str, list[Any]]) -> None:
    for sc in all_scenes(scenes):
        st = sc.states.astype(np.float64)
        moving = sc.valid & (np.hypot(st[..., 3], st[..., 4]) > 1.0) & (sc.types != int(AgentType.PEDESTRIAN))[:, None]
        d = np.angle(np.exp(1j * (st[..., 2] - np.arctan2(st[..., 4], st[..., 3]))))[moving]
        assert np.abs(d).max() < 1e-3


def test_vehicles_stay_on_lanes(scenes: dict[str, list[Any]]) -> None:
    for sc in all_scenes(scenes):
        veh = sc.types != int(AgentType.PEDESTRIAN)
        pts = sc.states[veh][sc.valid[veh]].astype(np.float64)
        _, dist, _ = sc.map.index.lane_of(pts[:, :2], pts[:, 2], max_dist_m=4.0)
        assert (dist <= 1.5).mean() > 0.97, sc.scene_id  # lane changes pass 1.75 m from both centrelines
        assert (dist <= 2.0).all(), sc.scene_id
        assert sc.map.index.on_drivable(pts[:, :2]).mean() > 0.99


def test_pedestrians_on_walkways_or_crosswalks(scenes: dict[str, list[Any]]) -> None:
    for sc in all_scenes(scenes):
        ped = sc.types == int(AgentType.PEDESTRIAN)
        pts = sc.states[ped][sc.valid[ped]][:, :2].astype(np.float64)
        on = (sc.map.index.walkway_at(pts) >= 0) | (sc.map.index.crosswalk_at(pts) >= 0)
        assert on.mean() > 0.95, sc.scene_id


def test_few_vehicle_collisions(scenes: dict[str, list[Any]]) -> None:
    rates = [vehicle_overlap_rate(sc) for sc in all_scenes(scenes)]
    assert max(rates) < 0.01 and float(np.mean(rates)) < 0.003, rates


def test_pedestrians_keep_apart(scenes: dict[str, list[Any]]) -> None:
    close = total = 0
    for sc in all_scenes(scenes):
        ped = np.flatnonzero(sc.types == int(AgentType.PEDESTRIAN))
        for t in range(sc.num_timesteps):
            p = sc.states[ped[sc.valid[ped, t]], t, :2].astype(np.float64)
            if len(p) < 2:
                continue
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)
            np.fill_diagonal(d, np.inf)
            close += int((d.min(1) < 0.3).sum())
            total += len(p)
    assert close / total < 0.01


def test_lane_changes_and_turns_happen(scenes: dict[str, list[Any]]) -> None:
    changes = 0
    for sc in scenes["arterial"] + scenes["merge"]:
        vm = sc.map
        for a in np.flatnonzero(sc.types == int(AgentType.VEHICLE)):
            m = sc.valid[a]
            lane, _, _ = vm.index.lane_of(sc.states[a, m, :2], sc.states[a, m, 2])
            for x, y in zip(lane[:-1].tolist(), lane[1:].tolist(), strict=True):
                if x >= 0 and y >= 0 and vm.lanes[y].lane_id in (*vm.lanes[x].left_neighbors,
                                                                  *vm.lanes[x].right_neighbors):
                    changes += 1
    assert changes >= 3
    turns = 0
    for sc in scenes["intersection"] + scenes["town"]:
        for a in np.flatnonzero(sc.types == int(AgentType.VEHICLE)):
            h = np.unwrap(sc.states[a, sc.valid[a], 2].astype(np.float64))
            turns += int(h.size > 1 and abs(h[-1] - h[0]) > 1.0)
    assert turns >= 3


# ------------------------------------------------------------------------------------ behaviours
def _lane_at(vm: VectorMap, prefix: str, x: float) -> int:
    return next(i for i, ln in enumerate(vm.lanes)
                if ln.lane_id.startswith(prefix) and ln.centerline[0, 0] <= x < ln.centerline[-1, 0])


def _crossing_run(with_pedestrian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vm = build_map("arterial")
    sim = Simulation(vm, np.random.default_rng(0), 0.1)
    lane = _lane_at(vm, "art:f1:", 90.0)
    sim.add_vehicles(np.array([lane]), np.array([90.0 - vm.lanes[lane].centerline[0, 0]]), np.array([12.0]))
    if with_pedestrian:  # a pedestrian just stepped onto the first crosswalk from the south kerb
        pn = sim.pnet
        e = np.flatnonzero((pn.e_kind == E_CROSS) & (pn.e_cw == 0))
        e = e[np.argmax(pn.e_dir[e, 1])]
        sim.add_pedestrians(np.array([e]), np.array([0.5]))
        sim.peds.state[:] = PED_CROSS
    xs, vs, py = [], [], []
    for _ in range(100):
        sim.step()
        st = sim.snapshot()[1]
        xs.append(st[0, 0])
        vs.append(float(np.hypot(st[0, 3], st[0, 4])))
        py.append(st[1, 1] if len(st) > 1 else np.nan)
    return np.array(xs), np.array(vs), np.array(py)


def test_vehicle_yields_to_crossing_pedestrian() -> None:
    cw = build_map("arterial").crosswalks[0].polygon
    x, v, py = _crossing_run(True)
    _, v0, _ = _crossing_run(False)
    assert v0.min() > 11.0  # free road: no braking
    assert v.min() < 3.0  # braked hard for the pedestrian ...
    front = x + 2.5
    in_lane = np.abs(py - (-5.75)) < 2.5  # ... and stayed off the crosswalk while the pedestrian was in its lane
    assert in_lane.any()
    assert (front[in_lane] < cw[:, 0].min()).all()
    assert x[-1] > cw[:, 0].max()  # then went on


def test_idm_keeps_gaps_positive() -> None:
    vm = build_map("arterial")
    sim = Simulation(vm, np.random.default_rng(3), 0.1)
    first, second = _lane_at(vm, "art:f0:", 10.0), _lane_at(vm, "art:f0:", 60.0)
    # a slow leader (0.5 m/s) and a fast follower (15 m/s) 60 m behind it
    sim.add_vehicles(np.array([second, first]), np.array([20.0, 10.0]), np.array([0.5, 15.0]))
    sim.veh.vmax[0] = 0.0
    sim.veh.lc_cool[:] = 1e9  # no overtaking: pure car following
    gaps = []
    for _ in range(150):
        sim.step()
        st = sim.snapshot()[1]
        gaps.append(np.linalg.norm(st[0, :2] - st[1, :2]) - 0.5 * sim.veh.length.sum())
    gaps = np.array(gaps)
    assert gaps[0] > 50.0 and gaps.min() > 1.0
    assert abs(sim.veh.v[1] - sim.veh.v[0]) < 0.5  # the follower settled behind the leader


def test_minor_road_stops_and_yields_to_major_road() -> None:
    vm = build_map("intersection")
    net = lane_network(vm)
    li = vm.lane_index
    sim = Simulation(vm, np.random.default_rng(4), 0.1)
    minor, major = li["S:b0:2"], li["W:b1:2"]
    sim.add_vehicles(np.array([minor, major]), np.array([20.0, 5.0]), np.array([10.0, 13.0]))
    sim.veh.route[0] = [minor, li["X:S0>N0"], li["N:f0:0"], li["N:f0:1"]]
    sim.veh.route[1] = [major, li["X:W1>E1"], li["E:f1:0"], li["E:f1:1"]]
    lanes, speeds, x_major = [], [], []
    for _ in range(150):
        sim.step()
        uid = sim.veh.uid.tolist()
        k0, k1 = uid.index(0), uid.index(1) if 1 in uid else -1
        lanes.append(int(sim.veh.lane[k0]))
        speeds.append(float(sim.veh.v[k0]))
        x_major.append(float(sim.snapshot()[1][k1, 0]) if k1 >= 0 else 1e9)
    lanes_a, speeds_a, xm = np.array(lanes), np.array(speeds), np.array(x_major)
    on_approach = lanes_a == minor
    assert speeds_a[on_approach].min() < 0.3  # full stop at the stop line
    entered = int(np.argmax(lanes_a == li["X:S0>N0"]))
    assert lanes_a[entered] == li["X:S0>N0"], "the minor vehicle crossed eventually"
    assert xm[entered] > 0.0  # ... only after the major-road vehicle had passed the crossing
    assert net.stop_controlled[minor] and not net.stop_controlled[major]


def test_merge_interleaves() -> None:
    vm = build_map("merge")
    net = lane_network(vm)
    assert (net.cf_kind == MERGE).any() and net.merge_side.max() == 1
    sim = Simulation(vm, np.random.default_rng(5), 0.1, inflow=0.2)
    ids = [ln.lane_id for ln in vm.lanes]
    ramp = {i for i, x in enumerate(ids) if x.startswith("ramp")}
    sim.fill(40, 0)
    origin: dict[int, str] = {}
    order: list[str] = []
    seen: set[int] = set()
    for _ in range(700):
        sim.step()
        v = sim.veh
        for u, ln in zip(v.uid.tolist(), v.lane.tolist(), strict=True):
            origin.setdefault(u, "R" if ln in ramp else "M")
        xy = net.position(v.lane, v.s)[0]
        past = (xy[:, 0] > 105.0) & (xy[:, 1] < -3.5) & (xy[:, 1] > -8.0)
        for u in v.uid[past].tolist():
            if u not in seen:
                seen.add(u)
                order.append(origin[u])
    seq = "".join(order)
    assert seq.count("R") >= 3  # ramp vehicles made it onto the main road ...
    assert "MRM" in seq  # ... between main-road vehicles


# ------------------------------------------------------------------------------------ API
def test_generate_scenes_and_layout_mix() -> None:
    cfg = SyntheticConfig(layout="arterial", duration_s=2.0, warmup_s=1.0)
    out = generate_scenes(3, seed=10, config=cfg)
    assert [s.scene_id for s in out] == [f"synthetic-arterial-{k:06d}" for k in (10, 11, 12)]
    mixed = {scene_layout(s, SyntheticConfig()) for s in range(200)}
    assert mixed == set(LAYOUTS)


def test_roi_keeps_agents_near_ego() -> None:
    sc = generate_scene(2, SyntheticConfig(layout="arterial", roi_radius_m=30.0, duration_s=4.0))
    ego = sc.ego_index
    assert ego == 0
    both = sc.valid & sc.valid[ego]
    d = np.where(both, np.linalg.norm(sc.states[:, :, :2] - sc.states[ego, :, :2], axis=-1), np.inf)
    assert (d.min(1) <= 30.0).all()


def test_generate_dataset_round_trip(tmp_path: Any) -> None:
    cfg = SyntheticConfig(layout="mixed", duration_s=3.0, warmup_s=2.0)
    ds = generate_dataset(tmp_path / "syn", 10, seed=100, config=cfg, progress=False)
    assert isinstance(ds, DatasetDir) and ds.source == "synthetic"
    assert {s: len(ds.scene_ids(s)) for s in ds.splits} == {"train": 8, "val": 1, "test": 1}
    scenes = [ds.load(s, i) for s in ds.splits for i in range(len(ds.scene_ids(s)))]
    assert sorted(ds.manifest["maps"]) == sorted({s.map_id for s in scenes})  # one file per map
    assert len(list((tmp_path / "syn" / "maps").iterdir())) == len(ds.manifest["maps"])
    ref = generate_scene(100, cfg)
    got = ds.load("train", 0)
    assert got.scene_id == ref.scene_id
    np.testing.assert_array_equal(got.states, ref.states)
    np.testing.assert_array_equal(got.valid, ref.valid)
    assert got.map is not None and len(got.map.lanes) == len(ref.map.lanes)
    assert got.metadata["layout"] == ref.metadata["layout"]
    # resuming writes nothing new
    ds2 = generate_dataset(tmp_path / "syn", 10, seed=100, config=cfg, progress=False)
    assert ds2.manifest["summary"]["generated_now"] == 0
    assert ds2.scene_ids("train") == ds.scene_ids("train")


def test_generate_dataset_with_workers_is_identical(tmp_path: Any) -> None:
    cfg = SyntheticConfig(layout="intersection", duration_s=2.0, warmup_s=1.0)
    one = generate_dataset(tmp_path / "one", 4, seed=5, config=cfg, progress=False, workers=1)
    two = generate_dataset(tmp_path / "two", 4, seed=5, config=cfg, progress=False, workers=2)
    assert one.scene_ids("train") == two.scene_ids("train")
    for i in range(len(one.scene_ids("train"))):
        np.testing.assert_array_equal(one.load("train", i).states, two.load("train", i).states)
    with pytest.raises(ValueError, match="workers"):
        generate_dataset(tmp_path / "bad", 2, workers=0, progress=False)


def test_populate_scene_places_exactly_n_agents() -> None:
    vm = small_town()
    sc = populate_scene(vm, 300, seed=3, pedestrian_fraction=0.2, num_timesteps=10, dt=0.5)
    assert sc.num_agents == 300 and sc.num_timesteps == 10 and sc.dt == 0.5
    assert int((sc.types == int(AgentType.PEDESTRIAN)).sum()) == 60
    assert sc.valid[:, 0].all() and sc.map is vm
    assert sc.ego_index is not None
    assert vehicle_overlap_rate(sc) < 0.01
    again = populate_scene(vm, 300, seed=3, pedestrian_fraction=0.2, num_timesteps=10, dt=0.5)
    np.testing.assert_array_equal(sc.states, again.states)
    with pytest.raises(ValueError, match="holds at most"):
        populate_scene(vm, 100_000, seed=0)


def test_populate_scene_on_a_map_without_walkways() -> None:
    vm = build_map("arterial")
    bare = VectorMap(map_id="bare-road", lanes=vm.lanes, dividers=vm.dividers)
    sc = populate_scene(bare, 40, seed=0, pedestrian_fraction=0.5, num_timesteps=6)
    assert sc.num_agents == 40 and int((sc.types == int(AgentType.PEDESTRIAN)).sum()) == 20
    assert np.isfinite(sc.states[sc.valid]).all()
