"""ScePT's components as switches of the shared model: the guide GRU (z-dependent reference waypoints),
CVaR-weighted matching, the tracking loss, Frobenius matching, KL direction / reduction, free bits."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
import torch
from torch import Tensor

from simmf.model import SIMMF, build_clique_batch
from simmf.model import losses as L
from simmf.model.latent import enumerate_log_potentials
from test_model_builders import mixed_scene, tiny_config


def _cvar_reference(prob: list[float], loss: list[float], gamma: float) -> list[float]:
    """The definition, one mode at a time: ascending loss, each mode min(p / gamma, mass left)."""
    w = [0.0] * len(prob)
    left = 1.0
    for k in sorted(range(len(prob)), key=lambda i: loss[i]):
        w[k] = min(prob[k] / gamma, left)
        left -= w[k]
    return w


@pytest.mark.parametrize("gamma", [1.0, 0.7, 0.3, 0.05])
def test_cvar_weights_equal_their_definition(gamma: float) -> None:
    rng = np.random.default_rng(3)
    prob = rng.dirichlet(np.ones(6), size=5)
    loss = rng.uniform(0, 4, size=(5, 6))
    got = L.cvar_weights(torch.tensor(prob), torch.tensor(loss), gamma).numpy()
    want = np.array([_cvar_reference(list(p), list(lo), gamma) for p, lo in zip(prob, loss, strict=True)])
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(got.sum(-1), 1.0, atol=1e-12)
    if gamma == 1.0:
        np.testing.assert_allclose(got, prob, atol=1e-12)


def test_cvar_small_gamma_is_winner_takes_all_and_invalid_modes_get_nothing() -> None:
    prob = torch.tensor([[0.5, 0.3, 0.2, 0.0]])
    loss = torch.tensor([[3.0, 1.0, 2.0, 0.1]])  # the invalid (p = 0) mode has the lowest loss
    w = L.cvar_weights(prob, loss, 0.01)
    torch.testing.assert_close(w, torch.tensor([[0.0, 1.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="gamma"):
        L.cvar_weights(prob, loss, 0.0)


@pytest.mark.parametrize("gamma", [0.05, 0.3, 0.8])
def test_agent_scope_cvar_is_each_agents_own_reweighting_of_its_clique_modes(gamma: float) -> None:
    """ScePT's calc_traj_matching: every agent re-weights its clique's joint-mode posterior by its own
    loss; from gamma >= cvar_argmax_from only the most probable mode keeps the gradient."""
    rng = np.random.default_rng(5)
    c, b = 3, 5
    clique_of = torch.tensor([0, 0, 1, 2, 2, 2])
    score = torch.tensor(rng.normal(size=(c, b)), requires_grad=True)
    valid = torch.ones(c, b, dtype=torch.bool)
    valid[1, 3:] = False
    w = torch.where(valid, torch.softmax(score.masked_fill(~valid, -1e9), -1), torch.zeros(c, b))
    per_mode = torch.tensor(rng.uniform(0, 3, size=(6, b)), requires_grad=True)
    has_fut = torch.tensor([True, True, True, True, False, True])
    m = SIMMF(tiny_config("scept"))
    got = m._agent_cvar_matching(w, per_mode, valid, score, clique_of, has_fut, gamma)
    want = 0.0
    for a in range(6):
        if not has_fut[a]:
            continue
        k = int(clique_of[a])
        ok = [j for j in range(b) if valid[k, j]]
        wd, ld = w.detach(), per_mode.detach()
        wr = _cvar_reference([float(wd[k, j]) for j in ok], [float(ld[a, j]) for j in ok], gamma)
        want += sum(wi * float(ld[a, j]) for wi, j in zip(wr, ok, strict=True))
    assert float(got.detach()) == pytest.approx(want, rel=1e-9)
    got.backward()
    assert per_mode.grad is not None
    if gamma >= m.config.loss.cvar_argmax_from:  # only each clique's argmax-posterior mode is fitted
        top = score.detach().argmax(-1)[clique_of]
        off = torch.ones_like(per_mode, dtype=torch.bool).scatter(1, top[:, None], False)
        assert float(per_mode.grad[off].abs().max()) == 0.0
    assert float(per_mode.grad[4].abs().max()) == 0.0  # no future, no gradient


def test_tracking_loss_is_zero_exactly_when_the_rollout_follows_the_guide() -> None:
    ref = torch.randn(3, 4, 5, 2, dtype=torch.float64)
    valid = torch.ones(3, 4, dtype=torch.bool)
    assert float(L.tracking_loss(ref.clone(), ref, valid)) == 0.0
    off = ref.clone()
    off[0, 1, 2] += torch.tensor([3.0, 4.0], dtype=torch.float64)  # 5 m off at one step of one mode
    assert float(L.tracking_loss(off, ref, valid)) == pytest.approx(5.0 / 5 / 4 / 3)
    valid[0, 1] = False  # an invalid mode does not count
    assert float(L.tracking_loss(off, ref, valid)) == 0.0


def test_scept_tracking_is_the_per_type_norm_over_agents_of_each_read_gap() -> None:
    """ScePT's policy adds ||rollout_s - guide_s||_F over the type's agents / N_type for every step it reads
    (all but the last); a brute-force sum over agents, steps and types."""
    rng = np.random.default_rng(2)
    traj = torch.tensor(rng.normal(size=(5, 4, 2)))
    ref = torch.tensor(rng.normal(size=(5, 4, 2)))
    types = torch.tensor([0, 1, 0, 0, 1])
    assert float(L.scept_tracking_loss(ref.clone(), ref, types)) == 0.0
    want = 0.0
    for ty in (0, 1):
        rows = [a for a in range(5) if int(types[a]) == ty]
        for s in range(3):  # the last step's gap is never read
            sq = sum(float(((traj[a, s] - ref[a, s]) ** 2).sum()) for a in rows)
            want += sq ** 0.5 / len(rows)
    assert float(L.scept_tracking_loss(traj, ref, types)) == pytest.approx(want, rel=1e-12)
    moved = traj.clone()
    moved[:, -1] += 10.0
    assert float(L.scept_tracking_loss(moved, ref, types)) == pytest.approx(want, rel=1e-12)


def test_scept_tracking_form_takes_the_last_decoded_column_only() -> None:
    m = SIMMF(tiny_config("scept", **{"loss.tracking_form": "scept"})).eval()  # eval: no dropout draws
    b = _batch(m)
    la = m.config.latent
    torch.manual_seed(0)
    x, e = m.encode(b)  # type: ignore[arg-type]
    dec = m._decode(b, x, e, la.train_modes, la.train_random_modes, train=True)  # type: ignore[arg-type]
    assert dec.ref is not None and dec.traj.shape[1] >= 2
    types = m.type_index[b.types[dec.targets]]  # type: ignore[attr-defined]
    want = L.scept_tracking_loss(dec.traj[:, -1, :, :2], dec.ref[:, -1], types)
    torch.manual_seed(0)
    out = m.loss(b)  # type: ignore[arg-type]
    assert float(want.detach()) > 0
    torch.testing.assert_close(out["tracking"], want)
    other = L.scept_tracking_loss(dec.traj[:, 0, :, :2], dec.ref[:, 0], types)
    assert abs(float(other.detach()) - float(want.detach())) > 1e-6  # another column would give another value


def test_log_potential_clamp_floors_the_unnormalised_joint_table() -> None:
    """With ``latent.log_potential_clamp`` the joint tables are log_softmax(max(table, floor)): no joint
    assignment falls below floor - logsumexp, and with a floor above every entry the table is uniform."""
    torch.manual_seed(0)
    node = torch.randn(3, 1, 2, 4) * 20
    edge = torch.randn(3, 1, 2, 2, 4, 4) * 20
    raw = torch.log_softmax(enumerate_log_potentials(node, edge), -1)
    outs = {}
    for floor in (None, -9.0, 1e6):
        m = SIMMF(tiny_config("scept", **{"latent.log_potential_clamp": floor}))
        lp, _, _, _ = m._group_tables(torch.arange(3), 2, True, (node, edge), None, None, torch.zeros(3, 2))
        outs[floor] = lp
    torch.testing.assert_close(outs[None], raw)
    table = enumerate_log_potentials(node, edge)
    torch.testing.assert_close(outs[-9.0], torch.log_softmax(table.clamp(min=-9.0), -1))
    assert float((outs[-9.0] - raw).abs().max()) > 1e-3  # the floor binds on these tables
    torch.testing.assert_close(outs[1e6], torch.full_like(raw, -np.log(16)))


def test_frobenius_norm_is_the_masked_error_norm() -> None:
    pred = torch.zeros(1, 1, 3, 2)
    target = torch.tensor([[[3.0, 4.0], [0.0, 12.0], [100.0, 0.0]]])
    mask = torch.tensor([[True, True, False]])
    assert float(L.frobenius_loss(pred, target, mask)) == pytest.approx(13.0, abs=1e-4)


def _batch(m: SIMMF) -> object:
    sc, lab = mixed_scene()
    return build_clique_batch(sc, 7, lab, m.config)


def test_guide_waypoints_change_with_the_latent() -> None:
    torch.manual_seed(0)
    m = SIMMF(tiny_config("scept")).eval()
    assert m.policy.guided
    b = _batch(m)
    x, _ = m.encode(b)  # type: ignore[arg-type]
    t = b.target_index  # type: ignore[attr-defined]
    ctx = torch.relu(m.policy.ctx(x[t]))
    k = m.config.latent.num_categories
    z_a = torch.arange(k)[None].expand(t.numel(), -1)  # hypothesis j holds category j
    rows, table = m._guide_segment(m._guide_start(x[t], b.hist[t, -1, 3:5], k), z_a, ctx, 8)  # type: ignore[attr-defined]
    assert table.shape == (t.numel(), k, 8, 2) and rows.g is not None and rows.g.shape[0] == t.numel() * k
    table = table.detach()
    for i, j in itertools.combinations(range(k), 2):  # every pair of categories differs
        assert float((table[:, i] - table[:, j]).abs().max()) > 1e-4


@pytest.mark.parametrize(("preset", "h0_latent", "output"),
                         [(p, h, "position") for p, h in itertools.product(["simmf", "scept"], [False, True])]
                         + [("simmf", True, "velocity_residual"), ("scept", False, "velocity_residual")])
def test_shared_guide_rows_equal_the_guide_run_on_every_hypothesis(preset: str, h0_latent: bool, output: str) -> None:
    """The decoder runs the guide once per distinct (agent, own latent prefix); the reference runs it on every
    (agent, hypothesis) row with that hypothesis' own latents (with ``guide_h0_latent``, from ``g_0`` of
    ``[x, one-hot z_0]``), and turns its outputs into waypoints (``velocity_residual``: integrated velocity
    offsets from the current velocity). The waypoints are the same."""
    torch.manual_seed(0)
    m = SIMMF(tiny_config(preset, **{"policy.guide_h0_latent": h0_latent, "policy.guide_output": output})).eval()
    b = _batch(m)
    x_all, e = m.encode(b)  # type: ignore[arg-type]
    with torch.no_grad():
        dec = m._decode(b, x_all, e, 6, 2, train=True)  # type: ignore[arg-type]
        tg = m._targets(b, x_all, e)  # type: ignore[arg-type]
        ctx = torch.relu(m.policy.ctx(tg.x))
        at, nb = dec.traj.shape[:2]
        own = dec.zseq[dec.clique_of, :, :, dec.slot_of]  # [A_t, B, S]
        k, seg_len, t_len = m.config.latent.num_categories, m.config.steps_per_latent, m.config.time.horizon_steps
        x_rows = tg.x[:, None].expand(-1, nb, -1).reshape(at * nb, -1)
        if h0_latent:  # the reference g_0: tanh(Linear([x, one-hot z_0])) on every (agent, hypothesis) row
            z0 = torch.nn.functional.one_hot(own[:, :, 0].reshape(-1), k).to(x_rows.dtype)
            g = torch.tanh(m.policy.guide_h0(torch.cat([x_rows, z0], -1)))
        else:
            g = torch.tanh(m.policy.guide_h0(x_rows))
        c = ctx[:, None].expand(-1, nb, -1).reshape(at * nb, -1)
        want = []
        v0 = tg.s0[:, None, 3:5].expand(-1, nb, -1).reshape(at * nb, 2)
        wp = torch.zeros_like(v0)
        for step in range(t_len):
            zoh = torch.nn.functional.one_hot(own[:, :, step // seg_len].reshape(-1), k).to(c.dtype)
            g = m.policy.guide_gru(torch.cat([c, zoh], -1), g)  # the reference: nn.GRUCell on [ctx, one-hot z]
            if output == "position":
                wp = m.policy.guide_out(g) * m.pos_scale
            else:
                wp = wp + (v0 + m.policy.guide_out(g) * m.vel_scale) * m.config.time.dt
            want.append(wp.reshape(at, nb, 2))
    assert dec.ref is not None
    torch.testing.assert_close(dec.ref, torch.stack(want, 2), atol=1e-5, rtol=1e-5)
    distinct = {(a, int(own[a, j, 0])) for a in range(at) for j in range(nb)}
    with torch.no_grad():
        rows, _ = m._guide_segment(m._guide_start(tg.x, tg.s0[:, 3:5], nb), own[:, :, 0], ctx, 1)
    assert rows.g is not None and rows.g.shape[0] == len(distinct) < at * nb  # one row per (agent, first latent)
    if h0_latent:  # g_0 itself depends on the latent: two categories of one agent start apart
        with torch.no_grad():
            g0 = m.policy.guide_initial_state(tg.x[:1].expand(2, -1), torch.eye(k)[:2])
        assert float((g0[0] - g0[1]).abs().max()) > 1e-4
        with pytest.raises(ValueError, match="z_onehot"):
            m.policy.guide_initial_state(tg.x)


def test_velocity_residual_guide_starts_as_constant_velocity() -> None:
    """With ``guide_output: velocity_residual`` and the output layer at zero the guide's waypoints are the
    constant-velocity path from the current state, ``w_t = (t + 1) dt v_0``, whatever the latent; the
    ``position`` guide's are then all at the origin."""
    for output in ("velocity_residual", "position"):
        torch.manual_seed(0)
        m = SIMMF(tiny_config("scept", **{"policy.guide_output": output})).eval()
        torch.nn.init.zeros_(m.policy.guide_out.weight)
        torch.nn.init.zeros_(m.policy.guide_out.bias)
        b = _batch(m)
        with torch.no_grad():
            x_all, e = m.encode(b)  # type: ignore[arg-type]
            dec = m._decode(b, x_all, e, 4, 0, train=False)  # type: ignore[arg-type]
            tg = m._targets(b, x_all, e)  # type: ignore[arg-type]
        assert dec.ref is not None
        t_len, dt = m.config.time.horizon_steps, m.config.time.dt
        steps = torch.arange(1, t_len + 1, dtype=dec.ref.dtype) * dt
        want = tg.s0[:, None, None, 3:5] * steps[None, None, :, None] if output == "velocity_residual" else 0.0
        torch.testing.assert_close(dec.ref, torch.zeros_like(dec.ref) + want, atol=1e-5, rtol=1e-5)
        assert float(tg.s0[:, 3:5].abs().max()) > 0.1  # the agents move, so the two outputs differ


