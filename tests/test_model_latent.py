"""Joint latents: enumerated tables against a brute-force product of potentials, Gibbs sampling against
the exact joint (statistical, fixed seed), beam selection against a plain-Python greedy reference."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest
import torch

from simmf.model.latent import (
    assignments,
    enumerate_log_potentials,
    first_occurrence,
    gibbs_sample,
    kl_categorical,
    restricted_log_probs,
    score_assignments,
    select_beam,
)


def brute_force(node: torch.Tensor, edge: torch.Tensor) -> torch.Tensor:
    """``log prod_i phi_i(z_i) prod_{i != j} phi_ij(z_i, z_j)`` for every assignment, in product order."""
    b, n, k = node.shape
    out = torch.zeros(b, k**n, dtype=node.dtype)
    for q, z in enumerate(itertools.product(range(k), repeat=n)):
        for bi in range(b):
            phi = 1.0
            for i in range(n):
                phi *= float(torch.exp(node[bi, i, z[i]]))
                for j in range(n):
                    if i != j:
                        phi *= float(torch.exp(edge[bi, i, j, z[i], z[j]]))
            out[bi, q] = np.log(phi)
    return out


def test_enumerated_table_equals_brute_force_product_and_normalises() -> None:
    g = torch.Generator().manual_seed(0)
    for n, k in [(1, 4), (2, 3), (3, 3), (4, 2)]:
        node = torch.randn(2, n, k, generator=g, dtype=torch.float64)
        edge = torch.randn(2, n, n, k, k, generator=g, dtype=torch.float64)
        table = enumerate_log_potentials(node, edge)
        torch.testing.assert_close(table, brute_force(node, edge))
        p = torch.softmax(table, -1)
        torch.testing.assert_close(p.sum(-1), torch.ones(2, dtype=torch.float64))
        # the product order: agent 0 is the most significant digit
        a = assignments(n, k)
        assert a.shape == (k**n, n) and a[1].tolist() == [0] * (n - 1) + [1]
        torch.testing.assert_close(score_assignments(node, edge, a[None].expand(2, -1, -1)), table)


def test_enumeration_ignores_the_diagonal() -> None:
    node = torch.zeros(1, 2, 2)
    edge = torch.zeros(1, 2, 2, 2, 2)
    edge[0, 0, 0] = 100.0  # a self-pair potential must not count
    assert torch.allclose(enumerate_log_potentials(node, edge), torch.zeros(1, 4))


def test_gibbs_empirical_joint_matches_exact_joint() -> None:
    g = torch.Generator().manual_seed(1234)
    n, k, chains = 3, 3, 20000
    node = 0.8 * torch.randn(2, n, k, generator=g)
    edge = 0.5 * torch.randn(2, n, n, k, k, generator=g)
    exact = torch.softmax(enumerate_log_potentials(node, edge), -1)
    z = gibbs_sample(node, edge, None, num_chains=chains, num_sweeps=30, generator=g)
    code = (z * torch.tensor([k * k, k, 1])).sum(-1)
    emp = torch.stack([torch.bincount(code[b], minlength=k**n) for b in range(2)]).float() / chains
    tv = 0.5 * (emp - exact).abs().sum(-1)
    # sampling noise alone gives TV ~ 0.01 for 27 states and 20k samples
    assert (tv < 0.03).all(), tv
    # the mode of the exact joint is the most frequent sample
    assert (emp.argmax(-1) == exact.argmax(-1)).all()


def test_gibbs_respects_padding_mask() -> None:
    g = torch.Generator().manual_seed(5)
    node = torch.randn(1, 3, 3, generator=g)
    edge = torch.randn(1, 3, 3, 3, 3, generator=g)
    mask = torch.tensor([[True, True, False]])
    z = gibbs_sample(node, edge, mask, num_chains=20000, num_sweeps=20, generator=g)
    assert (z[..., 2] == 0).all()
    exact = torch.softmax(enumerate_log_potentials(node[:, :2], edge[:, :2, :2]), -1)
    emp = torch.bincount((z[0, :, 0] * 3 + z[0, :, 1]), minlength=9).float() / 20000
    assert 0.5 * (emp - exact[0]).abs().sum() < 0.03


def test_restricted_support_and_duplicates() -> None:
    z = torch.tensor([[[0, 1], [1, 0], [0, 1], [1, 1]]])
    keep = first_occurrence(z)
    assert keep.tolist() == [[True, True, False, True]]
    lp = restricted_log_probs(torch.tensor([[0.0, 1.0, 0.0, 2.0]]), keep)
    assert torch.isinf(lp[0, 2]) and torch.isclose(lp.exp().sum(), torch.tensor(1.0))
    lq = restricted_log_probs(torch.tensor([[2.0, 1.0, 2.0, 0.0]]), keep)
    kl = kl_categorical(lq, lp)
    p, q = lp.exp()[0, [0, 1, 3]], lq.exp()[0, [0, 1, 3]]
    torch.testing.assert_close(kl[0], (q * (q.log() - p.log())).sum())


def greedy_reference(scores: list[float], seqs: list[tuple[int, ...]], width: int, h: int) -> list[int]:
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    order = [i for i in order if np.isfinite(scores[i])]
    taken: list[int] = []
    for _ in range(width):
        rest = [i for i in order if i not in taken]
        if not rest:
            break
        ok = [i for i in rest if all(sum(a != b for a, b in zip(seqs[i], seqs[j], strict=True)) >= h for j in taken)]
        taken.append(ok[0] if ok else rest[0])
    return taken


def test_select_beam_matches_greedy_reference() -> None:
    g = torch.Generator().manual_seed(7)
    for trial in range(6):
        groups, m, q, n, s = 3, 3, 9, 2, 2
        cand = torch.tensor(list(itertools.product(range(3), repeat=n)))[None, None].expand(groups, m, -1, -1)
        prefix = torch.randint(0, 3, (groups, m, s * n), generator=g)
        rank = torch.randn(groups, m * q, generator=g)
        if trial % 2:
            rank[:, ::4] = float("-inf")
        width, h = 5, 2 + trial % 2
        idx, ok = select_beam(rank, prefix, cand, width, h)
        for gi in range(groups):
            seqs = [tuple(prefix[gi, f // q].tolist() + cand[gi, f // q, f % q].tolist()) for f in range(m * q)]
            ref = greedy_reference(rank[gi].tolist(), seqs, width, h)
            got = [int(i) for i, o in zip(idx[gi], ok[gi], strict=True) if o]
            assert got == ref


def coverage_reference(rank: list[float], seqs: list[tuple[int, ...]], width: int, slots: int) -> list[int]:
    """Brute force: each pick is the valid candidate giving the most slots an own (per-step) sequence not
    seen in the picks so far; ties to the higher rank."""
    order = sorted((i for i in range(len(rank)) if rank[i] != float("-inf")), key=lambda i: -rank[i])
    own = {i: [seqs[i][j::slots] for j in range(slots)] for i in order}
    seen: list[set[tuple[int, ...]]] = [set() for _ in range(slots)]
    taken: list[int] = []
    for _ in range(width):
        rest = [i for i in order if i not in taken]
        if not rest:
            break
        best = max(rest, key=lambda i: (sum(own[i][j] not in seen[j] for j in range(slots)), -order.index(i)))
        taken.append(best)
        for j in range(slots):
            seen[j].add(own[best][j])
    return taken


def _random_candidates(g: torch.Generator, trial: int, groups: int, f: int, length: int) -> tuple[
        torch.Tensor, torch.Tensor, Callable[[torch.Tensor], torch.Tensor]]:
    """Random latent codes ``[groups, f, length]`` over 4 categories, random ranks (every 5th candidate
    masked with -inf on every third trial) and the code look-up ``seq_of`` that the selection rules take."""
    seqs_t = torch.randint(0, 4, (groups, f, length), generator=g)
    rank = torch.randn(groups, f, generator=g)
    if trial % 3 == 2:
        rank[:, ::5] = float("-inf")

    def seq_of(i: torch.Tensor) -> torch.Tensor:
        return torch.gather(seqs_t, 1, i[..., None].expand(-1, -1, seqs_t.shape[-1]))

    return seqs_t, rank, seq_of


def test_coverage_selection_matches_brute_force_and_covers_each_agent() -> None:
    from simmf.model.latent import select_beam_by

    g = torch.Generator().manual_seed(3)
    for trial in range(6):
        groups, f, steps, slots, width = 3, 40, 1 + trial % 2, 3, 6
        seqs_t, rank, seq_of = _random_candidates(g, trial, groups, f, steps * slots)

        idx, ok = select_beam_by(rank, seq_of, width, 2, rule="coverage", pool_size=f, slots=slots)
        for gi in range(groups):
            seqs = [tuple(seqs_t[gi, c].tolist()) for c in range(f)]
            got = [int(i) for i, o in zip(idx[gi], ok[gi], strict=True) if o]
            assert got == coverage_reference(rank[gi].tolist(), seqs, width, slots)
    # a near-uniform prior over a 3-agent clique with 4 categories: the Hamming rule's top 4 leave each agent
    # 2 of its categories; coverage gives every agent all 4
    cand = torch.tensor(list(itertools.product(range(4), repeat=3)))  # [64, 3]
    rank = -(cand.float() * torch.tensor([1.0, 1.01, 1.02])).sum(1)[None] * 1e-3  # tiny, agent-independent bias
    seqs_t = cand[None]

    def seq_of3(i: torch.Tensor) -> torch.Tensor:
        return seqs_t[0][i]

    for rule, distinct in (("hamming", 2), ("coverage", 4)):
        idx, ok = select_beam_by(rank, seq_of3, 4, 2, rule=rule, pool_size=64, slots=3)
        picked = cand[idx[0]]
        assert ok.all() and [len(set(picked[:, j].tolist())) for j in range(3)] == [distinct] * 3, (rule, picked)
    with pytest.raises(ValueError, match="rule"):
        select_beam_by(rank, seq_of3, 4, 2, rule="nms")


def prefix_reference(rank: list[float], seqs: list[tuple[int, ...]], width: int, slots: int) -> list[int]:
    """Brute force of the prefix rule: each pick maximises, lexicographically, the number of slots given a
    new own latent at step 0, then a new own prefix of steps 0..1, ...; ties to the higher rank."""
    order = sorted((i for i in range(len(rank)) if rank[i] != float("-inf")), key=lambda i: -rank[i])
    steps = len(seqs[0]) // slots
    own = {i: [seqs[i][j::slots] for j in range(slots)] for i in order}  # own[i][slot] = per-step latents
    seen: list[list[set[tuple[int, ...]]]] = [[set() for _ in range(slots)] for _ in range(steps)]
    taken: list[int] = []
    for _ in range(width):
        rest = [i for i in order if i not in taken]
        if not rest:
            break

        def key(i: int) -> tuple[int, ...]:
            return (*(sum(own[i][j][:s + 1] not in seen[s][j] for j in range(slots)) for s in range(steps)),
                    -order.index(i))

        best = max(rest, key=key)
        taken.append(best)
        for s in range(steps):
            for j in range(slots):
                seen[s][j].add(own[best][j][:s + 1])
    return taken


def test_prefix_selection_matches_brute_force_and_covers_the_first_step_first() -> None:
    from simmf.model.latent import select_beam_by

    g = torch.Generator().manual_seed(5)
    for trial in range(6):
        groups, f, steps, slots, width = 3, 40, 1 + trial % 3, 1 + trial % 2, 6
        seqs_t, rank, seq_of = _random_candidates(g, trial, groups, f, steps * slots)

        idx, ok = select_beam_by(rank, seq_of, width, 2, rule="prefix", pool_size=f, slots=slots)
        cov, _ = select_beam_by(rank, seq_of, width, 2, rule="coverage", pool_size=f, slots=slots)
        for gi in range(groups):
            seqs = [tuple(seqs_t[gi, c].tolist()) for c in range(f)]
            got = [int(i) for i, o in zip(idx[gi], ok[gi], strict=True) if o]
            assert got == prefix_reference(rank[gi].tolist(), seqs, width, slots)
        if steps == 1:  # one latent step: the prefix is the sequence
            assert torch.equal(idx, cov)
    # one agent, 2 latent steps, K = 4, ranks preferring first-step category 0: the 4 best sequences all
    # start with 0 and coverage takes them; the prefix rule gives the 4 picks the 4 first-step categories
    cand = torch.tensor(list(itertools.product(range(4), repeat=2)))  # [16, 2]: (step 0, step 1)
    rank = -(cand[:, 0].float() * 10 + cand[:, 1].float())[None]
    seqs_t = cand[None]

    def seq_of1(i: torch.Tensor) -> torch.Tensor:
        return seqs_t[0][i]

    for rule, first in (("coverage", {0}), ("prefix", {0, 1, 2, 3})):
        idx, ok = select_beam_by(rank, seq_of1, 4, 2, rule=rule, pool_size=16, slots=1)
        assert ok.all() and set(cand[idx[0], 0].tolist()) == first, (rule, cand[idx[0]])


def test_select_beam_diversity_and_padding() -> None:
    # four candidates, two pairs of near-duplicates: with min_hamming 2 the second pick skips the twin
    prefix = torch.zeros(1, 1, 0, dtype=torch.int64)
    cand = torch.tensor([[[[0, 0], [0, 1], [1, 1], [1, 0]]]])
    rank = torch.tensor([[4.0, 3.0, 2.0, 1.0]])
    idx, ok = select_beam(rank, prefix, cand, 2, 2)
    assert idx.tolist() == [[0, 2]] and ok.all()
    idx, ok = select_beam(rank, prefix, cand, 6, 2)  # more slots than candidates: padding is flagged
    assert ok.tolist() == [[True, True, True, True, False, False]]
    assert sorted(idx[0, :4].tolist()) == [0, 1, 2, 3] and idx[0, 4:].tolist() == [0, 0]
    g = torch.Generator().manual_seed(0)
    idx, ok = select_beam(rank, prefix, cand, 2, 2, num_random=2, generator=g)
    assert ok.all() and sorted(idx[0].tolist()) == [0, 1, 2, 3]


@pytest.mark.parametrize("hidden", [(64, 64), ()])
def test_potential_init_scale_scales_the_output_layers_only(hidden: tuple[int, ...]) -> None:
    """``potential_init_scale`` multiplies the potentials' output layers at initialisation (nothing else, no
    random draws), so the tables start further from uniform; 1 is the default initialisation exactly."""
    from simmf.model.latent import FactorPotentials

    def make(scale: float) -> FactorPotentials:
        torch.manual_seed(3)
        return FactorPotentials(10, 6, 8, 12, 6, hidden, scale)

    ref, one, big = make(1.0), make(1.0), make(10.0)
    outs = {id(m) for m in big.output_layers()}
    names_out = {n for n, m in big.named_modules() if id(m) in outs}
    for (name, p_ref), (_, p_one), (_, p_big) in zip(ref.named_parameters(), one.named_parameters(),
                                                     big.named_parameters(), strict=True):
        torch.testing.assert_close(p_one, p_ref, rtol=0, atol=0)
        scaled = name.rsplit(".", 1)[0] in names_out
        torch.testing.assert_close(p_big, p_ref * (10.0 if scaled else 1.0), rtol=0, atol=0)
    assert len(names_out) == (2 if hidden else 4)
    torch.manual_seed(0)
    xs, xd, ps, pd = torch.randn(5, 10), torch.randn(5, 3, 6), torch.randn(4, 8), torch.randn(4, 3, 12)

    def node_spread(m: FactorPotentials) -> float:
        node_pre, pair_pre = m.prepare(xs, ps)
        f, _ = m(node_pre, xd, pair_pre, pd)
        return float((f - f.mean(-1, keepdim=True)).abs().mean())

    assert node_spread(big) > 5 * node_spread(ref)  # log potentials about 10 times as far from uniform
