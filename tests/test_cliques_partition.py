"""Partition invariants: every active node in exactly one clique, sizes within the cap, cliques
connected, deterministic, and the fallbacks; the default agglomeration runs no community detection and
keeps at least Louvain's clique quality on crowded real-map scenes."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from simmf.cliques import partition as P


def random_graph(rng: np.random.Generator, n: int, density: float) -> sp.csr_matrix:
    m = np.triu(rng.random((n, n)) < density, 1)
    w = np.triu(rng.uniform(0.2, 10.0, (n, n)), 1) * m
    w = w + w.T
    return sp.csr_matrix(w)


def check(adj: sp.csr_matrix, active: np.ndarray, labels: np.ndarray, max_size: int) -> None:
    assert labels.shape == active.shape
    assert (labels[~active] == -1).all()
    assert (labels[active] >= 0).all()
    sizes = np.bincount(labels[active])
    assert (sizes >= 1).all()  # ids are contiguous 0..K-1
    assert sizes.max() <= max_size
    # ids ordered by smallest member
    firsts = [int(np.flatnonzero(labels == c).min()) for c in range(sizes.size)]
    assert firsts == sorted(firsts)
    # each clique is connected and lies inside one connected component
    _, comp = connected_components(adj, directed=False)
    for c in range(sizes.size):
        mem = np.flatnonzero(labels == c)
        assert len(set(comp[mem].tolist())) == 1
        if mem.size > 1:
            k, _ = connected_components(adj[mem][:, mem], directed=False)
            assert k == 1


@pytest.mark.parametrize("method", ["agglomerate", "louvain", "greedy", "scept"])
def test_partition_invariants_on_random_graphs(method: str) -> None:
    rng = np.random.default_rng(0)
    for trial in range(60):
        n = int(rng.integers(0, 60))
        adj = random_graph(rng, n, float(rng.choice([0.02, 0.1, 0.4, 1.0])))
        active = rng.random(n) > 0.15
        adj = sp.csr_matrix(adj.multiply(np.outer(active, active)))
        max_size = int(rng.integers(1, 7))
        labels = P.partition(adj, active, max_size, seed=trial, method=method, merge=bool(trial % 2))
        check(adj, active, labels, max_size)
        again = P.partition(adj, active, max_size, seed=trial, method=method, merge=bool(trial % 2))
        assert labels.tolist() == again.tolist()


def test_small_components_are_kept_whole_and_isolated_nodes_are_singletons() -> None:
    # triangle 0-1-2, pair 3-4, isolated 5, inactive 6
    rows = [0, 1, 0, 3]
    cols = [1, 2, 2, 4]
    adj = sp.coo_matrix((np.ones(4), (rows, cols)), shape=(7, 7))
    adj = (adj + adj.T).tocsr()
    active = np.array([True] * 6 + [False])
    labels = P.partition(adj, active, 4)
    assert labels.tolist() == [0, 0, 0, 1, 1, 2, -1]


def test_two_dense_groups_joined_by_weak_edge_split_along_it() -> None:
    k4 = [(a, b) for a in range(4) for b in range(a + 1, 4)]
    edges = k4 + [(a + 4, b + 4) for a, b in k4] + [(3, 4)]
    w = [5.0] * 12 + [0.5]
    r, c = zip(*edges, strict=True)
    adj = sp.coo_matrix((w, (r, c)), shape=(8, 8))
    adj = (adj + adj.T).tocsr()
    for method in ("agglomerate", "louvain", "greedy"):
        labels = P.partition(adj, np.ones(8, bool), 4, method=method)
        assert labels.tolist() == [0, 0, 0, 0, 1, 1, 1, 1]


def test_louvain_failure_falls_back_to_greedy(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def one_community(g: nx.Graph, **kw: object) -> list[set[int]]:
        calls.append(kw["resolution"])
        return [set(g.nodes)]

    monkeypatch.setattr(nx.community, "louvain_communities", one_community)
    rng = np.random.default_rng(5)
    adj = random_graph(rng, 30, 0.5)
    labels = P.partition(adj, np.ones(30, bool), 4, resolution=1.0, method="louvain")
    check(adj, np.ones(30, bool), labels, 4)
    # the resolution was doubled before giving up
    assert calls[: P.LOUVAIN_DOUBLINGS + 1] == [2.0**k for k in range(P.LOUVAIN_DOUBLINGS + 1)]


def test_scept_split_breaks_a_crowd_into_single_agents_and_keeps_small_groups() -> None:
    """ScePT's split (python-louvain 0.16 semantics, resolution max(W) = 10): in two tight triangles (weight 10)
    joined by a weak edge (weight 1), a 6-agent component over the cap of 5, no merge gains enough against
    the null model scaled by 10 (gain 10 - 10 * 20 * 20 / 122 < 0), so every agent ends alone, where the
    agglomeration keeps both triangles; a lone triangle (within the cap) stays whole in both."""
    tri = [(0, 1), (1, 2), (0, 2)]
    edges = tri + [(a + 3, b + 3) for a, b in tri] + [(2, 3)] + [(a + 6, b + 6) for a, b in tri]
    w = [10.0] * 6 + [1.0] + [10.0] * 3
    r, c = zip(*edges, strict=True)
    adj = sp.coo_matrix((w, (r, c)), shape=(9, 9))
    adj = (adj + adj.T).tocsr()
    act = np.ones(9, bool)
    assert P.partition(adj, act, 5, method="scept").tolist() == [0, 1, 2, 3, 4, 5, 6, 6, 6]
    assert P.partition(adj, act, 5, method="agglomerate").tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]


def test_scept_split_resolution_schedule(monkeypatch: pytest.MonkeyPatch) -> None:
    """Louvain runs at max(W) of the part, times 0.9 while it returns one community, until below 0.1; then
    the greedy grouping keeps the cap (ScePT would leave the part oversize)."""
    calls: list[float] = []

    def one_community(g: nx.Graph, **kw: object) -> list[set[int]]:
        calls.append(float(kw["resolution"]))  # type: ignore[arg-type]
        return [set(g.nodes)]

    monkeypatch.setattr(nx.community, "louvain_communities", one_community)
    rng = np.random.default_rng(7)
    adj = random_graph(rng, 12, 1.0)
    labels = P.partition(adj, np.ones(12, bool), 4, method="scept")
    check(adj, np.ones(12, bool), labels, 4)
    want = [float(adj.max())]
    while want[-1] >= P.SCEPT_MIN_RESOLUTION:
        want.append(want[-1] * P.SCEPT_RESOLUTION_DECAY)
    np.testing.assert_allclose(calls, want)


def test_greedy_groups_cover_and_respect_size() -> None:
    rng = np.random.default_rng(6)
    adj = random_graph(rng, 40, 0.3)
    a = P.component_adjacency(adj, np.arange(40))
    groups = P.greedy_groups(a, list(range(40)), 3)
    flat = sorted(x for g in groups for x in g)
    assert flat == list(range(40))
    assert max(len(g) for g in groups) <= 3


def test_merge_small_cliques_joins_fragments_only_along_edges() -> None:
    # path 0-1-2 and 3 isolated; fragments {0}, {1}, {2}, {3}
    adj = sp.coo_matrix(([3.0, 1.0], ([0, 1], [1, 2])), shape=(4, 4))
    adj = (adj + adj.T).tocsr()
    merged = P.merge_small_cliques(adj, np.array([0, 1, 2, 3]), 2)
    assert merged[0] == merged[1] != merged[2]  # strongest edge first, then 2 does not fit
    assert merged[3] not in (merged[0], merged[2])
    merged3 = P.merge_small_cliques(adj, np.array([0, 1, 2, 3]), 3)
    assert merged3[0] == merged3[1] == merged3[2] != merged3[3]


def test_bad_arguments() -> None:
    adj = sp.csr_matrix((3, 3))
    with pytest.raises(ValueError, match="max_clique_size"):
        P.partition(adj, np.ones(3, bool), 0)
    with pytest.raises(ValueError, match="split method"):
        P.partition(adj, np.ones(3, bool), 2, method="spectral")


def test_agglomerate_runs_no_community_detection(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*a: object, **kw: object) -> None:
        raise AssertionError("the agglomeration must not call networkx")

    monkeypatch.setattr(nx.community, "louvain_communities", refuse)
    rng = np.random.default_rng(11)
    adj = random_graph(rng, 120, 0.3)
    labels = P.partition(adj, np.ones(120, bool), 4)
    check(adj, np.ones(120, bool), labels, 4)
    # no two cliques joined by an edge fit together (the agglomeration is maximal)
    sizes = np.bincount(labels)
    e = sp.triu(adj, 1).tocoo()
    across = labels[e.row] != labels[e.col]
    assert (sizes[labels[e.row[across]]] + sizes[labels[e.col[across]]] > 4).all()


def test_agglomerate_long_chain_uses_the_sequential_finish() -> None:
    # a path whose weights grow along it: each round only the heaviest end pair is mutual, so the
    # handshake rounds run out and the sequential pass pairs the rest from the heavy end
    n = 2 * P.AGGLOMERATE_MAX_ROUNDS + 41
    i = np.arange(n - 1)
    adj = sp.coo_matrix((1.0 + i, (i, i + 1)), shape=(n, n))
    adj = (adj + adj.T).tocsr()
    labels = P.partition(adj, np.ones(n, bool), 2)
    check(adj, np.ones(n, bool), labels, 2)
    pairs = {tuple(np.flatnonzero(labels == c).tolist()) for c in range(labels.max() + 1)}
    assert pairs == {(k - 1, k) for k in range(n - 1, 0, -2)} | {(0,)}


def _kept_share_and_cut(edges: np.ndarray, weights: np.ndarray, labels: np.ndarray) -> tuple[float, int]:
    inside = labels[edges[:, 0]] == labels[edges[:, 1]]
    return float(weights[inside].sum() / weights.sum()), int(((weights >= 2.0) & ~inside).sum())


@pytest.mark.realdata
@pytest.mark.parametrize("location", ["DR_USA_Intersection_MA", "DR_USA_Roundabout_FT"])
def test_agglomerate_quality_vs_louvain_on_crowded_real_maps(location: str) -> None:
    """Kept intra-clique share of the total alpha and cut strong edges (alpha >= 2) within 2 % of
    Louvain + merge on crowded scenes (50 / 200 agents) on real INTERACTION Lanelet2 maps."""
    from conftest import shared_data_dir
    from simmf.cliques import CliqueConfig, form_cliques_from_states
    from simmf.cliques.crowd import crowd_snapshot
    from simmf.sources.interaction import read_lanelet_map

    vmap = read_lanelet_map(shared_data_dir("interaction") / "maps" / f"{location}.osm", location)
    for n, seed in ((50, 0), (50, 1), (200, 0), (200, 1)):
        snap = crowd_snapshot(vmap, n, seed)
        r = form_cliques_from_states(*snap.args(), config=CliqueConfig())
        assert r.clique_sizes().max() <= 4 and (r.clique_ids >= 0).all()
        q_new, cut_new = _kept_share_and_cut(r.edges, r.weights, r.clique_ids)
        louvain = P.partition(r.adjacency(), r.valid, 4, method="louvain")
        q_old, cut_old = _kept_share_and_cut(r.edges, r.weights, louvain)
        assert q_new >= 0.98 * q_old, (location, n, seed, q_new, q_old)
        assert cut_new <= 1.02 * cut_old, (location, n, seed, cut_new, cut_old)
