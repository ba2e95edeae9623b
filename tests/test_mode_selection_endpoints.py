"""Trajectory-space joint-mode selection (``latent.eval_selection: endpoints`` / ``medoids``): the
prior-weighted medoid first, then farthest points or greedy k-medoids, against a plain-Python reference;
known answers on a line; invalid hypotheses last; and the model's ``predict`` returns exactly those picks of
its decoded beam."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from simmf.model import SIMMF, build_clique_batch
from simmf.model.latent import select_by_endpoints
from test_model_builders import mixed_scene, tiny_config


def endpoint_reference(end: np.ndarray, clique_of: np.ndarray, score: np.ndarray, num: int,
                       rule: str = "endpoints") -> list[list[int]]:
    """Plain-Python medoid + farthest-point (``rule="endpoints"``) or greedy k-medoid (``"medoids"``) picks per
    clique (ties to the higher score, then lower index)."""
    out = []
    for c in range(score.shape[0]):
        members = np.nonzero(clique_of == c)[0]
        b = score.shape[1]

        def dist(i: int, j: int, members: np.ndarray = members) -> float:
            return float(np.mean([math.dist(end[a, i], end[a, j]) for a in members])) if len(members) else 0.0

        rank = sorted(range(b), key=lambda i: (-score[c, i], i))  # likelier first, stable
        valid = [i for i in rank if math.isfinite(score[c, i])]
        w = np.zeros(0)
        if valid:
            w = np.exp(np.array([score[c, i] for i in valid]) - max(score[c, i] for i in valid))
            w /= w.sum()
            expected = {i: sum(wj * dist(i, j) for wj, j in zip(w, valid, strict=True)) for i in valid}
            best = min(expected.values())
            picks = [next(i for i in valid if expected[i] <= best + 1e-5)]
        else:
            picks = [rank[0]]
        while len(picks) < min(num, b):
            left = [i for i in valid if i not in picks]
            if left and rule == "medoids":  # the expected distance of a valid one to its nearest pick, with i
                cost = {i: sum(wj * min(dist(j, p) for p in [*picks, i]) for wj, j in zip(w, valid, strict=True))
                        for i in left}
                low = min(cost.values())
                picks.append(next(i for i in left if cost[i] <= low + 1e-5))
            elif left:
                far = max(min(dist(i, p) for p in picks) for i in left)
                picks.append(next(i for i in left if min(dist(i, p) for p in picks) >= far - 1e-5))
            else:
                picks.append(next(i for i in rank if i not in picks))
        out.append(picks)
    return out


@pytest.mark.parametrize("rule", ["endpoints", "medoids"])
def test_endpoint_selection_matches_reference_on_random_cliques(rule: str) -> None:
    g = np.random.default_rng(0)
    for trial in range(20):
        c, b, num = int(g.integers(1, 5)), int(g.integers(1, 12)), int(g.integers(1, 8))
        clique_of = np.sort(g.integers(0, c, size=int(g.integers(c, 3 * c + 1))))
        clique_of[:c] = np.arange(c)  # every clique has an agent
        clique_of.sort()
        end = g.normal(scale=3.0, size=(clique_of.size, b, 2))
        score = g.normal(size=(c, b))
        score[g.random((c, b)) < 0.25] = -np.inf
        got = select_by_endpoints(torch.tensor(end), torch.tensor(clique_of), torch.tensor(score), num, rule)
        assert got.shape == (c, min(num, b)), trial
        assert got.tolist() == endpoint_reference(end, clique_of, score, num, rule), trial


def test_endpoint_selection_known_answer_on_a_line() -> None:
    # one agent, endpoints at x = 0, 1, 2, 10 m, uniform prior: expected distances 3.25, 2.75, 2.75, 6.75 ->
    # the medoid is x = 1 (tie with x = 2, same score: the lower index); then x = 10 (9 m away); then x = 0
    # and x = 2 are both 1 m from a pick: the tie goes to the lower index, x = 0; then x = 2
    end = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 0.0]]])
    score = torch.zeros((1, 4))
    assert select_by_endpoints(end, torch.tensor([0]), score, 4).tolist() == [[1, 3, 0, 2]]
    # an invalid x = 10 is picked last, after every valid one; with x = 2 likelier (weights 1, 1, e^0.5 over
    # x = 0, 1, 2) the medoid stays x = 1, and x = 2 wins the tie of the next pick (both others 1 m away)
    score = torch.tensor([[0.0, 0.0, 0.5, float("-inf")]])
    assert select_by_endpoints(end, torch.tensor([0]), score, 4).tolist() == [[1, 2, 0, 3]]
    # a prior that puts nearly all mass on x = 10 makes it the medoid
    score = torch.tensor([[0.0, 0.0, 0.0, 20.0]])
    assert select_by_endpoints(end, torch.tensor([0]), score, 2).tolist() == [[3, 0]]
    # a clique of two agents averages their distances: agent 2's spread decides where agent 1's ties
    end2 = torch.cat([end, torch.tensor([[[0.0, 0.0], [0.0, 0.0], [0.0, 8.0], [0.0, 0.0]]])], 0)
    picks = select_by_endpoints(end2, torch.tensor([0, 0]), torch.zeros((1, 4)), 2)
    # expected distances 2.625, 2.375, 4.79, 4.79: the medoid is hypothesis 1; hypotheses 2 and 3 are both
    # 4.5 m from it on average (agent 1: 1 and 9 m, agent 2: 8 and 0 m): the tie goes to the lower index
    assert picks.tolist() == [[1, 2]]


def test_medoid_selection_known_answer_on_a_line() -> None:
    # one agent, endpoints at x = 0, 0, 0, 4, 4, 20 m; the one at 20 m unlikely (weight e^-3 = 0.05 against 1).
    # Expected distance to the others: 9.0 / Z from x = 0, 12.8 / Z from x = 4 -> the medoid is hypothesis 0.
    end = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [4.0, 0.0], [4.0, 0.0], [20.0, 0.0]]])
    score = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, -3.0]])
    # farthest points go to the unlikely outlier (20 m away); k-medoids to x = 4, which lowers the expected
    # distance to the nearest pick from (8 + 20 * 0.05) / Z to 16 * 0.05 / Z (adding x = 20 only to 8 / Z)
    assert select_by_endpoints(end, torch.tensor([0]), score, 2, "endpoints").tolist() == [[0, 5]]
    assert select_by_endpoints(end, torch.tensor([0]), score, 2, "medoids").tolist() == [[0, 3]]
    # then the outlier: the only pick left that lowers the expected distance (duplicates add nothing)
    assert select_by_endpoints(end, torch.tensor([0]), score, 3, "medoids").tolist() == [[0, 3, 5]]
    # an invalid hypothesis is never picked before a valid one, even a duplicate
    score[0, 3] = float("-inf")
    assert select_by_endpoints(end, torch.tensor([0]), score, 6, "medoids").tolist()[0][:2] == [0, 4]
    assert select_by_endpoints(end, torch.tensor([0]), score, 6, "medoids").tolist()[0][-1] == 3


def test_endpoint_selection_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="num must be >= 1"):
        select_by_endpoints(torch.zeros((1, 3, 2)), torch.tensor([0]), torch.zeros((1, 3)), 0)
    with pytest.raises(ValueError, match=r"endpoints must be \[A, 3, 2\]"):
        select_by_endpoints(torch.zeros((1, 4, 2)), torch.tensor([0]), torch.zeros((1, 3)), 2)
    with pytest.raises(ValueError, match="rule must be one of"):
        select_by_endpoints(torch.zeros((1, 3, 2)), torch.tensor([0]), torch.zeros((1, 3)), 2, "nms")


@pytest.mark.parametrize(("preset", "rule"), [("simmf", "endpoints"), ("scept", "endpoints"), ("simmf", "medoids")])
def test_predict_with_endpoint_selection_returns_the_picks_of_its_beam(preset: str, rule: str) -> None:
    torch.manual_seed(0)
    m = SIMMF(tiny_config(preset)).eval().with_mode_selection(rule, 12)
    sc, lab = mixed_scene()
    b = build_clique_batch(sc, 7, lab, m.config)
    pr = m.predict(b, num_modes=4)
    with torch.no_grad():
        x, e = m.encode(b)
        dec = m._decode(b, x, e, 12, 0, train=False)  # the beam predict decodes (width = the pool)
    picks = select_by_endpoints(dec.traj[:, :, -1, :2], dec.clique_of, dec.score_p, 4, rule)
    mine = torch.gather(dec.traj[..., :2], 1, picks[dec.clique_of][:, :, None, None].expand(-1, -1, 8, 2))
    # the same picks, in pick order: agent-frame endpoints match up to the frame change (distances equal)
    got_end = pr.trajectories[:, :, -1] - pr.trajectories[:, :1, -1]
    ref_end = (mine[:, :, -1] - mine[:, :1, -1]).to(got_end.dtype)
    torch.testing.assert_close(got_end.norm(dim=-1), ref_end.norm(dim=-1), atol=1e-4, rtol=1e-4)
    valid = torch.isfinite(dec.score_p.gather(1, picks))[dec.clique_of]
    assert torch.equal(pr.mode_valid, valid)
    torch.testing.assert_close(pr.probabilities.sum(-1), torch.ones(pr.probabilities.shape[0],
                                                                     dtype=pr.probabilities.dtype))