def test_one_latent_step_changes_only_the_steps_it_governs() -> None:
    """simmf (temporal latents): flipping agent 0's latent at step s changes its rollout from segment s on
    (interaction included); the steps before s are unchanged, and a flip of another clique changes nothing."""
    torch.manual_seed(0)
    m = SIMMF(tiny_config("simmf")).eval()
    b = _batch(m)
    c, nmax = b.num_cliques, int(b.members.shape[1])  # type: ignore[attr-defined]
    n, seg_len = m.config.num_latent_steps, m.config.steps_per_latent
    base_z = torch.zeros((c, 1, n, nmax), dtype=torch.int64)
    base = m.rollout_latents(b, base_z)  # type: ignore[arg-type]
    assert base.shape[:3] == (b.target_index.numel(), 1, m.config.time.horizon_steps)  # type: ignore[attr-defined]
    clique_of = b.agent_clique[b.target_index]  # type: ignore[attr-defined]
    slot_of = b.agent_slot[b.target_index]  # type: ignore[attr-defined]
    agent = 0
    for s in range(n):
        z = base_z.clone()
        z[clique_of[agent], 0, s, slot_of[agent]] = 1
        flipped = m.rollout_latents(b, z)  # type: ignore[arg-type]
        before, after = slice(0, s * seg_len), slice(s * seg_len, (s + 1) * seg_len)
        torch.testing.assert_close(flipped[:, :, before], base[:, :, before])
        assert float((flipped[agent, 0, after, :2] - base[agent, 0, after, :2]).abs().max()) > 1e-4
        other = clique_of != clique_of[agent]
        torch.testing.assert_close(flipped[other], base[other])


