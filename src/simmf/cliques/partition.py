"""Cliques from the thresholded interaction graph: a bounded agglomeration (default) or connected
components then a community split.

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

``"scept"`` (:func:`scept_split`) is ScePT's own split (``break_graph_recur`` in its
``model/dataset/preprocessing.py``) as it runs with python-louvain 0.16, the version a ``pip install`` gives:
a component larger than ``max_size`` goes through full Louvain at resolution ``max(W)`` of its edges
(x 0.9 while it stays one community, down to 0.1), and every part still too large goes through the same
step at its own ``max(W)``; nothing is merged afterwards. python-louvain 0.16 scales the null-model term
by the resolution, as networkx does, so a resolution of ``max(W)`` (``R / d`` >= 1) breaks a crowded
component into mostly single agents: on the seven zara1 training files this gives 46,503 training cliques
of mean size 1.13 (43,190 singletons), the 182 iterations of 256 cliques per epoch that the original ScePT
ran here, where python-louvain 0.15 (resolution on the edge term) would give 16,580 cliques of mean size 3.17
and our agglomeration 15,000. Components of at most ``max_size`` stay whole in every method.

Every node ends in exactly one clique; isolated nodes are singletons. Clique ids are ordered by
their smallest member, so ids are deterministic.

The default method, ``"agglomerate"`` (:func:`agglomerate`), replaces steps 1-4 with a bounded,
size-constrained agglomeration over the whole graph at once, in numpy, with no community detection:

a. *Handshake merging.* Every group (at first: every node) picks the neighbouring group it may merge
   with (sizes add up to at most ``max_size``) with the largest average edge weight per member pair,
   ``W(g, h) / (|g| |h|)`` (ties: the lowest group id); mutual choices merge, and the group graph is
   contracted (parallel edges summed). Edges between groups too big to merge are dropped for good, so
   every round costs O(remaining edges); the globally best pair is always mutual, so every round
   merges. After ``AGGLOMERATE_MAX_ROUNDS`` rounds (chains of increasing weights) the remaining
   mergeable edges are merged sequentially by decreasing weight.
b. *Refinement* (``AGGLOMERATE_REFINE_ROUNDS`` rounds): a node moves to a neighbouring group with
   room when its edge weight into that group exceeds the weight into its own; the moves of one round
   involve each group at most once (highest gain first), so their gains add up exactly.
c. Groups left disconnected by a move are split into their connected parts, and step a runs once
   more on the groups (fragments that fit together merge, as :func:`merge_small_cliques` does).

Each step works on the edge arrays (``i < j``, weight) alone, with sorts of the edges touched,
``bincount``, ``ufunc.at`` and ``connected_components`` (on big graphs a sparse product per refinement
round), with a bounded number of rounds, so splitting a component costs about linear time in its edges
(:func:`partition_edges` takes the edge list directly; :func:`partition` takes a matrix). On crowded real
INTERACTION scenes it keeps as much or more of the edge weight inside cliques as Louvain + merge
(``benchmarks/bench_cliques.py`` reports both; ``tests/test_cliques_partition.py`` checks it).
Components of at most ``max_size`` nodes always end as one clique (any two of their adjacent groups
fit together), and a clique is always connected.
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
AGGLOMERATE_MAX_ROUNDS = 64
AGGLOMERATE_REFINE_ROUNDS = 8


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


#: ScePT's Louvain resolution schedule: start at max(W), times this while one community (python-louvain 0.16).
SCEPT_RESOLUTION_DECAY = 0.9
#: ... until the resolution falls below this.
SCEPT_MIN_RESOLUTION = 0.1


def scept_split(a: Adjacency, part: list[int], max_size: int, seed: int = 0) -> list[list[int]]:
    """ScePT's recursive split of the connected subgraph of ``a`` on ``part`` (module docstring, ``"scept"``):
    groups of at most ``max_size``. Where ScePT leaves a part it cannot split oversize, the greedy grouping
    takes over (the model enumerates at most ``K ** max_size`` joint modes)."""
    out: list[list[int]] = []
    stack: list[list[int]] = [sorted(part)]
    while stack:
        nodes = stack.pop()
        if len(nodes) <= max_size:
            out.append(nodes)
            continue
        g = _graph(a, nodes)
        res = max(w for _, _, w in g.edges(data="weight"))
        comms = nx.community.louvain_communities(g, weight="weight", resolution=res, seed=seed)
        while len(comms) == 1 and res >= SCEPT_MIN_RESOLUTION:
            res *= SCEPT_RESOLUTION_DECAY
            comms = nx.community.louvain_communities(g, weight="weight", resolution=res, seed=seed)
        if len(comms) == 1:
            out.extend(greedy_groups(a, nodes, max_size))
            continue
        for c in comms:
            stack.extend(_components(a, sorted(c)))
    return out


def split_component(
    adj: sp.csr_matrix, nodes: I64, max_size: int, resolution: float = 1.0, seed: int = 0,
    max_level: int | None = 1,
) -> list[I64]:
    """Split one connected component (global node ids ``nodes``) into parts of at most ``max_size``."""
    a = component_adjacency(adj, nodes)
    parts = split_graph(a, list(range(nodes.size)), max_size, resolution, seed, max_level)
    return [nodes[np.asarray(p, dtype=np.int64)] for p in parts]


def _capped_union(a: I64, b: I64, size: NDArray[np.int64], max_size: int) -> I64:
    """Union-find over groups ``0 .. len(size)-1``: visit the pairs ``(a[k], b[k])`` in order and merge their
    groups when the union holds at most ``max_size`` agents (``size``: agents per group; the smaller root
    id is kept). Returns each group's root ``[len(size)]``."""
    n = len(size)
    parent = list(range(n))
    sz = [int(v) for v in size]

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, j in zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=True):
        ra, rb = find(i), find(j)
        if ra != rb and sz[ra] + sz[rb] <= max_size:
            ra, rb = min(ra, rb), max(ra, rb)
            parent[rb] = ra
            sz[ra] += sz[rb]
    return np.array([find(x) for x in range(n)], dtype=np.int64)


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
    roots = _capped_union(w.row[order], w.col[order], np.bincount(labels[act], minlength=k), max_size)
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


