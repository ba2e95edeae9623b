"""Cliques from the thresholded interaction graph: connected components, then a community split.

1. Connected components of the edge graph (``scipy.sparse.csgraph.connected_components``).
2. A component larger than ``max_clique_size`` is split with weighted Louvain community detection
   (``networkx.community.louvain_communities``, seeded, so the result is deterministic). When Louvain
   returns a single community the resolution is doubled (up to ``2**7`` times the start), as ScePT
   shrinks python-louvain's resolution (networkx's resolution works the other way round). By
   default one Louvain level runs per call (local moving only: the aggregation levels only merge
   communities that would have to be split again; about half the time, same clique quality). Each
   community is re-split into its own connected components and every part still too large goes
   through the same step again, starting at the resolution that split its parent.
3. If Louvain cannot split a part at any resolution, a greedy grouping takes over: seed with the
   node of largest weighted degree, add the neighbour most strongly tied to the group until it is
   full or has no more neighbours, repeat. It always terminates with every group within the size.

4. Optionally (default on) :func:`merge_small_cliques` merges cliques joined by edges while they fit,
   which undoes the fragmentation of recursive splitting (measured on the benchmark's built-in
   grid town with 1,000 agents: the share of edge weight kept inside cliques rose from 0.33 to 0.44).

Every node ends in exactly one clique; isolated nodes are singletons. Clique ids are ordered by
their smallest member, so ids are deterministic.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]

LOUVAIN_DOUBLINGS = 7


Adjacency = dict[int, dict[int, float]]


def component_adjacency(adj: sp.csr_matrix, nodes: I64) -> Adjacency:
    """Weighted adjacency (dict of dicts) of the subgraph on ``nodes`` (global ids), with nodes
    relabelled ``0..m-1`` in the order of ``nodes``."""
    sub = adj[nodes][:, nodes].tocsr()
    sub.sort_indices()
    ind, ptr, dat = sub.indices.tolist(), sub.indptr.tolist(), sub.data.tolist()
    return {u: dict(zip(ind[ptr[u]:ptr[u + 1]], dat[ptr[u]:ptr[u + 1]], strict=True)) for u in range(nodes.size)}


def _graph(a: Adjacency, part: list[int]) -> nx.Graph:
    """networkx graph of the subgraph of ``a`` on ``part`` (nodes added in the order of ``part``)."""
    inside = set(part)
    g = nx.Graph()
    g.add_nodes_from(part)
    g.add_weighted_edges_from((u, v, w) for u in part for v, w in a[u].items() if u < v and v in inside)
    return g


def _components(a: Adjacency, part: list[int]) -> list[list[int]]:
    """Connected components (sorted node lists) of the subgraph of ``a`` on ``part``."""
    inside = set(part)
    seen: set[int] = set()
    out: list[list[int]] = []
    for s0 in part:
        if s0 in seen:
            continue
        seen.add(s0)
        comp = [s0]
        frontier = [s0]
        while frontier:
            u = frontier.pop()
            for v in a[u]:
                if v in inside and v not in seen:
                    seen.add(v)
                    comp.append(v)
                    frontier.append(v)
        out.append(sorted(comp))
    return out


def _louvain(
    g: nx.Graph, resolution: float, seed: int, max_level: int | None
) -> tuple[list[list[int]], float] | None:
    """Louvain communities of ``g`` (sorted lists of nodes) and the resolution that split it; None
    when ``g`` stays one community up to ``2**LOUVAIN_DOUBLINGS`` times ``resolution``."""
    res = resolution
    for _ in range(LOUVAIN_DOUBLINGS + 1):
        comms = nx.community.louvain_communities(
            g, weight="weight", resolution=res, seed=seed, max_level=max_level
        )
        if len(comms) > 1:
            return [sorted(c) for c in comms], res
        res *= 2.0
    return None


def greedy_groups(a: Adjacency, part: list[int], max_size: int) -> list[list[int]]:
    """Greedy grouping of ``part`` into groups of at most ``max_size`` (module docstring); ties go to
    the lowest node label."""
    inside = set(part)
    strength = {u: sum(w for v, w in a[u].items() if v in inside) for u in part}
    remaining = set(part)
    groups: list[list[int]] = []
    while remaining:
        seed = min(remaining, key=lambda v: (-strength[v], v))
        group = [seed]
        remaining.discard(seed)
        tie: dict[int, float] = {}
        for v, w in a[seed].items():
            tie[v] = tie.get(v, 0.0) + w
        while len(group) < max_size:
            cands = [(w, v) for v, w in tie.items() if v in remaining and w > 0]
            if not cands:
                break
            best = min(cands, key=lambda x: (-x[0], x[1]))[1]
            group.append(best)
            remaining.discard(best)
            for v, w in a[best].items():
                tie[v] = tie.get(v, 0.0) + w
        groups.append(sorted(group))
    return groups


def split_graph(a: Adjacency, part: list[int], max_size: int, resolution: float = 1.0,
                seed: int = 0, max_level: int | None = 1) -> list[list[int]]:
    """Split the connected subgraph of ``a`` on ``part`` into node groups of at most ``max_size``
    (module docstring). A community found at some resolution is split further from that resolution."""
    out: list[list[int]] = []
    stack: list[tuple[list[int], float]] = [(sorted(part), resolution)]
    while stack:
        nodes, res = stack.pop()
        if len(nodes) <= max_size:
            out.append(nodes)
            continue
        found = _louvain(_graph(a, nodes), res, seed, max_level)
        if found is None:
            out.extend(greedy_groups(a, nodes, max_size))
            continue
        comms, used = found
        for c in comms:
            stack.extend((comp, used) for comp in _components(a, c))
    return out


def split_component(
    adj: sp.csr_matrix, nodes: I64, max_size: int, resolution: float = 1.0, seed: int = 0,
    max_level: int | None = 1,
) -> list[I64]:
    """Split one connected component (global node ids ``nodes``) into parts of at most ``max_size``."""
    a = component_adjacency(adj, nodes)
    parts = split_graph(a, list(range(nodes.size)), max_size, resolution, seed, max_level)
    return [nodes[np.asarray(p, dtype=np.int64)] for p in parts]


def merge_small_cliques(adj: sp.csr_matrix, labels: I64, max_size: int) -> I64:
    """Merge cliques joined by edges while the union stays within ``max_size``.

    Clique pairs are visited by decreasing total edge weight between them (``M^T A M`` with ``M`` the
    ``[N, K]`` membership matrix; ties by clique id) and merged with a union-find when both current
    groups fit together. Recursive community splits fragment (a part of 5 can become 3 + 1 + 1); this
    pass puts the fragments back together where edges allow. Returns new labels ``[N]`` (-1 kept).
    """
    act = np.flatnonzero(labels >= 0)
    if act.size == 0:
        return labels.copy()
    k = int(labels[act].max()) + 1
    m = sp.csr_matrix((np.ones(act.size), (act, labels[act])), shape=(adj.shape[0], k))
    w = sp.triu(m.T @ adj @ m, k=1).tocoo()
    order = np.lexsort((w.col, w.row, -w.data))
    parent = list(range(k))
    size = np.bincount(labels[act], minlength=k).tolist()

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in zip(w.row[order].tolist(), w.col[order].tolist(), strict=True):
        ra, rb = find(a), find(b)
        if ra != rb and size[ra] + size[rb] <= max_size:
            ra, rb = min(ra, rb), max(ra, rb)
            parent[rb] = ra
            size[ra] += size[rb]
    roots = np.array([find(x) for x in range(k)], dtype=np.int64)
    out = labels.copy()
    out[act] = roots[labels[act]]
    return out


def _relabel(labels: I64) -> I64:
    """Clique ids ``0..K-1`` ordered by each clique's smallest member (-1 kept)."""
    out = np.full_like(labels, -1)
    act = np.flatnonzero(labels >= 0)
    if act.size == 0:
        return out
    _, first, inv = np.unique(labels[act], return_index=True, return_inverse=True)  # act is ascending
    order = np.argsort(act[first], kind="stable")
    new_id = np.empty(order.size, dtype=np.int64)
    new_id[order] = np.arange(order.size)
    out[act] = new_id[inv]
    return out