def test_scept_loss_reports_tracking_of_its_own_guide_and_kl_switches() -> None:
    torch.manual_seed(0)
    m = SIMMF(tiny_config("scept")).train()
    b = _batch(m)
    torch.manual_seed(1)
    out = m.loss(b, step=0)  # type: ignore[arg-type]
    assert float(out["tracking"]) > 0 and torch.isfinite(out["total"])
    torch.manual_seed(1)
    dec = m._decode(b, *m.encode(b), m.config.latent.train_modes, m.config.latent.train_random_modes,  # type: ignore
                    train=True)
    assert dec.ref is not None and dec.ref.shape == dec.traj[..., :2].shape
    # ScePT's KL(p || q) summed over cliques vs KL(q || p) averaged: different numbers, both >= 0
    m2 = SIMMF(tiny_config("scept", **{"latent.kl_direction": "q_p", "latent.kl_reduction": "mean"})).train()
    m2.load_state_dict(m.state_dict())
    torch.manual_seed(1)
    out2 = m2.loss(b, step=0)  # type: ignore[arg-type]
    assert float(out["kl"]) >= 0 and float(out2["kl"]) >= 0
    assert abs(float(out["kl"]) - float(out2["kl"])) > 1e-9


def _simmf_losses_with(switch: dict[str, object], seed: int) -> tuple[SIMMF, Any, dict[str, Tensor], dict[str, Tensor]]:
    """The tiny simmf and a copy of it (same weights) with ``switch`` applied: (model, batch, loss of the model,
    loss of the copy), both at a late step (full KL weight) under the same random ``seed``."""
    torch.manual_seed(0)
    base = SIMMF(tiny_config("simmf")).train()
    other = SIMMF(tiny_config("simmf", **switch)).train()
    other.load_state_dict(base.state_dict())
    b = _batch(base)
    out = []
    for m in (base, other):
        torch.manual_seed(seed)
        out.append(m.loss(b, step=10_000))  # type: ignore[arg-type]
    return base, b, out[0], out[1]


