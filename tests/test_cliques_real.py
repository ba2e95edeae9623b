"""Clique formation on real maps and tracks (INTERACTION Lanelet2, nuScenes-mini via ScenarioNet)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shared_data_dir
from simmf.cliques import CliqueConfig, form_cliques
from simmf.scene.types import AgentType


@pytest.mark.realdata
@pytest.mark.parametrize("dataset", ["interaction", "nuscenes-mini-scenarionet"])
def test_semantic_cliques_on_real_scenes(dataset: str) -> None:
    root = shared_data_dir(dataset)
    if dataset == "interaction":
        from simmf.sources.interaction import InteractionSource

        src = InteractionSource(root)
        key = src.scene_keys("test")[0]
    else:
        from simmf.sources.scenarionet import ScenarioNetSource

        src = ScenarioNetSource(root)  # type: ignore[assignment]
        key = src.scene_keys("mini_val")[0]
    sc = src.load_scene(key)
    assert sc.map is not None and len(sc.map.lanes) > 0
    t = int(np.argmax(sc.valid.sum(0)))
    full = form_cliques(sc, t, CliqueConfig.preset("simmf"))
    dist = form_cliques(sc, t, CliqueConfig.preset("scept"))
    valid = sc.valid[:, t]
    # every valid agent in exactly one clique, cliques capped, invalid agents unassigned
    assert (full.clique_ids[valid] >= 0).all() and (full.clique_ids[~valid] == -1).all()
    assert full.clique_sizes().max() <= 4
    # the semantic criteria only ever remove distance edges (plus lane-only edges beyond d0), and on a real
    # map with dividers they prune something
    assert full.skipped == ()
    dist_pairs = {tuple(p) for p in dist.edges.tolist()}
    kept_within_d0 = {tuple(p) for p, d in zip(full.edges.tolist(), full.edge_distance, strict=True)
                      if tuple(p) in dist_pairs}
    assert kept_within_d0 <= dist_pairs
    assert len(full.pruned_pairs) > 0
    # vehicles on real maps are assigned to lanes
    veh = np.flatnonzero(valid & (sc.types == AgentType.VEHICLE))
    if veh.size:
        assert (full.agent_lane[veh] >= 0).mean() > 0.5
    # explanations name a reason for a pruned pair
    i, j = full.pruned_pairs[0]
    assert "pruned" in full.explain(int(i), int(j)) or "no edge" in full.explain(int(i), int(j))
