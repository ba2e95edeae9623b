"""The vectorised clique former equals the per-pair Python reference on hundreds of seeded random
scenes (random maps with lanes, lane graphs, dividers of every kind and crosswalks; no map; every
preset and several config variants)."""

from __future__ import annotations

import numpy as np
import pytest

from simmf.cliques import PRESETS, CliqueConfig, CliqueResult, form_cliques_from_states
from simmf.cliques.reference import reference_form_cliques_from_states
from simmf.maps import DividerKind
from test_cliques_builders import random_map, random_snapshot

VARIANTS = [
    {},
    {"include_current_step": True},
    {"edge_threshold": 1.5},
    {"lane_include_neighbors": False, "crosswalk_margin_m": 0.0},
    {"barrier_kinds": frozenset(DividerKind), "horizon_steps": 4},
    {"direction_horizon_s": 2.0, "receding_speed_mps": 0.0, "lane_weight": 0.5},
    {"alpha_cap": 2.0, "lane_min_reach_m": 40.0, "chunk_agents": 3},
    {"max_neighbours": None},
    {"max_neighbours": 1, "chunk_agents": 5},
]


def assert_same(fast: CliqueResult, ref: CliqueResult, where: str) -> None:
    assert fast.edges.tolist() == ref.edges.tolist(), where
    np.testing.assert_allclose(fast.weights, ref.weights, rtol=1e-9, err_msg=where)
    np.testing.assert_allclose(fast.edge_distance, ref.edge_distance, rtol=1e-9, atol=1e-9, err_msg=where)
    assert fast.pruned_pairs.tolist() == ref.pruned_pairs.tolist(), where
    assert fast.pruned_reasons.tolist() == ref.pruned_reasons.tolist(), where
    np.testing.assert_allclose(fast.pruned_distance, ref.pruned_distance, rtol=1e-9, atol=1e-9, err_msg=where)
    assert fast.agent_lane.tolist() == ref.agent_lane.tolist(), where
    assert fast.skipped == ref.skipped, where
    if np.array_equal(fast.weights, ref.weights):  # same graph bit for bit -> same partition
        assert fast.clique_ids.tolist() == ref.clique_ids.tolist(), where


def test_fast_equals_reference_on_random_scenes() -> None:
    # edges, pruned by direction / barrier / no lane overlap, lane-only edges, lane-only pedestrian edges
    stats = np.zeros(6, dtype=np.int64)
    for seed in range(400):
        block, k = divmod(seed, 50)
        rng = np.random.default_rng(seed)
        vmap = random_map(rng) if rng.random() < 0.85 else None
        snap = random_snapshot(rng, vmap)
        preset = PRESETS[k % len(PRESETS)]
        cfg = CliqueConfig.preset(preset, **VARIANTS[(k // len(PRESETS) + block) % len(VARIANTS)])
        fast = form_cliques_from_states(*snap.args(), config=cfg, valid=snap.valid)
        ref = reference_form_cliques_from_states(*snap.args(), config=cfg, valid=snap.valid)
        assert_same(fast, ref, f"seed {seed} preset {preset} config {cfg}")
        stats[0] += fast.edges.shape[0]
        for b, bit in enumerate((1, 2, 4)):
            stats[1 + b] += int(((fast.pruned_reasons & bit) > 0).sum())
        if fast.edges.shape[0]:
            d0 = cfg.d0[fast.types[fast.edges[:, 0]], fast.types[fast.edges[:, 1]]]
            lane_only = fast.edge_distance >= d0
            stats[4] += int(lane_only.sum())
            ped = (fast.types[fast.edges[:, 0]] == 1) | (fast.types[fast.edges[:, 1]] == 1)
            stats[5] += int((lane_only & ped).sum())
    # the random scenes exercise every criterion
    print("coverage", stats.tolist())
    assert (stats > 0).all(), stats


def test_reference_on_dense_scene_with_big_components() -> None:
    """A crowded scene (oversized components, Louvain splits) still matches."""
    rng = np.random.default_rng(77)
    vmap = random_map(rng, size=40.0)
    snap = random_snapshot(rng, vmap, n=70, size=40.0)
    fast = form_cliques_from_states(*snap.args(), valid=snap.valid)
    ref = reference_form_cliques_from_states(*snap.args(), valid=snap.valid)
    assert_same(fast, ref, "dense")
    assert fast.clique_sizes().max() <= 4
    assert fast.edges.shape[0] > 30


def test_reference_neighbour_cap_with_exact_ties() -> None:
    """Agents on an integer grid at rest or all moving alike, some coincident: the m nearest at each step
    tie everywhere; fast path and reference break the ties the same way (by index)."""
    rng = np.random.default_rng(8)
    vmap = random_map(rng, size=40.0)
    grid = np.stack(np.meshgrid(np.arange(7.0), np.arange(6.0)), -1).reshape(-1, 2) * 4.0 - 12.0
    xy = np.concatenate([grid, grid[:5]])  # five coincident pairs
    n = xy.shape[0]
    heading = np.zeros(n)
    types = np.where(np.arange(n) % 4 == 0, 1, 0).astype(np.int64)
    for speed in (0.0, 3.0):
        vel = np.stack([np.full(n, speed), np.zeros(n)], axis=1)
        for m in (1, 2, 5):
            cfg = CliqueConfig(max_neighbours=m)
            fast = form_cliques_from_states(xy, heading, vel, types, vmap, 0.5, config=cfg)
            ref = reference_form_cliques_from_states(xy, heading, vel, types, vmap, 0.5, config=cfg)
            assert_same(fast, ref, f"grid speed {speed} m {m}")
            assert fast.edges.shape[0] >= 10


@pytest.mark.realdata
@pytest.mark.parametrize(("location", "n"), [("DR_USA_Intersection_MA", 300), ("DR_USA_Intersection_GL", 200),
                                             ("DR_USA_Roundabout_FT", 200), ("DR_USA_Intersection_MA", 1000)])
def test_reference_on_crowded_real_maps(location: str, n: int) -> None:
    """Dense scenes on real INTERACTION Lanelet2 maps (vehicles on lanes, pedestrians on crosswalks or
    curbs), up to 1,000 agents on one intersection: the vectorised path (bounded neighbour candidates,
    STRtree barrier candidates, lane bit sets, agglomerative partition) equals the per-pair reference,
    with every criterion active."""
    from conftest import shared_data_dir
    from simmf.cliques.crowd import crowd_snapshot
    from simmf.sources.interaction import read_lanelet_map

    vmap = read_lanelet_map(shared_data_dir("interaction") / "maps" / f"{location}.osm", location)
    snap = crowd_snapshot(vmap, n, seed=3)
    fast = form_cliques_from_states(*snap.args())
    ref = reference_form_cliques_from_states(*snap.args())
    assert_same(fast, ref, location)
    assert fast.clique_ids.tolist() == ref.clique_ids.tolist()
    # the scene is crowded and every criterion prunes something
    assert fast.edges.shape[0] > 3 * n
    bits = np.bitwise_or.reduce(fast.pruned_reasons) if fast.pruned_reasons.size else 0
    assert bits & 1 and bits & 2 and bits & 4, (location, bits)