def test_free_bits_floor_the_kl_term_only() -> None:
    _, _, o1, o2 = _simmf_losses_with({"latent.free_bits_nats": 5.0}, seed=2)
    torch.testing.assert_close(o1["kl"], o2["kl"])  # the reported KL is the raw one
    assert float(o2["total"]) > float(o1["total"])  # 5 nats per latent step is far above the KL here


def test_kl_step_mean_divides_the_kl_term_by_the_number_of_latent_steps() -> None:
    base, b, o1, o2 = _simmf_losses_with({"latent.kl_step_reduction": "mean"}, seed=3)
    s_lat = base.config.num_latent_steps
    assert s_lat > 1  # the tiny simmf has several latent steps, else sum == mean trivially
    torch.testing.assert_close(o1["kl"], o2["kl"])  # the reported KL stays the per-clique sum
    assert float(o1["kl"]) > 0
    assert base.config.latent.free_bits_nats == 0  # the KL term is then the raw KL, reduced over cliques
    kl_term = o1["kl"] * (b.num_cliques if base.config.latent.kl_reduction == "sum" else 1)
    expected = o1["total"] - o1["kl_weight"] * kl_term * (1.0 - 1.0 / s_lat)
    torch.testing.assert_close(o2["total"], expected, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match=r"latent\.kl_step_reduction"):
        tiny_config("simmf", **{"latent.kl_step_reduction": "max"})


