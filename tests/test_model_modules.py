"""Model building blocks against simple references: relative geometry, segment softmax, global
attention masking, encoders on partial histories, loss terms."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from simmf.model.attention import GlobalAttention, relative_features, segment_softmax
from simmf.model.encoders import EdgeHistoryEncoder, last_output, left_align
from simmf.model.losses import displacement_loss, heading_loss, signed_distance
from simmf.model.policy import EGO_FEATURES, GUIDE_FEATURES, ClosedLoopPolicy, gru_cell_update
from simmf.scene.frames import world_to_agent
from test_model_builders import V  # noqa: F401  (sets single-threaded torch for the model tests)


def test_relative_features_match_frame_transform() -> None:
    rng = np.random.default_rng(0)
    p_d, p_s = rng.normal(0, 10, (20, 2)), rng.normal(0, 10, (20, 2))
    th_d, th_s = rng.uniform(-np.pi, np.pi, 20), rng.uniform(-np.pi, np.pi, 20)
    v_d, v_s = rng.normal(0, 3, (20, 2)), rng.normal(0, 3, (20, 2))
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    f = relative_features(t(p_d), t(th_d), t(v_d), t(p_s), t(th_s), t(v_s), 10.0, 5.0).numpy()
    for i in range(20):
        rel = world_to_agent(p_s[i][None], p_d[i], th_d[i])[0]
        dv = world_to_agent((v_s[i] - v_d[i])[None], np.zeros(2), th_d[i])[0]
        want = [rel[0] / 10, rel[1] / 10, np.hypot(*rel) / 10, np.cos(th_s[i] - th_d[i]), np.sin(th_s[i] - th_d[i]),
                dv[0] / 5, dv[1] / 5]
        np.testing.assert_allclose(f[i], want, atol=1e-6)


def test_segment_softmax_matches_per_segment_softmax() -> None:
    g = torch.Generator().manual_seed(0)
    seg = torch.tensor([0, 0, 2, 2, 2, 4, 0])
    s = torch.randn(7, 3, generator=g) * 30  # large scores: the max-shift keeps it finite
    out = segment_softmax(s, seg, 6)
    for k in seg.unique():
        m = seg == k
        torch.testing.assert_close(out[m], torch.softmax(s[m], dim=0))
    assert torch.isfinite(out).all()


def test_global_attention_masks_and_zero_neighbours() -> None:
    torch.manual_seed(0)
    att = GlobalAttention((4, 4, 4), 3, 8, relative_values=True)
    a = 5
    feats = (torch.randn(a, 4), torch.randn(a, 4), torch.randn(a, 4))
    oh = torch.eye(3)[torch.tensor([0, 1, 2, 0, 1])]
    dst = torch.tensor([0, 0, 1])
    src = torch.tensor([1, 2, 0])
    rel = torch.randn(3, 7)
    out, w = att(feats, oh, rel, dst, src)
    assert out.shape == (a, 24)
    torch.testing.assert_close(out[:, :12], torch.cat(feats, -1))  # local features first
    assert (out[2:, 12:] == 0).all()  # agents 2..4 have no candidates: zeros, not NaN
    for wk in w:
        torch.testing.assert_close(wk[:2].sum(), torch.tensor(1.0))
        torch.testing.assert_close(wk[2], torch.tensor(1.0))
    # adding candidates for another agent does not change agent 0's global features
    out2, _ = att(feats, oh, torch.cat([rel, torch.randn(2, 7)]), torch.cat([dst, torch.tensor([3, 3])]),
                  torch.cat([src, torch.tensor([4, 0])]))
    torch.testing.assert_close(out2[:2], out[:2])


def test_suffix_rnn_equals_running_on_the_suffix_alone() -> None:
    torch.manual_seed(0)
    rnn = nn.LSTM(3, 5, batch_first=True)
    x = torch.randn(4, 6, 3)
    length = torch.tensor([6, 3, 1, 2])
    out = last_output(rnn, x, length)
    for r in range(4):
        ref, _ = rnn(x[r:r + 1, 6 - int(length[r]):])
        torch.testing.assert_close(out[r], ref[0, -1])
    assert torch.equal(left_align(x, length)[1, :3], x[1, 3:])


def test_edge_aggregate_mean_and_empty() -> None:
    enc = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    agg = EdgeHistoryEncoder.aggregate(enc, torch.tensor([0, 0, 2]), 4)
    torch.testing.assert_close(agg, torch.tensor([[2.0, 3.0], [0.0, 0.0], [5.0, 6.0], [0.0, 0.0]]))


def test_loss_terms_known_values() -> None:
    pred = torch.zeros(1, 2, 3, 2)
    pred[0, 1, :, 0] = 1.0
    target = torch.zeros(1, 3, 2)
    mask = torch.tensor([[True, True, False]])
    d = displacement_loss(pred, target, mask)
    torch.testing.assert_close(d, torch.tensor([[0.0, 1.0]]), atol=1e-4, rtol=0)
    ones = torch.ones(1, 3, dtype=torch.bool)
    hl = heading_loss(torch.tensor([[[3.1, -3.1, 0.0]]]), torch.tensor([[-3.1, 3.1, 0.0]]), ones)
    assert float(hl) < 0.1  # wrapped: 3.1 vs -3.1 differ by 0.083 rad, not 6.2
    size = torch.tensor([4.0, 2.0])
    p0, z = torch.zeros(2), torch.zeros(())
    # two cars side by side 3 m apart (widths 2 m): 1 m gap; nose to tail 5 m apart (lengths 4 m)
    torch.testing.assert_close(signed_distance(p0, z, size, torch.tensor([0.0, 3.0]), z, size), torch.tensor(1.0),
                               atol=1e-4, rtol=0)
    sd_line = signed_distance(p0, z, size, torch.tensor([5.0, 0.0]), z, size)
    assert 0.0 < float(sd_line) <= 1.0 + 1e-4  # disc cover is conservative (under-estimates the gap)
    assert float(signed_distance(p0, z, size, torch.tensor([1.0, 0.5]), z, size)) < 0


def test_gru_cell_update_from_precomputed_gates_is_nn_grucell() -> None:
    torch.manual_seed(0)
    cell = nn.GRUCell(11, 7)
    x, h = torch.randn(5, 11), torch.randn(5, 7)
    gates = torch.nn.functional.linear(x, cell.weight_ih, cell.bias_ih)
    torch.testing.assert_close(gru_cell_update(cell, gates, h), cell(x, h))


@pytest.mark.parametrize("static_context", [True, False])
def test_policy_step_with_segment_gates_equals_the_plain_grucell_and_per_row_heads(static_context: bool) -> None:
    """The fast policy step (fixed inputs' gates computed once per segment, each dynamics head on its own rows)
    against the reference: nn.GRUCell on the concatenated input, every head on every row, kept by dynamics id.
    Values and gradients agree; a head no row uses gets a zero gradient."""
    torch.manual_seed(0)
    k, hid, di, a, b, xd, pd = 4, 16, 8, 3, 2, 10, 9
    pol = ClosedLoopPolicy(xd, pd, k, hid, di, (12,), num_dynamics=2, guide_hidden=6, z_to_head=True,
                           static_context=static_context)
    rows = a * b
    h, ego = torch.randn(rows, hid), torch.randn(rows, EGO_FEATURES)
    z = torch.nn.functional.one_hot(torch.randint(0, k, (rows,)), k).float()
    ctx = torch.randn(a, hid)
    agent = torch.arange(a)[:, None].expand(-1, b).reshape(rows)
    pf, dst = torch.randn(7, pd), torch.tensor([0, 0, 1, 3, 4, 4, 5])
    guide = torch.randn(rows, GUIDE_FEATURES)

    def reference(dyn: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        inter = pol.interaction(h, pf, dst)
        static = [ctx[agent]] if static_context else []  # without static_context the GRU takes no ctx
        h2 = pol.gru(torch.cat([ego, z, inter, *static, guide], -1), h)
        inp = torch.cat([h2, ego, guide, z], -1)
        raw = pol.heads[0](inp)
        raw = torch.where((dyn == 1)[:, None], pol.heads[1](inp), raw)
        return raw, h2

    for dyn in (torch.tensor([0, 1, 1, 0, 1, 0]), torch.zeros(rows, dtype=torch.long)):
        grads = []
        for fast in (True, False):
            pol.zero_grad(set_to_none=True)
            if fast:
                raw, h2 = pol(h, ego, z, pol.static_input_gates(z, ctx, agent), pf, dst, dyn, guide)
            else:
                raw, h2 = reference(dyn)
            (raw.square().sum() + h2.sum()).backward()
            grads.append({n: p.grad.clone() for n, p in pol.named_parameters() if p.grad is not None})
            out = (raw.detach(), h2.detach())
            if fast:
                fast_out = out
        torch.testing.assert_close(fast_out[0], out[0], atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(fast_out[1], out[1], atol=1e-6, rtol=1e-5)
        assert grads[0].keys() == grads[1].keys()
        for n in grads[1]:
            torch.testing.assert_close(grads[0][n], grads[1][n], atol=1e-5, rtol=1e-4)
        if not bool((dyn == 1).any()):
            assert all(float(grads[0][n].abs().max()) == 0.0 for n in grads[0] if n.startswith("heads.1."))