# ------------------------------------------------------------------------------------ agglomeration
def _row_best(n: int, a: I64, b: I64, score: F64) -> I64:
    """For directed entries ``a -> b`` with ``score``: per row ``a`` the ``b`` of the highest score,
    ties to the lowest ``b`` (-1 for rows without entries). O(len(a)), no sorting."""
    rmax = np.full(n, -np.inf)
    np.maximum.at(rmax, a, score)
    is_max = score == rmax[a]
    big = np.iinfo(np.int64).max
    best = np.full(n, big, dtype=np.int64)
    np.minimum.at(best, a[is_max], b[is_max])
    best[best == big] = -1
    return best


def _sum_parallel(n: int, gi: I64, gj: I64, w: F64) -> tuple[I64, I64, F64]:
    """Edges ``gi < gj`` with parallel edges summed (self loops must be gone)."""
    key, inv = np.unique(gi * n + gj, return_inverse=True)
    return key // n, key % n, np.bincount(inv.ravel(), weights=w, minlength=key.size).astype(np.float64)


def _handshake_merge(n: int, gi: I64, gj: I64, w: F64, size0: I64, max_size: int) -> I64:
    """Step a of the module docstring on a graph of ``n`` groups of ``size0 [n]`` members with edges
    ``gi < gj`` of weight ``w`` (no parallel edges); returns the root group of each group ``[n]``."""
    label = np.arange(n, dtype=np.int64)
    size = size0.astype(np.int64).copy()
    for _ in range(AGGLOMERATE_MAX_ROUNDS):
        fit = size[gi] + size[gj] <= max_size
        gi, gj, w = gi[fit], gj[fit], w[fit]
        if gi.size == 0:
            return label
        s = w / (size[gi] * size[gj])
        best = _row_best(n, np.concatenate([gi, gj]), np.concatenate([gj, gi]), np.concatenate([s, s]))
        g = np.flatnonzero(best >= 0)
        mutual = g[(best[best[g]] == g) & (g < best[g])]
        h = best[mutual]
        root = np.arange(n, dtype=np.int64)
        root[h] = mutual
        size[mutual] += size[h]
        label = root[label]
        # only edges at a merged group can become parallel or self loops
        involved = np.zeros(n, dtype=bool)
        involved[mutual] = True
        involved[h] = True
        touch = involved[gi] | involved[gj]
        ti, tj, tw = root[gi[touch]], root[gj[touch]], w[touch]
        loop = ti == tj
        ti, tj, tw = ti[~loop], tj[~loop], tw[~loop]
        ti, tj, tw = _sum_parallel(n, np.minimum(ti, tj), np.maximum(ti, tj), tw)
        keep = ~touch
        gi, gj, w = np.concatenate([gi[keep], ti]), np.concatenate([gj[keep], tj]), np.concatenate([w[keep], tw])
    # chains of increasing weights: finish sequentially on what is left (by decreasing average weight)
    fit = size[gi] + size[gj] <= max_size
    gi, gj, w = gi[fit], gj[fit], w[fit]
    order = np.lexsort((gj, gi, -(w / (size[gi] * size[gj]))))
    return _capped_union(gi[order], gj[order], size, max_size)[label]