@pytest.mark.parametrize("preset", ["simmf", "scept"])
def test_rollout_of_the_decoded_latents_reproduces_the_beam_decode(preset: str) -> None:
    torch.manual_seed(0)
    m = SIMMF(tiny_config(preset)).eval()
    b = _batch(m)
    with torch.no_grad():
        dec = m._decode(b, *m.encode(b), 4, 0, train=False)  # type: ignore[arg-type]
    again = m.rollout_latents(b, dec.zseq)  # type: ignore[arg-type]
    ok = dec.valid[dec.clique_of]
    torch.testing.assert_close(again[ok], dec.traj[ok], atol=1e-5, rtol=1e-5)
    assert dec.prior_entropy.shape == (b.num_cliques, m.config.num_latent_steps)  # type: ignore[attr-defined]
    assert (dec.prior_entropy >= -1e-6).all()


def test_best_mode_ranking_is_the_cross_entropy_of_the_lowest_loss_valid_mode() -> None:
    score = torch.tensor([[0.0, 1.0, 2.0, 5.0], [0.3, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]], requires_grad=True)
    loss = torch.tensor([[2.0, 0.5, 1.0, 0.1], [1.0, 2.0, 3.0, 0.0], [1.0, 2.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, True, False], [True, True, True, True], [True, False, False, False]])
    ce = L.best_mode_ranking(score, loss, valid)
    # row 0: mode 3 is invalid, so the best is mode 1 over the three valid modes
    want0 = -(1.0 - torch.logsumexp(torch.tensor([0.0, 1.0, 2.0]), 0))
    want1 = -(0.0 - torch.logsumexp(torch.tensor([0.3, -1.0, 0.0, 0.0]), 0))
    torch.testing.assert_close(ce.detach(), torch.stack([want0, want1, torch.tensor(0.0)]))
    ce.sum().backward()
    assert score.grad is not None
    assert score.grad[0, 1] < 0 and score.grad[1, 3] < 0  # gradient descent raises the best mode
    assert score.grad[0, 3] == 0 and (score.grad[2] == 0).all()  # invalid modes and lone modes: nothing