SPLIT_METHODS: tuple[str, ...] = ("louvain", "greedy")


def partition(
    adj: sp.csr_matrix,
    active: NDArray[np.bool_],
    max_size: int,
    resolution: float = 1.0,
    seed: int = 0,
    method: str = "louvain",
    merge: bool = True,
    max_level: int | None = 1,
) -> I64:
    """Clique id per node ``[N]`` (-1 where ``active`` is False) from a symmetric weighted adjacency
    ``adj [N, N]`` (edges between active nodes only; weights > 0).

    ``method``: ``"louvain"`` (module docstring) or ``"greedy"`` (the greedy grouping directly, much
    faster on huge components); ``merge``: finish with :func:`merge_small_cliques`; ``max_level``:
    Louvain levels per call (None: until no gain).
    """
    n = adj.shape[0]
    if max_size < 1:
        raise ValueError(f"max_clique_size must be >= 1, got {max_size}")
    if method not in SPLIT_METHODS:
        raise ValueError(f"unknown split method {method!r}; expected one of {list(SPLIT_METHODS)}")
    labels = np.full(n, -1, dtype=np.int64)
    nodes = np.flatnonzero(active)
    if nodes.size == 0:
        return labels
    adj = sp.csr_matrix(adj)
    _, lab = connected_components(adj[nodes][:, nodes], directed=False)
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    parts: list[I64] = []
    for g in np.split(order, splits):
        comp = nodes[g]
        if comp.size <= max_size:
            parts.append(comp)
        elif method == "greedy":
            groups = greedy_groups(component_adjacency(adj, comp), list(range(comp.size)), max_size)
            parts.extend(comp[np.asarray(p, dtype=np.int64)] for p in groups)
        else:
            parts.extend(split_component(adj, comp, max_size, resolution, seed, max_level))
    for cid, p in enumerate(parts):
        labels[p] = cid
    if merge:
        labels = merge_small_cliques(adj, labels, max_size)
    return _relabel(labels)