def _components_of(n: int, ei: I64, ej: I64) -> I64:
    """Connected component per node ``[n]`` of the undirected graph with edges ``(ei, ej)`` (labels
    ordered by each component's smallest node). The CSR arrays are built directly (edges sorted by
    ``ei``, as they come here, are used as they are)."""
    if ei.size > 1 and (ei[1:] < ei[:-1]).any():
        order = np.argsort(ei, kind="stable")
        ei, ej = ei[order], ej[order]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ei, minlength=n), out=indptr[1:])
    g = sp.csr_matrix((np.ones(ei.size, dtype=np.int8), ej, indptr), shape=(n, n))
    return connected_components(g, directed=False)[1].astype(np.int64)


#: Edges below which :func:`_refine` sums a node's weight into each group by sorting keys (less
#: overhead) rather than with a sparse product (linear, for big graphs).
REFINE_SPARSE_MIN_EDGES = 4096


def _weight_into_groups(adj: sp.csr_matrix | None, ei: I64, ej: I64, ew: F64, lab: I64, k: int
                        ) -> tuple[I64, I64, F64]:
    """``(node v, group g, weight of v's edges into g)``, one entry per pair, sorted by ``(v, g)``; with
    ``adj`` (the symmetric CSR of the edges) by a sparse product, else by sorting keys."""
    if adj is None:
        key, inv = np.unique(np.concatenate([ei * k + lab[ej], ej * k + lab[ei]]), return_inverse=True)
        w = np.bincount(inv.ravel(), weights=np.concatenate([ew, ew]), minlength=key.size).astype(np.float64)
        return (key // k).astype(np.int64), (key % k).astype(np.int64), w
    n = adj.shape[0]
    nodes = np.flatnonzero(lab >= 0)
    member = sp.csr_matrix((np.ones(nodes.size), (nodes, lab[nodes])), shape=(n, k))
    into = adj @ member  # [N, K] CSR, one entry per (v, g)
    into.sort_indices()
    v = np.repeat(np.arange(n, dtype=np.int64), np.diff(into.indptr))
    return v, into.indices.astype(np.int64), into.data


def _refine(n: int, ei: I64, ej: I64, ew: F64, nodes: I64, labels: I64, max_size: int) -> I64:
    """Step b of the module docstring on the graph of ``n`` nodes with edges ``ei < ej`` of weight ``ew``;
    ``labels [n]`` group per node (-1 outside ``nodes``). Each round costs one pass over the edges
    (:func:`_weight_into_groups`; a sparse product from :data:`REFINE_SPARSE_MIN_EDGES` edges)."""
    adj = None
    if ei.size >= REFINE_SPARSE_MIN_EDGES:
        adj = sp.csr_matrix((np.concatenate([ew, ew]), (np.concatenate([ei, ej]), np.concatenate([ej, ei]))),
                            shape=(n, n))
    lab = labels.copy()
    for _ in range(AGGLOMERATE_REFINE_ROUNDS):
        k = int(lab[nodes].max()) + 1
        v, g, wv = _weight_into_groups(adj, ei, ej, ew, lab, k)  # edge weight of node v into group g
        own_entry = g == lab[v]
        own = np.zeros(n)
        own[v[own_entry]] = wv[own_entry]
        size = np.bincount(lab[nodes], minlength=k)
        c = ~own_entry & (size[g] < max_size)
        v, g, gain = v[c], g[c], wv[c] - own[v[c]]
        pos = gain > 1e-12 * np.maximum(np.abs(wv[c]), 1.0)
        v, g, gain = v[pos], g[pos], gain[pos]
        if v.size == 0:
            break
        rank = np.lexsort((g, v, -gain))
        v, g = v[rank], g[rank]
        m = v.size
        # accept a move when it is the best-ranked move of both its source and its target group
        ids = np.concatenate([lab[v], g])
        mv = np.concatenate([np.arange(m), np.arange(m)])
        o = np.lexsort((mv, ids))
        first = np.ones(o.size, dtype=bool)
        first[1:] = ids[o][1:] != ids[o][:-1]
        ok = np.bincount(mv[o][first], minlength=m) == 2
        lab[v[ok]] = g[ok]
    return lab


def _split_disconnected(n: int, ei: I64, ej: I64, nodes: I64, labels: I64) -> I64:
    """Step c (first half): each group's connected parts become groups of their own."""
    same = labels[ei] == labels[ej]
    cc = _components_of(n, ei[same], ej[same])
    out = np.full(n, -1, dtype=np.int64)
    out[nodes] = cc[nodes]
    return out


def _merge_groups(n: int, ei: I64, ej: I64, ew: F64, nodes: I64, labels: I64, max_size: int) -> I64:
    """Step a on the groups of ``labels`` (group sizes as node weights)."""
    _, lc_nodes = np.unique(labels[nodes], return_inverse=True)
    lc = np.full(n, -1, dtype=np.int64)
    lc[nodes] = lc_nodes.ravel()
    k = int(lc_nodes.max()) + 1
    gi, gj = lc[ei], lc[ej]
    cross = gi != gj
    gi, gj, gw = gi[cross], gj[cross], ew[cross]
    gi, gj, gw = _sum_parallel(k, np.minimum(gi, gj), np.maximum(gi, gj), gw)
    roots = _handshake_merge(k, gi, gj, gw, np.bincount(lc_nodes.ravel(), minlength=k), max_size)
    out = np.full(n, -1, dtype=np.int64)
    out[nodes] = roots[lc[nodes]]
    return out


def upper_edges(adj: sp.csr_matrix) -> tuple[I64, I64, F64]:
    """Edges ``(i < j [E], j [E], weight [E])`` of a symmetric adjacency, sorted by ``(i, j)``, zeros
    dropped."""
    u = sp.triu(sp.csr_matrix(adj), k=1).tocoo()
    keep = u.data != 0
    i, j, w = u.row[keep].astype(np.int64), u.col[keep].astype(np.int64), u.data[keep].astype(np.float64)
    order = np.lexsort((j, i))
    return i[order], j[order], w[order]


def agglomerate_edges(n: int, ei: I64, ej: I64, ew: F64, active: NDArray[np.bool_], max_size: int) -> I64:
    """Group per node ``[n]`` (-1 where not ``active``) by the bounded agglomeration of the module
    docstring (steps a-c), for the edges ``ei < ej`` (sorted by ``(ei, ej)``, no duplicates) of weight
    ``ew > 0``; groups hold at most ``max_size`` nodes and are connected. Works on the edge arrays (sorts,
    ``bincount``, ``connected_components``; on big graphs one sparse product per refinement round): no
    dense ``N x N`` matrix, no per-edge Python, each round about linear in the edges."""
    labels = np.full(n, -1, dtype=np.int64)
    nodes = np.flatnonzero(active)
    if nodes.size == 0:
        return labels
    keep = active[ei] & active[ej] & (ew != 0)
    ei, ej, ew = ei[keep], ej[keep], ew[keep]
    # components that fit are cliques as they are (the agglomeration would end with them whole anyway)
    comp = _components_of(n, ei, ej)
    big = np.bincount(comp)[comp] > max_size
    labels[nodes] = comp[nodes] + n  # ids n.. for whole components, 0..n-1 for groups of big ones
    if not big.any():
        return labels
    inb = big[ei]  # both ends are in the same component
    bi, bj, bw = ei[inb], ej[inb], ew[inb]
    roots = _handshake_merge(n, bi, bj, bw, np.ones(n, dtype=np.int64), max_size)
    bn = np.flatnonzero(big & active)
    sub = np.full(n, -1, dtype=np.int64)
    sub[bn] = roots[bn]
    sub = _refine(n, bi, bj, bw, bn, sub, max_size)
    sub = _split_disconnected(n, bi, bj, bn, sub)
    sub = _merge_groups(n, bi, bj, bw, bn, sub, max_size)
    labels[bn] = sub[bn]
    return labels


def agglomerate(adj: sp.csr_matrix, active: NDArray[np.bool_], max_size: int) -> I64:
    """:func:`agglomerate_edges` on a symmetric weighted adjacency ``adj [N, N]``."""
    i, j, w = upper_edges(adj)
    return agglomerate_edges(adj.shape[0], i, j, w, np.asarray(active, dtype=bool), max_size)


SPLIT_METHODS: tuple[str, ...] = ("agglomerate", "louvain", "greedy", "scept")


def partition(
    adj: sp.csr_matrix,
    active: NDArray[np.bool_],
    max_size: int,
    resolution: float = 1.0,
    seed: int = 0,
    method: str = "agglomerate",
    merge: bool = True,
    max_level: int | None = 1,
) -> I64:
    """Clique id per node ``[N]`` (-1 where ``active`` is False) from a symmetric weighted adjacency
    ``adj [N, N]`` (edges between active nodes only; weights > 0).

    ``method``: ``"agglomerate"`` (default; :func:`agglomerate`, about linear in the edges),
    ``"louvain"`` (module docstring, steps 1-3), ``"greedy"`` (the greedy grouping directly) or ``"scept"``
    (ScePT's split, :func:`scept_split`; never merged); ``merge``: finish ``"louvain"`` / ``"greedy"`` with
    :func:`merge_small_cliques` (the agglomeration already ends with no two cliques joined by an edge that
    fit together); ``resolution``, ``seed``,
    ``max_level``: Louvain's starting resolution, seed and levels per call (None: until no gain).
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
    if method == "agglomerate":
        return _relabel(agglomerate(adj, np.asarray(active, dtype=bool), max_size))
    _, lab = connected_components(adj[nodes][:, nodes], directed=False)
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    parts: list[I64] = []
    for g in np.split(order, splits):
        comp = nodes[g]
        if comp.size <= max_size:
            parts.append(comp)
        elif method in ("greedy", "scept"):
            a = component_adjacency(adj, comp)
            groups = (greedy_groups(a, list(range(comp.size)), max_size) if method == "greedy"
                      else scept_split(a, list(range(comp.size)), max_size, seed))
            parts.extend(comp[np.asarray(p, dtype=np.int64)] for p in groups)
        else:
            parts.extend(split_component(adj, comp, max_size, resolution, seed, max_level))
    for cid, p in enumerate(parts):
        labels[p] = cid
    if merge and method != "scept":
        labels = merge_small_cliques(adj, labels, max_size)
    return _relabel(labels)


def partition_edges(
    n: int,
    edges: I64,
    weights: F64,
    active: NDArray[np.bool_],
    max_size: int,
    resolution: float = 1.0,
    seed: int = 0,
    method: str = "agglomerate",
    merge: bool = True,
    max_level: int | None = 1,
) -> I64:
    """:func:`partition` from the edge list ``edges [E, 2]`` (``i < j``, sorted, no duplicates) with
    ``weights [E]`` of ``n`` nodes; the default method runs on the edge arrays directly (no matrix)."""
    if method != "agglomerate" or max_size < 1:
        adj = sp.csr_matrix((np.concatenate([weights, weights]),
                             (np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]]))),
                            shape=(n, n))
        return partition(adj, active, max_size, resolution, seed, method, merge, max_level)
    act = np.asarray(active, dtype=bool)
    return _relabel(agglomerate_edges(n, edges[:, 0].astype(np.int64), edges[:, 1].astype(np.int64),
                                      np.asarray(weights, dtype=np.float64), act, max_size))