def test_ranking_loss_is_off_by_default_and_trains_prior_and_posterior_when_on() -> None:
    m = SIMMF(tiny_config("scept"))
    batch = _batch(m)
    torch.manual_seed(0)
    assert float(m.loss(batch)["ranking"]) == 0.0
    import dataclasses

    cfg = m.config
    on = SIMMF(dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, ranking_weight=1.0)))
    on.load_state_dict(m.state_dict())
    torch.manual_seed(0)
    out = on.loss(batch)
    assert float(out["ranking"]) > 0
    out["ranking"].backward()
    for net in (on.prior, on.posterior):
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())


@pytest.mark.parametrize("frozen", [False, True])
def test_frozen_middle_layers_keep_their_initial_weights_and_the_rest_trains(frozen: bool) -> None:
    """``latent.potential_frozen_middle`` and ``policy.head_frozen_middle`` (ScePT's unregistered
    ``simplelinear`` middle layers): after optimisation steps the potentials' and action heads'
    hidden-to-hidden layers are bit-identical to their initial weights and get no gradient, while the
    layers around them change; switched off, the same layers train."""
    torch.manual_seed(0)
    m = SIMMF(tiny_config("scept", **{"latent.potential_hidden": [16, 16], "policy.mlp_hidden": [16, 8],
                                      "latent.potential_frozen_middle": frozen,
                                      "policy.head_frozen_middle": frozen}))
    middle = [*m.prior.middle_layers(), *m.posterior.middle_layers(), *m.policy.head_middle_layers()]
    assert len(middle) == 2 + 2 + 2  # node and pair tails of both potentials; one per dynamics head
    assert all(layer.in_features == 16 for layer in middle)
    around = [*m.prior.output_layers(), m.prior.node_s, m.policy.heads[0][0], m.policy.heads[0][-1]]
    before = {id(p): p.detach().clone() for layer in [*middle, *around] for p in layer.parameters()}
    opt = torch.optim.Adam([p for p in m.parameters() if p.requires_grad], lr=1e-2)
    b = _batch(m)
    for step in range(2):
        opt.zero_grad()
        m.loss(b, step=step)["total"].backward()  # type: ignore[arg-type]
        opt.step()
    for layer in middle:
        for p in layer.parameters():
            assert p.requires_grad is not frozen
            changed = not torch.equal(p.detach(), before[id(p)])
            assert changed is not frozen
            if frozen:
                assert p.grad is None
    assert all(not torch.equal(p.detach(), before[id(p)]) for layer in around for p in layer.parameters())


