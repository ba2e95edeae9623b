"""Discrete joint latents over a clique: factor-graph potentials, exact enumeration, Gibbs sampling,
diversity-filtered beam selection.

At each latent step every agent ``i`` of a clique of ``n`` agents has a categorical ``z_i`` with ``K``
categories. The joint over the clique is a factor graph with node and ordered-pair potentials::

    log phi(z) = sum_i f_i(z_i) + sum_{i != j} g_ij(z_i, z_j),        p(z) = phi(z) / Z

* :func:`enumerate_log_potentials` builds the full table ``[..., K**n]`` by broadcasting (flattened
  in ``itertools.product(range(K), repeat=n)`` order: agent 0 is the most significant digit), used
  when ``K**n <= max_enumeration``. Tables are normalised with ``log_softmax`` (no clamping first).
* :func:`gibbs_sample` draws from the same distribution when the table is too large: parallel
  chains, systematic-scan sweeps over agents, each agent resampled from
  ``p(z_i | z_-i) ∝ exp(f_i(z_i) + sum_j g_ij(z_i, z_j) + g_ji(z_j, z_i))`` with the Gumbel-max trick.
  Distributions on a Gibbs clique are normalised over the distinct sampled assignments (the support
  the chains found), see :func:`restricted_log_probs`.
* :func:`select_beam` picks the next hypotheses of a beam search over latent steps: best total
  score first, skipping any candidate within Hamming distance ``< min_hamming`` (over the whole
  latent sequence) of an already picked one unless nothing else is left, optionally plus uniformly
  random extra candidates (training).

:class:`FactorPotentials` (the learned ``f`` and ``g``) has
``(Dn + 1) * Hp + (Hp + 1) * K + (De + 1) * Hp + (Hp + 1) * K**2`` parameters for one hidden layer of
width ``Hp``, node input width ``Dn`` and pair input width ``De``: 29,076 for the default prior
(``Dn = 260 = Dx + H``, ``De = 172 = De_edge + 2 H + 12``, ``Hp = 64``, ``K = 4``) and 41,364 for the
posterior (``Dn = 324``, ``De = 300``: plus the future encodings of the segment).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor, nn

NEG_INF = float("-inf")


# --------------------------------------------------------------------------------------------- tables
@functools.lru_cache(maxsize=64)
def _assignments_cpu(n: int, k: int) -> Tensor:
    if n == 0:
        return torch.zeros((1, 0), dtype=torch.int64)
    codes = torch.arange(k**n, dtype=torch.int64)
    powers = k ** torch.arange(n - 1, -1, -1, dtype=torch.int64)
    return (codes[:, None] // powers[None, :]) % k


def assignments(n: int, k: int, device: torch.device | None = None) -> Tensor:
    """All ``K**n`` joint assignments ``[K**n, n]`` (int64) in ``itertools.product`` order."""
    a = _assignments_cpu(n, k)
    return a if device is None or device.type == "cpu" else a.to(device)


def enumerate_log_potentials(node: Tensor, edge: Tensor) -> Tensor:
    """Unnormalised ``log phi`` for every joint assignment.

    ``node [..., n, K]``, ``edge [..., n, n, K, K]`` (``edge[..., i, j, a, b] = g_ij(a, b)``; the
    diagonal ``i == j`` is ignored) -> ``[..., K**n]`` in :func:`assignments` order.
    """
    *lead, n, k = node.shape
    table = node.new_zeros((*lead, *([k] * n)))
    nl = len(lead)
    for i in range(n):
        shape = [1] * n
        shape[i] = k
        table = table + node[..., i, :].reshape(*lead, *shape)
    for i in range(n):
        for j in range(i + 1, n):
            m = edge[..., i, j, :, :] + edge[..., j, i, :, :].transpose(-1, -2)  # [..., K(z_i), K(z_j)]
            shape = [1] * n
            shape[i] = k
            shape[j] = k
            table = table + m.reshape(*lead, *shape)
    return table.reshape(*lead, k**n) if nl or n else table.reshape(k**n)


def score_assignments(node: Tensor, edge: Tensor, z: Tensor) -> Tensor:
    """``log phi(z)`` of given assignments.

    ``node [B, n, K]``, ``edge [B, n, n, K, K]``, ``z [B, Q, n]`` (int64) -> ``[B, Q]``.
    """
    b, n, k = node.shape
    q = z.shape[1]
    bi = torch.arange(b, device=node.device)[:, None, None]
    ni = torch.arange(n, device=node.device)[None, None, :]
    node_term = node[bi, ni, z].sum(-1)  # [B, Q]
    if n < 2:
        return node_term
    up_i, up_j = torch.triu_indices(n, n, offset=1, device=node.device)
    ii = torch.cat([up_i, up_j])  # every ordered pair i != j
    jj = torch.cat([up_j, up_i])
    code = z[:, :, ii] * k + z[:, :, jj]  # [B, Q, P]
    e = edge.reshape(b, n * n, k * k)
    pair = (ii * n + jj)[None, None, :].expand(b, q, -1)
    edge_term = e[bi, pair, code].sum(-1)
    return node_term + edge_term


def restricted_log_probs(logphi: Tensor, keep: Tensor) -> Tensor:
    """Normalise ``logphi [..., Q]`` over the entries with ``keep [..., Q]`` (others -> -inf)."""
    masked = torch.where(keep, logphi, torch.full_like(logphi, NEG_INF))
    return masked - torch.logsumexp(masked, dim=-1, keepdim=True)


def first_occurrence(z: Tensor) -> Tensor:
    """``[..., Q]`` bool: whether assignment ``z[..., q, :]`` (``[..., Q, n]``) differs from every earlier one."""
    eq = (z[..., :, None, :] == z[..., None, :, :]).all(-1)  # [..., Q, Q]
    earlier = torch.tril(torch.ones(eq.shape[-1], eq.shape[-1], dtype=torch.bool, device=z.device), diagonal=-1)
    return ~(eq & earlier).any(-1)


def kl_categorical(log_q: Tensor, log_p: Tensor) -> Tensor:
    """``KL(q || p)`` over the last axis of normalised log tables (``-inf`` entries allowed)."""
    q = log_q.exp()
    diff = torch.where(q > 0, log_q - log_p, torch.zeros_like(log_q))
    return (q * diff).sum(-1).clamp_min(0.0)


# --------------------------------------------------------------------------------------------- Gibbs
def gibbs_sample(
    node: Tensor,
    edge: Tensor,
    mask: Tensor | None = None,
    num_chains: int = 64,
    num_sweeps: int = 8,
    generator: torch.Generator | None = None,
    init: Tensor | None = None,
) -> Tensor:
    """Gibbs samples of the factor graph (no gradient).

    ``node [B, n, K]``, ``edge [B, n, n, K, K]``, ``mask [B, n]`` (padded members are held at 0 and
    contribute nothing) -> ``z [B, num_chains, n]`` (int64), the chains' states after ``num_sweeps``
    systematic sweeps from a uniform random start (or ``init [B, num_chains, n]``).
    """
    with torch.no_grad():
        b, n, k = node.shape
        dev = node.device
        if mask is None:
            mask = torch.ones(b, n, dtype=torch.bool, device=dev)
        pm = (mask[:, :, None] & mask[:, None, :]).to(node.dtype)
        eye = torch.eye(n, dtype=node.dtype, device=dev)
        pm = pm * (1 - eye)
        # symmetrised pair term S[b, i, j, z_i, z_j] = g_ij(z_i, z_j) + g_ji(z_j, z_i)
        s = (edge + edge.transpose(1, 2).transpose(-1, -2)) * pm[..., None, None]
        s_t = s.transpose(-1, -2).contiguous()  # [B, i, j, z_j, z_i]
        nodem = node * mask[..., None].to(node.dtype)
        if init is None:
            z = torch.randint(0, k, (b, num_chains, n), device=dev, generator=generator)
        else:
            z = init.clone()
        z = torch.where(mask[:, None, :], z, torch.zeros_like(z))
        bi = torch.arange(b, device=dev)[:, None, None]
        ji = torch.arange(n, device=dev)[None, None, :]
        for _ in range(num_sweeps):
            for i in range(n):
                # logits [B, C, K] = f_i + sum_j S[b, i, j, :, z_j]
                pair = s_t[:, i][bi, ji, z]  # [B, C, n, K]
                logits = nodem[:, i, None, :] + pair.sum(2)
                u = torch.rand(logits.shape, device=dev, generator=generator, dtype=logits.dtype)
                gumbel = -torch.log(-torch.log(u.clamp(1e-12, 1.0 - 1e-7)))
                zi = torch.argmax(logits + gumbel, dim=-1)
                z[:, :, i] = torch.where(mask[:, i, None], zi, torch.zeros_like(zi))
        return z


# --------------------------------------------------------------------------------------------- beam
def select_beam(
    rank: Tensor,
    prefix: Tensor,
    cand: Tensor,
    width: int,
    min_hamming: int,
    num_random: int = 0,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """Pick ``width`` (+ ``num_random``) of the ``F = M * Q`` (parent, assignment) candidates per group
    (no gradient).

    ``rank [G, M * Q]`` total scores (``-inf``: invalid; flat index ``f = parent * Q + q``),
    ``prefix [G, M, D]`` the parents' latent sequences so far, ``cand [G, M, Q, n]`` the assignments;
    candidate ``f``'s full sequence is ``prefix[parent] ++ cand[parent, q]``. See :func:`select_beam_by`.
    """
    q = cand.shape[2]

    def seq_of(top_i: Tensor) -> Tensor:
        gi = torch.arange(rank.shape[0], device=rank.device)[:, None]
        par, qi = top_i // q, top_i % q
        return torch.cat([prefix[gi, par], cand[gi, par, qi]], -1)

    return select_beam_by(rank, seq_of, width, min_hamming, num_random, generator)


def candidate_pool(width: int, pool_size: int = 0) -> int:
    """How many best-ranked candidates a selection of ``width`` scans: ``max(3 width, width + 8)``, or
    ``pool_size`` when larger (``LatentConfig.eval_pool``)."""
    return max(3 * width, width + 8, pool_size)


#: Joint-mode selection rules of :func:`select_beam_by` (``LatentConfig.eval_selection``).
SELECTION_RULES: tuple[str, ...] = ("hamming", "coverage", "prefix")


def select_beam_by(
    rank: Tensor,
    seq_of: Callable[[Tensor], Tensor],
    width: int,
    min_hamming: int,
    num_random: int = 0,
    generator: torch.Generator | None = None,
    rule: str = "hamming",
    pool_size: int = 0,
    slots: int = 0,
) -> tuple[Tensor, Tensor]:
    """Pick ``width`` (+ ``num_random``) of ``F`` candidates per group (no gradient).

    ``rank [G, F]`` total scores (``-inf``: invalid); ``seq_of(index [G, P]) -> [G, P, D]`` gives the
    full latent sequences (over all latent steps so far) of candidates, so that they are only built
    for the best ``P = max(3 width, width + 8, pool_size)``. Greedy, by ``rule``:

    * ``"hamming"`` (ScePT's): repeatedly take the best-ranked remaining candidate whose Hamming distance
      to every taken one is ``>= min_hamming``; when none qualifies, the best remaining one;
    * ``"coverage"``: repeatedly take the remaining candidate that gives the most clique slots an own
      latent sequence that no taken candidate gave them (ties to the better rank). ``D`` must then be
      ``steps * slots`` (step-major, :meth:`SIMMF._candidate_seq`'s layout) with ``slots`` given. With a
      near-uniform prior the Hamming rule's top picks differ in one or two agents only, so each agent sees
      few of its own categories; coverage hands every agent a new one with each pick while it can.
    * ``"prefix"``: coverage of own latent *prefixes*, earliest latent step first: repeatedly take the
      candidate that gives the most slots a new own latent at the first step, then (as the tie-break) the
      most a new own prefix of the first two steps, and so on (ties to the better rank). With per-second
      latents the first step moves the endpoint most (``simmf diagnose-latents``' flip shifts), while two
      sequences that differ only late end close together; ``"coverage"`` counts them as new all the same.
      With one latent step it equals ``"coverage"``.

    Then ``num_random`` uniformly random remaining valid candidates.

    Returns ``(index [G, width + num_random]`` into ``F``, ``ok [G, width + num_random]`` bool); a slot
    without a valid candidate repeats the first pick with ``ok = False``.
    """
    if rule not in SELECTION_RULES:
        raise ValueError(f"select_beam_by: rule must be one of {list(SELECTION_RULES)}, got {rule!r}")
    with torch.no_grad():
        g, f = rank.shape
        pool = min(f, candidate_pool(width, pool_size))
        top_s, top_i = torch.topk(rank, pool, dim=1)
        top_seq = seq_of(top_i)  # [G, pool, D]
        if rule in ("coverage", "prefix"):
            picks, oks = _coverage_picks(top_seq, torch.isfinite(top_s), width, slots, prefix=rule == "prefix")
            return _finish_selection(rank, top_i, picks, oks, num_random, generator)
        d = top_seq.shape[-1]
        # pairwise Hamming distances in the pool via one-hot agreement counts: D - <onehot_a, onehot_b>
        kk = int(top_seq.max()) + 1 if top_seq.numel() else 1
        oh = torch.nn.functional.one_hot(top_seq, kk).reshape(g, pool, d * kk).to(torch.float32)
        ham_all = (d - torch.bmm(oh, oh.transpose(1, 2))).round().to(torch.int64).cpu().numpy()  # [G, pool, pool]
        # greedy diversity filter on the small pool, in numpy (dozens of tiny sequential steps)
        avail = np.isfinite(top_s.cpu().numpy())
        mind = np.full((g, pool), d + 1, dtype=np.int64)
        rows = np.arange(g)
        picks = np.zeros((g, width), dtype=np.int64)
        oks = np.zeros((g, width), dtype=bool)
        for w in range(width):
            elig = avail & (mind >= min_hamming)
            pick = np.where(elig.any(1), elig.argmax(1), avail.argmax(1))
            ok = avail[rows, pick]
            avail[rows, pick] &= ~ok
            mind = np.where(ok[:, None], np.minimum(mind, ham_all[rows, pick]), mind)
            picks[:, w] = pick
            oks[:, w] = ok
        return _finish_selection(rank, top_i, picks, oks, num_random, generator)


def _coverage_picks(top_seq: Tensor, valid: Tensor, width: int, slots: int,
                    prefix: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The ``"coverage"`` (``prefix`` False) or ``"prefix"`` rule of :func:`select_beam_by` on a rank-ordered
    pool: ``top_seq [G, P, S * n]`` (``n = slots``), ``valid [G, P]`` -> ``(picks [G, width]`` pool
    positions, ``ok [G, width])``."""
    g, p, d = top_seq.shape
    if slots <= 0 or d % slots:
        raise ValueError(f"coverage selection needs the clique slot count dividing the sequence length {d}, "
                         f"got slots={slots}")
    own = top_seq.reshape(g, p, d // slots, slots).cpu().numpy()  # [G, P, S, n]
    steps = own.shape[2]
    # fresh[..., s, :]: the candidate's own latents of steps 0..s at a slot differ from every pick's; the
    # coverage rule looks at the whole sequence only (s = S - 1), the prefix rule at every s, weighted so
    # that one more fresh slot at an earlier step outweighs any number at the later ones
    levels = range(steps) if prefix else range(steps - 1, steps)
    weight = np.array([(slots + 1) ** (steps - 1 - s) for s in levels], dtype=np.int64)
    avail = valid.cpu().numpy().copy()
    fresh = np.ones((g, p, len(weight), slots), dtype=bool)
    rows = np.arange(g)
    picks = np.zeros((g, width), dtype=np.int64)
    oks = np.zeros((g, width), dtype=bool)
    for w in range(width):
        gain = np.where(avail, (fresh.sum(-1) * weight).sum(-1), -1)  # [G, P]; rank-ordered: argmax = best tie
        pick = gain.argmax(1)
        ok = avail[rows, pick]
        avail[rows, pick] &= ~ok
        same = np.logical_and.accumulate(own == own[rows, pick][:, None], axis=2)  # [G, P, S, n] same prefix
        fresh &= ~(same[:, :, list(levels)] & ok[:, None, None, None])
        picks[:, w] = pick
        oks[:, w] = ok
    return picks, oks


def _finish_selection(rank: Tensor, top_i: Tensor, picks: np.ndarray, oks: np.ndarray, num_random: int,
                      generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
    """Pool positions -> candidate indices, then the ``num_random`` uniformly random extra candidates."""
    with torch.no_grad():
        g, f = rank.shape
        dev = rank.device
        idx = torch.gather(top_i, 1, torch.as_tensor(picks, device=dev))
        okt = torch.as_tensor(oks, device=dev)
        if num_random > 0:
            chosen = torch.zeros(g, f, dtype=torch.bool, device=dev)
            chosen.scatter_(1, idx, okt)
            keys = torch.rand(g, f, device=dev, generator=generator)
            keys = torch.where(torch.isfinite(rank) & ~chosen, keys, torch.full_like(keys, -1.0))
            r = min(num_random, f)
            rk, ri = torch.topk(keys, r, dim=1)
            idx = torch.cat([idx, ri], 1)
            okt = torch.cat([okt, rk >= 0], 1)
            if r < num_random:
                extra = num_random - r
                idx = torch.cat([idx, idx[:, :1].expand(-1, extra)], 1)
                okt = torch.cat([okt, torch.zeros(g, extra, dtype=torch.bool, device=dev)], 1)
        idx = torch.where(okt, idx, idx[:, :1].expand_as(idx))
        return idx, okt


#: The trajectory-space rules of the final joint-mode selection (``LatentConfig.eval_selection``), on top of
#: the latent-space rules of :data:`SELECTION_RULES` (which the beam then uses with ScePT's Hamming rule):
#: ``"endpoints"`` spreads the picks by farthest points, ``"medoids"`` by greedy prior-weighted k-medoids.
ENDPOINT_SELECTION = "endpoints"
MEDOID_SELECTION = "medoids"
ENDPOINT_RULES: tuple[str, ...] = (ENDPOINT_SELECTION, MEDOID_SELECTION)


def select_by_endpoints(endpoints: Tensor, clique_of: Tensor, score: Tensor, num: int,
                        rule: str = ENDPOINT_SELECTION) -> Tensor:
    """Selection of ``num`` joint modes per clique in trajectory space (no gradient).

    ``endpoints [A, B, 2]``: each agent's final position under each of its clique's ``B`` decoded hypotheses
    (m, in any frame fixed per agent: only distances between one agent's endpoints are used);
    ``clique_of [A]`` the clique of each agent; ``score [C, B]`` the hypotheses' log probabilities (``-inf``:
    invalid). The distance between two joint modes is the mean over the clique's agents of their endpoint
    distances. The first pick is the prior-weighted medoid: the valid hypothesis with the smallest expected
    distance to the others under their prior probabilities (renormalised over the valid ones). Each next pick,
    with ``rule`` ``"endpoints"``, is the valid hypothesis farthest (largest distance to its nearest pick) from
    those taken; with ``"medoids"`` it is the one that most lowers the expected distance from a hypothesis
    (drawn by the prior) to its nearest pick, i.e. greedy k-medoids of the pool, which is the expected min
    endpoint error of the picks if the pool were the future's distribution. Ties go to the more likely. With a
    near-uniform prior the most likely modes are an arbitrary subset; the medoid is the hypotheses' consensus,
    the farthest points cover where else the clique may end, the medoids where it ends most often.

    Returns indices ``[C, min(num, B)]`` into ``B`` in pick order; once a clique has no valid hypothesis
    left, its remaining slots hold invalid ones (score ``-inf``)."""
    if rule not in ENDPOINT_RULES:
        raise ValueError(f"select_by_endpoints: rule must be one of {ENDPOINT_RULES}, got {rule!r}")
    if num < 1:
        raise ValueError(f"select_by_endpoints: num must be >= 1, got {num}")
    c, b = score.shape
    if endpoints.shape[:2] != (clique_of.shape[0], b) or endpoints.shape[-1] != 2:
        raise ValueError(f"select_by_endpoints: endpoints must be [A, {b}, 2] for {clique_of.shape[0]} agents, "
                         f"got {tuple(endpoints.shape)}")
    with torch.no_grad():
        order = torch.argsort(score, dim=1, descending=True, stable=True)  # rank order: argmax ties -> likelier
        end = torch.gather(endpoints.to(torch.float32), 1, order[clique_of][..., None].expand(-1, -1, 2))
        dist = torch.zeros((c, b, b), dtype=end.dtype, device=end.device)
        dist.index_add_(0, clique_of, torch.cdist(end, end))  # [C, B, B] summed over each clique's agents
        size = torch.bincount(clique_of, minlength=c).clamp(min=1).to(end.dtype)
        dist /= size[:, None, None]
        valid = torch.isfinite(score.gather(1, order))
        rows = torch.arange(c, device=score.device)
        n = min(num, b)
        # [C, B] prior over the valid ones (-inf scores give 0; a clique without any gives NaN -> 0)
        prior = torch.softmax(score.gather(1, order), dim=1).nan_to_num(0.0)
        expected = (dist * prior[:, None, :].to(dist.dtype)).sum(-1)  # [C, B] expected distance to the others
        first = torch.where(valid, expected, torch.full_like(expected, float("inf"))).argmin(1)  # ties: likelier
        picks = torch.zeros((c, n), dtype=torch.int64, device=score.device)
        picks[:, 0] = first
        free = torch.ones((c, b), dtype=torch.bool, device=score.device)
        free[rows, first] = False
        nearest = dist[rows, first].clone()  # [C, B] distance of each hypothesis to its nearest pick
        w_prior = prior[:, None, :].to(dist.dtype)
        for w in range(1, n):
            if rule == MEDOID_SELECTION:  # [C, B] expected distance to the nearest pick after adding each one
                cost = (torch.minimum(dist, nearest[:, None, :]) * w_prior).sum(-1)
                # valid free ones by cost; then free invalid ones so that the slot stays invalid; used ones last
                key = -torch.where(free & valid, cost, torch.where(free, 1e30, float("inf")))
            else:  # valid free ones by distance (>= 0); then free invalid ones (-1); used ones last
                key = torch.where(free & valid, nearest, torch.where(free, -1.0, -2.0))
            pick = key.argmax(1)
            picks[:, w] = pick
            free[rows, pick] = False
            nearest = torch.minimum(nearest, dist[rows, pick])
        return order.gather(1, picks)


# --------------------------------------------------------------------------------------------- potentials
def mlp(sizes: list[int], dropout: float = 0.0) -> nn.Module:
    """``Linear -> ReLU (-> Dropout) -> ... -> Linear`` with every layer registered (identity for one size)."""
    if len(sizes) < 2:
        return nn.Identity()
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes[:-1]):
        layers += [nn.Linear(a, b), nn.ReLU()]
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    return nn.Sequential(*layers)


class FactorPotentials(nn.Module):
    """Learned node and ordered-pair log potentials for one latent step.

    Node potentials ``f [A, M, K]`` come from an MLP on ``[static_i, dynamic_i]`` and pair potentials
    ``g [E, M, K, K]`` from an MLP on ``[static_ij, dynamic_ij]``: the static part (encodings) is the same
    for every hypothesis and latent step, the dynamic part (decoder state, current relative state,
    future encoding) changes. The first layer is split accordingly, ``W [s, d] = W_s s + W_d d``
    (identical to one Linear on the concatenation), so that ``W_s s`` is computed once per batch by
    :meth:`prepare`.
    """

    def __init__(self, node_static: int, node_dynamic: int, pair_static: int, pair_dynamic: int,
                 num_categories: int, hidden: tuple[int, ...], init_scale: float = 1.0,
                 frozen_middle: bool = False) -> None:
        super().__init__()
        self.k = num_categories
        k = num_categories
        first_n = hidden[0] if hidden else k
        first_p = hidden[0] if hidden else k * k
        self.node_s = nn.Linear(node_static, first_n)
        self.node_d = nn.Linear(node_dynamic, first_n, bias=False)
        self.pair_s = nn.Linear(pair_static, first_p)
        self.pair_d = nn.Linear(pair_dynamic, first_p, bias=False)
        self.node_tail: nn.Module = nn.Sequential(nn.ReLU(), mlp([*hidden, k])) if hidden else nn.Identity()
        self.pair_tail: nn.Module = nn.Sequential(nn.ReLU(), mlp([*hidden, k * k])) if hidden else nn.Identity()
        if init_scale != 1.0:  # LatentConfig.potential_init_scale: start the tables further from uniform
            with torch.no_grad():
                for out in self.output_layers():
                    out.weight.mul_(init_scale)
                    if out.bias is not None:
                        out.bias.mul_(init_scale)
        if frozen_middle:  # LatentConfig.potential_frozen_middle: ScePT's untrained simplelinear middle layers
            for layer in self.middle_layers():
                layer.requires_grad_(False)

    def output_layers(self) -> list[nn.Linear]:
        """The Linear layers that produce the node and pair potentials: each tail's last one (both first-layer
        halves when there are no hidden layers)."""
        out: list[nn.Linear] = []
        for tail, first in ((self.node_tail, (self.node_s, self.node_d)), (self.pair_tail, (self.pair_s, self.pair_d))):
            found = [m for m in tail.modules() if isinstance(m, nn.Linear)]
            out.extend(found[-1:] if found else first)
        return out

    def middle_layers(self) -> list[nn.Linear]:
        """The hidden-to-hidden Linear layers of the node and pair MLPs: every tail layer but the last (the
        first layer is the split ``node_s``/``node_d``, ``pair_s``/``pair_d``)."""
        return [m for tail in (self.node_tail, self.pair_tail)
                for m in [m for m in tail.modules() if isinstance(m, nn.Linear)][:-1]]

    def prepare(self, node_static: Tensor, pair_static: Tensor) -> tuple[Tensor, Tensor]:
        """First-layer static terms: ``[A, Ds] -> [A, H]`` and ``[E, Ps] -> [E, H]``."""
        return self.node_s(node_static), self.pair_s(pair_static)

    def forward(self, node_pre: Tensor, node_dynamic: Tensor, pair_pre: Tensor, pair_dynamic: Tensor) -> tuple[
            Tensor, Tensor]:
        """``node_pre [A, H]`` (from :meth:`prepare`), ``node_dynamic [A, M, Dd]``, ``pair_pre [E, H]``,
        ``pair_dynamic [E, M, Pd]`` -> ``f [A, M, K]``, ``g [E, M, K, K]``."""
        f = self.node_tail(node_pre[:, None] + self.node_d(node_dynamic))
        g = self.pair_tail(pair_pre[:, None] + self.pair_d(pair_dynamic))
        return f, g.reshape(*g.shape[:-1], self.k, self.k)