def test_policy_without_static_context_sees_the_history_only_through_the_guide() -> None:
    """``policy.static_context: false`` (ScePT's obs LSTM): the policy GRU starts from the current state and
    takes no static encoding, so with the guide's waypoints held fixed the rollout does not depend on the
    encoding; with the default wiring it does. Both need the guide."""
    torch.manual_seed(0)
    for static in (True, False):
        m = SIMMF(tiny_config("scept", **{"policy.static_context": static})).eval()
        pol = m.policy
        assert pol.h0.in_features == (pol.ctx.in_features if static else 7)
        b = _batch(m)
        x_all, e = m.encode(b)  # type: ignore[arg-type]
        with torch.no_grad():
            tg = m._targets(b, x_all, e)  # type: ignore[arg-type]
            at, k = tg.x.shape[0], m.config.latent.num_categories
            z = torch.nn.functional.one_hot(torch.arange(at) % k, k).float()
            agent = torch.arange(at)
            ctx = torch.relu(pol.ctx(tg.x))
            gates = pol.static_input_gates(z, ctx, agent)
            gates_other = pol.static_input_gates(z, ctx + 1.0, agent)
        if static:
            assert float((gates - gates_other).abs().max()) > 1e-4
        else:
            torch.testing.assert_close(gates, gates_other)
            ego0 = torch.randn(at, 7)
            h_a, _ = pol.initial_state(tg.x, ego0)
            h_b, _ = pol.initial_state(tg.x + 1.0, ego0)
            torch.testing.assert_close(h_a, h_b)  # h_0 from the state only
    with pytest.raises(ValueError, match=r"policy\.static_context"):
        tiny_config("simmf", **{"policy.guide": False, "policy.static_context": False})
    with pytest.raises(ValueError, match=r"policy\.guide_h0_latent"):
        tiny_config("simmf", **{"policy.guide": False, "policy.guide_h0_latent": True})
