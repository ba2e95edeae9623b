"""The assembled :class:`SIMMF` model: local encoders -> global attention -> time-dependent joint
latents (beam search over latent steps) -> closed-loop policy through dynamics.

Data flow for a :class:`~simmf.model.batch.CliqueBatch` (``A`` agents of which ``A_t`` targets, ``C``
cliques, ``E`` edges of which ``E_c`` inside predicted cliques, ``B`` hypotheses, ``S`` latent steps of
``L`` policy steps, ``T`` horizon steps, ``K`` categories, ``NT`` agent types):

1. **Local encodings** (:mod:`~simmf.model.encoders`): node history ``[A, Dh]``, edge histories
   ``[E, De]`` averaged per agent ``[A, De]``, map ``[A, Dm]`` (zeros for agents without a raster).
2. **Global attention** (:mod:`~simmf.model.attention`, when enabled): local ⊕ global
   ``[A, 2 (Dm + Dh + De)]``. Appending the type one-hot and the map flag gives the static encoding
   ``x [A, Dx]`` (``Dx = 196`` by default; 100 without attention).
3. **Latents and decoding**, latent step ``s = 0 .. S-1``, for the current beam of ``M`` hypotheses
   per clique (``M = 1`` at ``s = 0``):

   * prior potentials ``p``: node ``f = MLP([x_i, h_i])`` ``[A_t, M, K]`` and pair
     ``g = MLP([e_ij, h_i, h_j, rel_ij])`` ``[E_c, M, K, K]``, where ``h`` is the policy GRU state
     (what has been decoded so far) and ``rel_ij`` the current predicted relative state; the
     posterior ``q`` (training) adds the future encodings of segment ``s``;
   * each clique's joint at step ``s``: an exact table ``[K**n]`` when ``K**n <= max_enumeration``,
     else Gibbs samples (:mod:`~simmf.model.latent`);
   * beam selection over (parent hypothesis, joint assignment) by cumulative log probability
     (posterior when training, prior when predicting), Hamming-diverse over whole sequences;
   * the chosen hypotheses are rolled out for the ``L`` policy steps of the segment
     (:mod:`~simmf.model.policy`, :mod:`~simmf.model.dynamics`): states ``[A_t, B, L, 5]``.

   Without temporal latents (``wo_T``, ``scept``) ``S = 1`` and ``L = T``.
4. **Outputs**: joint trajectories ``[A_t, B, T, 5]`` in each agent's frame, sequence log
   probabilities ``[C, B]``; :meth:`SIMMF.predict` converts the ``N`` best to the world frame.

Parameter counts (default configuration, three agent types; ``SIMMF(cfg).parameter_counts()``):

============ ======== ======== ====================================================================
module       simmf    wo_A     notes
============ ======== ======== ====================================================================
node_enc     25,888   25,888   3 types x (pre-encoder + LSTM 32)
edge_enc     78,912   78,912   9 ordered type pairs x 8,768
map_enc      31,600   31,600   shared CNN
attention    14,496   --       3 heads x 4,832
policy       72,516   60,228   depends on ``Dx`` (196 with attention, 100 without)
fut_enc      12,928   12,928   posterior only
prior        29,076   22,932   node 16,964 + pair 12,112 (simmf)
posterior    41,364   35,220
**total**    306,780  267,708  ``wo_T`` = ``simmf``, ``scept`` = ``wo_A`` (the latent steps share weights)
============ ======== ======== ====================================================================
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from simmf.model import dynamics as dyn
from simmf.model import frames
from simmf.model import losses as L
from simmf.model.attention import GlobalAttention, relative_features, relative_geometry
from simmf.model.batch import EDGE_FEATURES, CliqueBatch
from simmf.model.config import ModelConfig, validate
from simmf.model.encoders import EdgeHistoryEncoder, FutureEncoder, MapEncoder, NodeHistoryEncoder
from simmf.model.latent import (
    ENDPOINT_RULES,
    FactorPotentials,
    candidate_pool,
    enumerate_log_potentials,
    first_occurrence,
    gibbs_sample,
    kl_categorical,
    restricted_log_probs,
    score_assignments,
    select_beam_by,
    select_by_endpoints,
)
from simmf.model.policy import ClosedLoopPolicy, ego_features, guide_waypoint
from simmf.scene.types import AgentType

NEG_INF = float("-inf")


@dataclasses.dataclass
class Prediction:
    """Joint predictions of the target agents of a batch (``A`` agents, ``N`` modes, ``T`` steps, ``S``
    latent steps). Modes are joint per clique: mode ``k`` of every agent of a clique comes from the
    same latent sequence and has the same probability.

    ``trajectories [A, N, T, 2]`` world ``x, y`` (m, float64); ``headings [A, N, T]`` world (rad);
    ``probabilities [A, N]`` (sum to 1 over each agent's valid modes); ``mode_valid [A, N]`` (False for
    padding when a clique has fewer than ``N`` distinct modes, probability 0); ``latents [A, N, S]``;
    ``clique [A]`` batch clique index; ``clique_label [A]``; ``scene_index [A]`` (position of the item
    in the builder's input list); ``timestep [A]``; ``scene_agent [A]`` (index in the scene);
    ``agent_ids`` / ``scene_ids`` (one string per agent).
    """

    trajectories: Tensor
    headings: Tensor
    probabilities: Tensor
    mode_valid: Tensor
    latents: Tensor
    clique: Tensor
    clique_label: Tensor
    scene_index: Tensor
    timestep: Tensor
    scene_agent: Tensor
    agent_ids: list[str]
    scene_ids: list[str]

    def to(self, device: torch.device | str) -> Prediction:
        changes = {f.name: getattr(self, f.name).to(device) for f in dataclasses.fields(self)
                   if isinstance(getattr(self, f.name), Tensor)}
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass
class Decoded:
    """Internal decoding result (``A_t`` targets, ``C`` cliques, ``B`` hypotheses)."""

    traj: Tensor  # [A_t, B, T, 5] agent frame
    ref: Tensor | None  # [A_t, B, T, 2] guide waypoints, agent frame (None without the guide)
    score_p: Tensor  # [C, B] prior log probability of each sequence (-inf: invalid)
    score_q: Tensor | None  # [C, B] posterior log probability (training)
    valid: Tensor  # [C, B]
    zseq: Tensor  # [C, B, S, n_max]
    kl: Tensor  # [C] sum over latent steps of the beam-averaged KL (direction: LatentConfig.kl_direction)
    kl_loss: Tensor  # [C] the same with each step's KL floored at LatentConfig.free_bits_nats
    kl_steps: Tensor  # [C, S] detached KL of each latent step (training decode; zeros at prediction)
    prior_entropy: Tensor  # [C, S] detached entropy (nats) of each step's joint prior, averaged over parents
    targets: Tensor  # [A_t] batch indices
    clique_of: Tensor  # [A_t]
    slot_of: Tensor  # [A_t]
    pair_dst: Tensor  # [E_c] target-local
    pair_src: Tensor  # [E_c]
    pair_clique: Tensor  # [E_c]


@dataclasses.dataclass
class _Targets:
    """The decoded agents of a batch (``A_t`` targets, ``E_c`` ordered pairs inside their cliques)."""

    targets: Tensor  # [A_t] batch indices
    clique_of: Tensor  # [A_t] batch clique
    slot_of: Tensor  # [A_t] slot in the clique
    pair_dst: Tensor  # [E_c] target-local index of the pair's agent
    pair_src: Tensor  # [E_c] target-local index of its neighbour
    pair_clique: Tensor  # [E_c]
    slot_dst: Tensor  # [E_c]
    slot_src: Tensor  # [E_c]
    e_c: Tensor  # [E_c, De] edge-history encodings of the pairs
    x: Tensor  # [A_t, Dx] static encodings
    dyn_t: Tensor  # [A_t] dynamics id
    lim_t: Tensor  # [A_t, 2] control bounds
    pos0: Tensor  # [A_t, 2] position at t (anchor frame, m)
    th0: Tensor  # [A_t] heading at t (rad)
    cs0: tuple[Tensor, Tensor]  # cos, sin of th0, [A_t, 1] each
    src_static: Tensor  # [E_c, 2 + NT] neighbour size / 5 m and type one-hot
    s0: Tensor  # [A_t, 5] state at t in the agent's own frame (x = y = heading = 0)


@dataclasses.dataclass
class _Segment:
    """Rollout state carried across policy steps (``A_t`` targets x ``B`` hypotheses)."""

    state: Tensor  # [A_t, B, 5] agent frame: x, y, heading, vx, vy
    speed: Tensor  # [A_t, B]
    h: Tensor  # [A_t, B, H] policy GRU state
    prev_wp: Tensor  # [A_t, B, 2] the previous guide waypoint
    zoh: Tensor  # [A_t, B, K] one-hot latent of the segment
    waypoints: Tensor | None = None  # [A_t, B, L, 2] the guide's waypoints of the segment (None without the guide)


@dataclasses.dataclass
class _GuideRows:
    """Guide GRU states of the distinct (agent, own latent prefix) pairs of a beam (``U`` rows).

    The guide sees only its agent's encoding and its agent's own latents, so hypotheses that share both share
    its state: all ``B`` of an agent before the first latent step, at most ``K`` per agent after it, and the
    joint modes of a clique that differ only in the other members' latents. Running it once per row instead
    of once per (agent, hypothesis) is the same computation on fewer rows."""

    g: Tensor | None  # [U, Hg] guide state after the segments decoded so far (None: not started, guide_h0_latent)
    agent: Tensor  # [U] target-local agent of each row
    row_of: Tensor  # [A_t, M] the row of each (agent, hypothesis)
    x: Tensor  # [A_t, Dx] the target agents' static encodings
    last_wp: Tensor  # [U, 2] each row's last waypoint (agent frame, m; 0 before the first)
    v0: Tensor  # [A_t, 2] the target agents' current velocities (agent frame, m/s)


class SIMMF(nn.Module):
    """SIMMF (and its ablations / the ScePT-like baseline, by configuration). See the module docstring.

    ``loss(batch, step)`` -> dict of scalar tensors (``total`` + components);
    ``predict(batch, num_modes)`` -> :class:`Prediction`.
    """

    type_index: Tensor
    dyn_of_type: Tensor
    limits_of_type: Tensor
    has_map_type: Tensor

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        cfg = config
        e = cfg.encoder
        self.type_codes = cfg.type_codes
        nt = len(self.type_codes)
        self.num_types = nt
        lut = torch.full((max(int(t) for t in AgentType) + 1,), -1, dtype=torch.int64)
        for i, c in enumerate(self.type_codes):
            lut[c] = i
        self.register_buffer("type_index", lut, persistent=False)
        names = cfg.agent_types
        dyn_ids = tuple(dyn.UNICYCLE if cfg.policy.dynamics[n] == "unicycle" else dyn.DOUBLE_INTEGRATOR for n in names)
        self.register_buffer("dyn_of_type", torch.tensor(dyn_ids, dtype=torch.int64), persistent=False)
        self.register_buffer(
            "limits_of_type", torch.tensor([cfg.policy.control_limits[n] for n in names], dtype=torch.float32),
            persistent=False,
        )
        map_types = [n for n in cfg.map.types if n in names]
        self.register_buffer(
            "has_map_type", torch.tensor([n in map_types for n in names], dtype=torch.bool), persistent=False
        )
        self.pos_scale, self.vel_scale = e.position_scale_m, e.velocity_scale_mps

        self.node_enc = NodeHistoryEncoder(self.type_codes, dyn_ids, e.node_hidden, e.position_scale_m,
                                           e.velocity_scale_mps, e.dropout)
        self.edge_enc = EdgeHistoryEncoder(self.type_codes, len(EDGE_FEATURES), e.edge_hidden, e.position_scale_m,
                                           e.velocity_scale_mps, e.dropout)
        self.use_map = cfg.map.enabled and bool(map_types)
        self.map_enc = (
            MapEncoder(len(cfg.map.channels), e.map_conv_channels, e.map_hidden, e.dropout) if self.use_map else None
        )
        dims = ((e.map_hidden,) if self.use_map else ()) + (e.node_hidden, e.edge_hidden)
        self.feature_dims = dims
        self.attention = (
            GlobalAttention(dims, nt, cfg.attention.hidden, cfg.attention.relative_values)  # type: ignore[arg-type]
            if cfg.attention.enabled else None
        )
        x_dim = sum(dims) * (2 if self.attention is not None else 1) + nt + 1
        self.x_dim = x_dim
        k = cfg.latent.num_categories
        hp = cfg.policy.hidden
        pair_dim = 7 + 2 + nt
        self.pair_dim = pair_dim
        self.policy = ClosedLoopPolicy(x_dim, pair_dim, k, hp, cfg.policy.interaction_hidden, cfg.policy.mlp_hidden,
                                       num_dynamics=2, guide_hidden=cfg.policy.guide_hidden if cfg.policy.guide else 0,
                                       z_to_head=cfg.policy.z_to_head, head_frozen_middle=cfg.policy.head_frozen_middle,
                                       static_context=cfg.policy.static_context,
                                       guide_h0_latent=cfg.policy.guide_h0_latent)
        self.fut_enc = FutureEncoder(e.future_hidden, e.position_scale_m, e.velocity_scale_mps)
        df = 2 * e.future_hidden
        # potentials: static inputs (x_i; e_ij) and dynamic ones (h_i; h_i, h_j, rel_ij; + future for q)
        la = cfg.latent
        self.prior = FactorPotentials(x_dim, hp, e.edge_hidden, 2 * hp + pair_dim, k, la.potential_hidden,
                                      la.potential_init_scale, la.potential_frozen_middle)
        self.posterior = FactorPotentials(x_dim, hp + df, e.edge_hidden, 2 * hp + pair_dim + 2 * df, k,
                                          la.potential_hidden, la.potential_init_scale, la.potential_frozen_middle)
        self.generator: torch.Generator | None = None

    # ------------------------------------------------------------------ bookkeeping
    def parameter_counts(self) -> dict[str, int]:
        """Parameters per top-level sub-module and in total (frozen ones included)."""
        out = {name: sum(p.numel() for p in m.parameters()) for name, m in self.named_children()}
        out["total"] = sum(p.numel() for p in self.parameters())
        return out

    # ------------------------------------------------------------------ encoding
    def with_mode_selection(self, rule: str, pool: int | None = None) -> SIMMF:
        """Choose the inference-time joint-mode selection (``latent.eval_selection``: ``"hamming"``, ScePT's,
        ``"coverage"``, ``"prefix"``, ``"endpoints"`` or ``"medoids"``; ``pool``: ``latent.eval_pool``) of this
        model in place and return it. Only which modes are decoded at inference changes: no weight, and nothing
        of training."""
        la = dataclasses.replace(self.config.latent, eval_selection=rule,
                                 eval_pool=self.config.latent.eval_pool if pool is None else int(pool))
        cfg = dataclasses.replace(self.config, latent=la)
        validate(cfg)
        self.config = cfg
        return self

    def encode(self, batch: CliqueBatch) -> tuple[Tensor, Tensor]:
        """Static encodings ``x [A, Dx]`` of every batch agent and edge encodings ``[E, De]``."""
        types = batch.types
        tix = self.type_index[types]
        if (tix < 0).any():
            bad = sorted({int(t) for t in types[tix < 0].tolist()})
            raise ValueError(f"batch field 'types' has agent type codes {bad} the model was not configured for")
        a = batch.num_agents
        h_enc = self.node_enc(batch.hist, batch.hist_len, types)
        pair = self.edge_enc.pair_index(types[batch.edge_dst], batch.edge_src_type, self.type_index)
        e_edges = self.edge_enc(batch.edge_hist, batch.edge_len, pair)
        e_enc = EdgeHistoryEncoder.aggregate(e_edges, batch.edge_dst, a)
        has_map = batch.map_present & self.has_map_type[tix]
        feats: list[Tensor] = []
        if self.map_enc is not None:
            m_enc = h_enc.new_zeros((a, self.map_enc.out_dim))
            sel = torch.nonzero(has_map).reshape(-1)
            if sel.numel() == a:
                m_enc = self.map_enc(batch.maps)
            elif sel.numel():
                m_enc = m_enc.index_copy(0, sel, self.map_enc(batch.maps[sel]))
            feats.append(m_enc)
        feats += [h_enc, e_enc]
        onehot = F.one_hot(tix, self.num_types).to(h_enc.dtype)
        if self.attention is not None:
            vel = self._world_vel(batch.hist[:, -1, 3:5], batch.heading0)
            rel = relative_geometry(batch.pos0, batch.heading0, vel, batch.attn_dst, batch.attn_src, self.pos_scale,
                                    self.vel_scale)
            z, _ = self.attention(tuple(feats), onehot, rel, batch.attn_dst, batch.attn_src)
        else:
            z = torch.cat(feats, -1)
        x = torch.cat([z, onehot, has_map[:, None].to(z.dtype)], -1)
        return x, e_edges

    @staticmethod
    def _world_vel(v_local: Tensor, heading0: Tensor) -> Tensor:
        return frames.rotate(v_local, heading0)

    @staticmethod
    def _world_pose(state: Tensor, pos0: Tensor, th0: Tensor, cs0: tuple[Tensor, Tensor] | None = None) -> tuple[
            Tensor, Tensor, Tensor]:
        """Agent-frame states ``[A, M, 5]`` -> common-frame (anchor-relative) position ``[A, M, 2]``,
        heading ``[A, M]``, velocity ``[A, M, 2]``; ``cs0`` optionally holds ``cos, sin`` of ``th0`` ``[A, 1]``."""
        pw = frames.agent_to_world(state[..., :2], pos0, th0, cs=cs0)
        return pw, th0[:, None] + state[..., 2], frames.rotate(state[..., 3:5], th0, cs=cs0)

    # ------------------------------------------------------------------ decoding
    def _decode(self, batch: CliqueBatch, x_all: Tensor, e_edges: Tensor, width: int, num_random: int,
                train: bool, rank_by: str | None = None) -> Decoded:
        """Beam decode of ``width`` ranked (+ ``num_random`` random) joint hypotheses per clique; with
        ``train`` the posterior tables are built too and ``rank_by`` (``"prior"`` / ``"posterior"``; default
        ``latent.train_rank``) says which ranks the beam (prediction always ranks by the prior)."""
        cfg = self.config
        rank_by = cfg.latent.train_rank if rank_by is None else rank_by
        by_endpoints = cfg.latent.eval_selection in ENDPOINT_RULES  # the beam runs ScePT's rule then
        dev = x_all.device
        k = cfg.latent.num_categories
        t_len, seg_len, n_seg = cfg.time.horizon_steps, cfg.steps_per_latent, cfg.num_latent_steps
        tg = self._targets(batch, x_all, e_edges)
        targets, clique_of, slot_of, pd, ps, pc = (tg.targets, tg.clique_of, tg.slot_of, tg.pair_dst, tg.pair_src,
                                                   tg.pair_clique)
        x, e_c, dyn_t, lim_t, pos0, th0, cs0 = tg.x, tg.e_c, tg.dyn_t, tg.lim_t, tg.pos0, tg.th0, tg.cs0
        at = targets.numel()
        c = batch.num_cliques
        nmax = int(batch.members.shape[1])

        y_seg = None
        if train:
            y_steps = self.fut_enc(batch.fut[targets], batch.fut_mask[targets])
            y_seg = self.fut_enc.segments(y_steps, seg_len, n_seg)  # [A_t, S, 2 Df]

        speed0 = dyn.initial_speed(tg.s0, dyn_t)
        h0, ctx = self.policy.initial_state(x, ego_features(tg.s0, speed0, self.pos_scale, self.vel_scale))
        pre_p = self.prior.prepare(x, e_c)
        pre_q = self.posterior.prepare(x, e_c) if train else None
        state = tg.s0[:, None]  # [A_t, 1, 5]
        speed = speed0[:, None]
        h = h0[:, None]
        traj = state.new_zeros((at, 1, 0, 5))
        guided = self.policy.guided
        guide = self._guide_start(x, tg.s0[:, 3:5]) if guided else None
        ref = state.new_zeros((at, 1, 0, 2))  # guide waypoints so far
        prev_wp = state.new_zeros((at, 1, 2))  # the previous waypoint (the start before the first)
        score_p = x.new_zeros((c, 1))
        score_q = x.new_zeros((c, 1)) if train else None
        zseq = torch.zeros((c, 1, 0, nmax), dtype=torch.int64, device=dev)
        kl = x.new_zeros(c)
        kl_loss = x.new_zeros(c)  # with the free-bits floor per latent step
        kl_steps = x.new_zeros((c, n_seg))  # diagnostics: KL and prior entropy (nats) of each latent step
        prior_entropy = x.new_zeros((c, n_seg))
        sizes_c = (batch.members >= 0).sum(1)

        groups, digit_pow = self._clique_groups(sizes_c, nmax)

        for s in range(n_seg):
            m = state.shape[1]
            tables_p, tables_q = self._step_tables(tg, c, nmax, state, h, pre_p, pre_q,
                                                   y_seg[:, s] if y_seg is not None else None)

            b = width + num_random
            chains = cfg.latent.gibbs_chains + (max(1, cfg.latent.gibbs_chains // 2) if train else 0)
            qmax = max(k**n if exact else chains for _, n, exact in groups)
            lp_all = x.new_full((c, m, qmax), NEG_INF)
            lq_all = x.new_full((c, m, qmax), NEG_INF) if train else None
            gibbs: tuple[Tensor, Tensor] | None = None  # (clique indices, sampled assignments [G, M, Q, n])
            for gidx, n, exact in groups:
                lp, lq, cand, klg = self._group_tables(gidx, n, exact, tables_p, tables_q, score_q, batch.members)
                q = lp.shape[-1]
                lp_all[gidx, :, :q] = lp  # in place: only the group's entries are written (autograd-safe)
                if lq_all is not None and lq is not None:
                    lq_all[gidx, :, :q] = lq
                    kl = kl.index_add(0, gidx, klg)
                    kl_loss = kl_loss.index_add(0, gidx, klg.clamp(min=cfg.latent.free_bits_nats))
                    kl_steps[gidx, s] = klg.detach()
                if cand is not None:
                    gibbs = (gidx, cand)
            with torch.no_grad():  # the prior's entropy at this step, averaged over the parents (prior weights)
                plogp = torch.where(torch.isfinite(lp_all), lp_all.exp() * lp_all, torch.zeros_like(lp_all))
                prior_entropy[:, s] = (torch.softmax(score_p, -1) * -plogp.sum(-1)).sum(-1)
            cum_p = (score_p[:, :, None] + lp_all).reshape(c, m * qmax)
            cum_q = None
            if lq_all is not None and score_q is not None:
                cum_q = (score_q[:, :, None] + lq_all).reshape(c, m * qmax)
            rank = cum_q if cum_q is not None and rank_by == "posterior" else cum_p
            prefix = zseq.reshape(c, m, -1)

            z_of = functools.partial(self._candidate_z, digit_pow=digit_pow, k=k, nmax=nmax, gibbs=gibbs)
            seq_of = functools.partial(self._candidate_seq, prefix=prefix, qmax=qmax, z_of=z_of)
            idx, ok = select_beam_by(rank.detach(), seq_of, width, cfg.latent.min_hamming, num_random, self.generator,
                                     rule="hamming" if train or by_endpoints else cfg.latent.eval_selection,
                                     pool_size=0 if train else cfg.latent.eval_pool, slots=nmax)
            parent, qi = idx // qmax, idx % qmax
            neg = x.new_tensor(NEG_INF)
            new_p = torch.where(ok, cum_p.gather(1, idx), neg)
            new_q = torch.where(ok, cum_q.gather(1, idx), neg) if cum_q is not None else None
            z_step = z_of(parent, qi)  # [C, B, n_max]

            # reorder hypotheses by parent, append the new latents
            par_a = parent[clique_of]  # [A_t, B]
            state = torch.gather(state, 1, par_a[..., None].expand(-1, -1, 5))
            speed = torch.gather(speed, 1, par_a)
            h = torch.gather(h, 1, par_a[..., None].expand(-1, -1, h.shape[-1]))
            traj = torch.gather(traj, 1, par_a[:, :, None, None].expand(-1, -1, traj.shape[2], 5))
            ref = torch.gather(ref, 1, par_a[:, :, None, None].expand(-1, -1, ref.shape[2], 2))
            prev_wp = torch.gather(prev_wp, 1, par_a[..., None].expand(-1, -1, 2))
            if guide is not None:
                guide.row_of = torch.gather(guide.row_of, 1, par_a)
            zseq = torch.cat([torch.gather(zseq, 1, parent[:, :, None, None].expand(-1, -1, zseq.shape[2], nmax)),
                              z_step[:, :, None]], 2)
            score_p, score_q = new_p, new_q
            z_a = z_step[clique_of, :, slot_of] if at else z_step.new_zeros((0, b))  # [A_t, B]
            zoh = F.one_hot(z_a, k).to(x.dtype)

            # roll the segment out
            steps = range(s * seg_len, min((s + 1) * seg_len, t_len))
            seg = _Segment(state=state, speed=speed, h=h, prev_wp=prev_wp, zoh=zoh)
            if guide is not None:
                guide, seg.waypoints = self._guide_segment(guide, z_a, ctx, len(steps))
            seg_states, seg_ref = self._rollout_segment(seg, len(steps), ctx, dyn_t, lim_t, pos0, th0, cs0, pd, ps,
                                                        tg.src_static)
            state, speed, h, prev_wp = seg.state, seg.speed, seg.h, seg.prev_wp
            traj = torch.cat([traj, seg_states], 2)
            if seg_ref is not None:
                ref = torch.cat([ref, seg_ref], 2)

        valid = torch.isfinite(score_q if train and score_q is not None else score_p)
        return Decoded(traj=traj, ref=ref if guided else None, score_p=score_p, score_q=score_q, valid=valid,
                       zseq=zseq, kl=kl, kl_loss=kl_loss, kl_steps=kl_steps, prior_entropy=prior_entropy,
                       targets=targets, clique_of=clique_of, slot_of=slot_of,
                       pair_dst=pd, pair_src=ps, pair_clique=pc)

    def _clique_groups(self, sizes_c: Tensor, nmax: int) -> tuple[list[tuple[Tensor, int, bool]], Tensor]:
        """Cliques grouped for the joint tables: ``(indices, size, exact)`` per size with ``K**n <=
        max_enumeration`` (exact enumeration), plus one Gibbs group of all larger cliques; and the place
        values ``[C, n_max]`` of the enumeration order (agent 0 most significant; 0 for padding / Gibbs)."""
        k, max_enum = self.config.latent.num_categories, self.config.latent.max_enumeration
        groups: list[tuple[Tensor, int, bool]] = []
        for n in torch.unique(sizes_c).tolist():
            idx = torch.nonzero(sizes_c == n).reshape(-1)
            if k ** int(n) <= max_enum:
                groups.append((idx, int(n), True))
        big = torch.nonzero(k ** sizes_c.to(torch.float64) > max_enum).reshape(-1)
        if big.numel():
            groups.append((big, int(sizes_c[big].max()), False))
        slots = torch.arange(nmax, device=sizes_c.device)[None, :]
        expo = (sizes_c[:, None] - 1 - slots).clamp(min=0)
        exact_c = (k ** sizes_c.to(torch.float64) <= max_enum)[:, None]
        digit_pow = torch.where((slots < sizes_c[:, None]) & exact_c, k**expo, torch.zeros_like(expo))
        return groups, digit_pow

    def _step_tables(self, tg: _Targets, c: int, nmax: int, state: Tensor, h: Tensor, pre_p: tuple[Tensor, Tensor],
                     pre_q: tuple[Tensor, Tensor] | None, y_step: Tensor | None
                     ) -> tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor] | None]:
        """One latent step's clique-padded prior (and, with the future encodings ``y_step [A_t, 2 Df]`` of the
        step, posterior) potential tables, conditioned on what has been decoded so far (states ``[A_t, M, 5]``,
        GRU states ``h [A_t, M, H]``): ``([C, M, n_max, K], [C, M, n_max, n_max, K, K])`` each."""
        m = state.shape[1]
        pd, ps = tg.pair_dst, tg.pair_src
        pw, thw, vw = self._world_pose(state, tg.pos0, tg.th0, tg.cs0)
        rel = relative_features(pw[pd], thw[pd], vw[pd], pw[ps], thw[ps], vw[ps], self.pos_scale, self.vel_scale)
        pair_base = torch.cat([rel, tg.src_static[:, None].expand(-1, m, -1)], -1)  # [E_c, M, Dp]
        pair_dyn = torch.cat([h[pd], h[ps], pair_base], -1)  # [E_c, M, 2 H + Dp]
        layout = (c, m, nmax, tg.clique_of, tg.slot_of, tg.pair_clique, tg.slot_dst, tg.slot_src)
        f_p, g_p = self.prior(pre_p[0], h, pre_p[1], pair_dyn)
        tables_p = self._clique_tables(f_p, g_p, *layout)
        if pre_q is None or y_step is None:
            return tables_p, None
        node_q = torch.cat([h, y_step[:, None].expand(-1, m, -1)], -1)
        pair_q = torch.cat([pair_dyn, y_step[pd][:, None].expand(-1, m, -1), y_step[ps][:, None].expand(-1, m, -1)],
                           -1)
        f_q, g_q = self.posterior(pre_q[0], node_q, pre_q[1], pair_q)
        return tables_p, self._clique_tables(f_q, g_q, *layout)

    def _targets(self, batch: CliqueBatch, x_all: Tensor, e_edges: Tensor) -> _Targets:
        """The decoded (target) agents of ``batch`` and the ordered pairs inside their cliques."""
        dev = x_all.device
        targets = batch.target_index
        at = targets.numel()
        loc = torch.full((batch.num_agents,), -1, dtype=torch.int64, device=dev)
        loc[targets] = torch.arange(at, device=dev)
        clique_of = batch.agent_clique[targets]
        slot_of = batch.agent_slot[targets]
        ce = torch.nonzero((batch.edge_src >= 0) & (batch.agent_clique[batch.edge_dst] >= 0)).reshape(-1)
        pd, ps = loc[batch.edge_dst[ce]], loc[batch.edge_src[ce]]
        x = x_all[targets]
        tix = self.type_index[batch.types[targets]]
        sizes_t = batch.sizes[targets]
        th0 = batch.heading0[targets]
        onehot_t = F.one_hot(tix, self.num_types).to(x.dtype)
        s0 = batch.hist[targets, -1].clone()
        s0[:, :3] = 0.0  # the agent frame at t: position 0, heading 0
        return _Targets(
            targets=targets, clique_of=clique_of, slot_of=slot_of, pair_dst=pd, pair_src=ps,
            pair_clique=clique_of[pd], slot_dst=slot_of[pd], slot_src=slot_of[ps], e_c=e_edges[ce], x=x,
            dyn_t=self.dyn_of_type[tix], lim_t=self.limits_of_type[tix], pos0=batch.pos0[targets], th0=th0,
            cs0=(torch.cos(th0)[:, None], torch.sin(th0)[:, None]),
            src_static=torch.cat([sizes_t[ps] / 5.0, onehot_t[ps]], -1), s0=s0)

    @torch.no_grad()
    def rollout_latents(self, batch: CliqueBatch, zseq: Tensor) -> Tensor:
        """Decode given joint latent sequences: ``zseq [C, B, S, n_max]`` (category of clique slot ``j`` at
        latent step ``s`` of hypothesis ``b``) -> agent-frame states ``[A_t, B, T, 5]`` of the target agents
        (``batch.target_index`` order). The decoder is deterministic given ``z``; used by the latent
        diagnostics (what one latent step changes)."""
        cfg = self.config
        k, t_len, seg_len = cfg.latent.num_categories, cfg.time.horizon_steps, cfg.steps_per_latent
        x_all, e_edges = self.encode(batch)
        tg = self._targets(batch, x_all, e_edges)
        at, b = tg.targets.numel(), int(zseq.shape[1])
        if zseq.shape[2] != cfg.num_latent_steps:
            raise ValueError(f"rollout_latents: zseq has {zseq.shape[2]} latent steps, the model "
                             f"{cfg.num_latent_steps}")
        speed0 = dyn.initial_speed(tg.s0, tg.dyn_t)
        h0, ctx = self.policy.initial_state(tg.x, ego_features(tg.s0, speed0, self.pos_scale, self.vel_scale))
        guide = self._guide_start(tg.x, tg.s0[:, 3:5], b) if self.policy.guided else None
        seg = _Segment(state=tg.s0[:, None].expand(-1, b, -1), speed=speed0[:, None].expand(-1, b),
                       h=h0[:, None].expand(-1, b, -1), prev_wp=tg.s0.new_zeros((at, b, 2)),
                       zoh=tg.s0.new_zeros((at, b, k)))
        out = []
        for s in range(cfg.num_latent_steps):
            z_a = zseq[tg.clique_of, :, s, tg.slot_of]  # [A_t, B]
            seg.zoh = F.one_hot(z_a, k).to(tg.x.dtype)
            n = min((s + 1) * seg_len, t_len) - s * seg_len
            if guide is not None:
                guide, seg.waypoints = self._guide_segment(guide, z_a, ctx, n)
            st, _ = self._rollout_segment(seg, n, ctx, tg.dyn_t, tg.lim_t, tg.pos0, tg.th0, tg.cs0, tg.pair_dst,
                                          tg.pair_src, tg.src_static)
            out.append(st)
        return torch.cat(out, 2)

    def _rollout_segment(self, seg: _Segment, num_steps: int, ctx: Tensor, dyn_t: Tensor, lim_t: Tensor, pos0: Tensor,
                         th0: Tensor, cs0: tuple[Tensor, Tensor], pd: Tensor, ps: Tensor, src_static: Tensor
                         ) -> tuple[Tensor, Tensor | None]:
        """Roll the closed-loop policy out for ``num_steps`` policy steps under the segment's latent
        ``seg.zoh [A_t, B, K]`` (and the guide's waypoints ``seg.waypoints``), updating ``seg`` in place (state
        ``[A_t, B, 5]``, speed, GRU state, previous waypoint). Returns the states ``[A_t, B, L, 5]`` and the
        guide waypoints ``[A_t, B, L, 2]`` (or None)."""
        at, b = seg.state.shape[:2]
        k = seg.zoh.shape[-1]
        dt = self.config.time.dt
        rows = at * b
        dyn_r = dyn_t[:, None].expand(-1, b).reshape(rows)
        lim_r = lim_t[:, None].expand(-1, b, -1).reshape(rows, 2)
        z_r = seg.zoh.reshape(rows, k)
        agent_r = torch.arange(at, device=ctx.device)[:, None].expand(-1, b).reshape(rows)
        static_gates = self.policy.static_input_gates(z_r, ctx, agent_r)  # [R, 3 H], fixed over the segment
        ec = pd.numel()
        pair_dst_rows = (pd[:, None] * b + torch.arange(b, device=pd.device)[None, :]).reshape(-1)
        states: list[Tensor] = []
        waypoints: list[Tensor] = []
        for _ in range(num_steps):
            pw, thw, vw = self._world_pose(seg.state, pos0, th0, cs0)
            rel = relative_features(pw[pd], thw[pd], vw[pd], pw[ps], thw[ps], vw[ps], self.pos_scale, self.vel_scale)
            pf = torch.cat([rel, src_static[:, None].expand(-1, b, -1)], -1).reshape(ec * b, self.pair_dim)
            st_r = seg.state.reshape(rows, 5)
            sp_r = seg.speed.reshape(rows)
            ego = ego_features(st_r, sp_r, self.pos_scale, self.vel_scale)
            guide_feats = None
            if seg.waypoints is not None:
                wp = seg.waypoints[:, :, len(states)]
                guide_feats = torch.cat([seg.prev_wp.reshape(rows, 2) - st_r[:, :2], wp.reshape(rows, 2) - st_r[:, :2]],
                                        -1) / self.pos_scale
                seg.prev_wp = wp
                waypoints.append(wp)
            raw, h_r = self.policy(seg.h.reshape(rows, -1), ego, z_r, static_gates, pf, pair_dst_rows, dyn_r,
                                   guide_feats)
            u = dyn.bound_controls(raw, lim_r)
            st_r, sp_r = dyn.step(st_r, sp_r, u, dyn_r, dt)
            seg.state, seg.speed, seg.h = st_r.reshape(at, b, 5), sp_r.reshape(at, b), h_r.reshape(at, b, -1)
            states.append(seg.state)
        return torch.stack(states, 2), (torch.stack(waypoints, 2) if waypoints else None)

    def _guide_start(self, x: Tensor, v0: Tensor, num_hypotheses: int = 1) -> _GuideRows:
        """The guide before any latent step: one row per target agent (encodings ``x [A_t, Dx]``, current
        velocities ``v0 [A_t, 2]`` in the agent frame, m/s), shared by its ``num_hypotheses`` hypotheses."""
        agent = torch.arange(x.shape[0], device=x.device)
        g = None if self.policy.guide_h0_latent else self.policy.guide_initial_state(x)  # else: at the first segment
        return _GuideRows(g=g, agent=agent, row_of=agent[:, None].expand(-1, num_hypotheses), x=x,
                          last_wp=v0.new_zeros((x.shape[0], 2)), v0=v0)

    def _guide_segment(self, guide: _GuideRows, z_a: Tensor, ctx: Tensor, num_steps: int
                       ) -> tuple[_GuideRows, Tensor]:
        """Run the guide through one latent segment of ``num_steps`` policy steps under each hypothesis' own
        category ``z_a [A_t, B]`` (context ``ctx [A_t, H]``): the rows after it and the waypoints
        ``[A_t, B, L, 2]`` (agent frame, m). The GRU runs once per distinct (row, category) pair."""
        k = self.config.latent.num_categories
        pairs, row_of = torch.unique((guide.row_of * k + z_a).reshape(-1), return_inverse=True)  # [U'], [A_t * B]
        parent, z_u = pairs // k, pairs % k
        agent = guide.agent[parent]
        gates_in = self.policy.guide_input_gates(ctx, agent, z_u)  # [U', 3 Hg]
        if guide.g is None:  # guide_h0_latent: g_0 from [x, one-hot z] of the first latent step
            g = self.policy.guide_initial_state(guide.x[agent], F.one_hot(z_u, k).to(guide.x.dtype))  # [U', Hg]
        else:
            g = guide.g[parent]
        wp, v0 = guide.last_wp[parent], guide.v0[agent]  # [U', 2], [U', 2]
        out = []
        for _ in range(num_steps):
            raw, g = self.policy.guide_step(g, gates_in)
            wp = guide_waypoint(raw, wp, v0, self.config.time.dt, self.config.policy.guide_output, self.pos_scale,
                                self.vel_scale)
            out.append(wp)
        row_of = row_of.reshape(z_a.shape)
        waypoints = torch.stack(out, 1) if out else ctx.new_zeros((pairs.numel(), 0, 2))  # [U', L, 2]
        return _GuideRows(g=g, agent=agent, row_of=row_of, x=guide.x, last_wp=wp, v0=guide.v0), waypoints[row_of]

    @staticmethod
    def _candidate_z(par: Tensor, qi: Tensor, digit_pow: Tensor, k: int, nmax: int,
                     gibbs: tuple[Tensor, Tensor] | None) -> Tensor:
        """Joint assignments ``[C, P, n_max]`` of candidates (parent ``par``, index ``qi``; ``[C, P]``): the
        digits of ``qi`` in base K (place values ``digit_pow [C, n_max]``) for enumerated cliques, the stored
        samples for the Gibbs cliques ``gibbs = (clique indices [G], samples [G, M, Q, n])``."""
        pw = digit_pow[:, None, :]
        z = torch.where(pw > 0, (qi[..., None] // pw.clamp(min=1)) % k, torch.zeros_like(pw))
        if gibbs is not None:
            g_idx, g_cand = gibbs
            gq = qi[g_idx].clamp(max=g_cand.shape[2] - 1)
            rows = torch.arange(g_idx.numel(), device=qi.device)[:, None]
            zg = g_cand[rows, par[g_idx], gq]  # [G, P, n]
            z[g_idx] = F.pad(zg, (0, nmax - zg.shape[-1]))
        return z

    @staticmethod
    def _candidate_seq(top_i: Tensor, prefix: Tensor, qmax: int, z_of: Callable[[Tensor, Tensor], Tensor]) -> Tensor:
        """Full latent sequences ``[C, P, D]`` of flat candidates ``top_i [C, P]`` (``parent * qmax + q``)."""
        par, qi = top_i // qmax, top_i % qmax
        rows = torch.arange(top_i.shape[0], device=top_i.device)[:, None]
        return torch.cat([prefix[rows, par], z_of(par, qi)], -1)

    @staticmethod
    def _clique_tables(f: Tensor, g: Tensor, c: int, m: int, nmax: int, clique_of: Tensor, slot_of: Tensor,
                       pc: Tensor, sd: Tensor, ss: Tensor) -> tuple[Tensor, Tensor]:
        """Scatter per-agent ``f [A_t, M, K]`` and per-pair ``g [E_c, M, K, K]`` potentials into clique-padded
        ``[C, M, n_max, K]`` and ``[C, M, n_max, n_max, K, K]`` (zeros for padding and the diagonal)."""
        k = f.shape[-1]
        node = f.new_zeros((c, m, nmax, k))
        node = node.index_put((clique_of[:, None], torch.arange(m, device=f.device)[None, :], slot_of[:, None]), f)
        edge = f.new_zeros((c, m, nmax, nmax, k, k))
        if pc.numel():
            edge = edge.index_put((pc[:, None], torch.arange(m, device=f.device)[None, :], sd[:, None], ss[:, None]), g)
        return node, edge

    def _group_tables(
        self,
        gidx: Tensor,
        n: int,
        exact: bool,
        tables_p: tuple[Tensor, Tensor],
        tables_q: tuple[Tensor, Tensor] | None,
        score_q: Tensor | None,
        members: Tensor,
    ) -> tuple[Tensor, Tensor | None, Tensor | None, Tensor]:
        """Normalised joint distributions of one latent step for the cliques ``gidx [G]`` (all of size ``n``;
        or padded to ``n`` for Gibbs), for each of the ``M`` parent hypotheses.

        Returns ``log p [G, M, Q]``, ``log q [G, M, Q]`` (training), the sampled assignments ``[G, M, Q, n]``
        (Gibbs; None when exact: entry ``q`` is then assignment ``q`` in :func:`assignments` order) and the
        parent-averaged ``KL(q || p)`` ``[G]``. Exact: ``Q = K**n``. Gibbs: ``Q`` sampled chains, duplicates
        masked (``-inf``), distributions normalised over the distinct samples.
        """
        cfg = self.config.latent
        k = cfg.num_categories
        g = gidx.numel()
        m = tables_p[0].shape[1]
        node_p, edge_p = tables_p[0][gidx, :, :n], tables_p[1][gidx, :, :n, :n]
        node_q = edge_q = None
        if tables_q is not None:
            node_q, edge_q = tables_q[0][gidx, :, :n], tables_q[1][gidx, :, :n, :n]
        lq: Tensor | None = None
        floor = cfg.log_potential_clamp  # ScePT's log_pi_clamp on the unnormalised tables (None: off)

        def clamped(table: Tensor) -> Tensor:
            return table if floor is None else table.clamp(min=floor)

        if exact:
            lp = torch.log_softmax(clamped(enumerate_log_potentials(node_p, edge_p)), -1)  # [G, M, Q]
            cand = None
            if node_q is not None and edge_q is not None:
                lq = torch.log_softmax(clamped(enumerate_log_potentials(node_q, edge_q)), -1)
        else:
            mask = (members[gidx, :n] >= 0)[:, None].expand(-1, m, -1).reshape(g * m, n)
            fp, ep = node_p.reshape(g * m, n, k), edge_p.reshape(g * m, n, n, k, k)
            chains = cfg.gibbs_chains
            if node_q is not None and edge_q is not None:
                fq, eq = node_q.reshape(g * m, n, k), edge_q.reshape(g * m, n, n, k, k)
                z = torch.cat([gibbs_sample(fq, eq, mask, chains, cfg.gibbs_sweeps, self.generator),
                               gibbs_sample(fp, ep, mask, max(1, chains // 2), cfg.gibbs_sweeps, self.generator)], 1)
                keep = first_occurrence(z)
                lq = restricted_log_probs(clamped(score_assignments(fq, eq, z)), keep).reshape(g, m, -1)
            else:
                z = gibbs_sample(fp, ep, mask, chains, cfg.gibbs_sweeps, self.generator)
                keep = first_occurrence(z)
            lp = restricted_log_probs(clamped(score_assignments(fp, ep, z)), keep).reshape(g, m, -1)
            cand = z.reshape(g, m, -1, n)
        kl = lp.new_zeros(g)
        if lq is not None and score_q is not None:
            w = torch.softmax(score_q[gidx].detach(), -1)
            per_parent = kl_categorical(lq, lp) if cfg.kl_direction == "q_p" else kl_categorical(lp, lq)
            kl = (w * per_parent).sum(-1)
        return lp, lq, cand, kl

    # ------------------------------------------------------------------ public API
    def forward(self, batch: CliqueBatch, num_modes: int = 10) -> Prediction:
        return self.predict(batch, num_modes)

    def loss(self, batch: CliqueBatch, step: int = 0) -> dict[str, Tensor]:
        """Training loss for ``batch`` at training ``step`` (drives the annealing schedules).

        Returns ``total`` and its components ``matching`` (m), ``heading`` (rad), ``kl`` (nats), ``tracking`` (m),
        ``collision``, ``ranking`` (nats; 0 unless ``loss.ranking_weight``) and the applied weights
        ``kl_weight``, ``collision_weight``, plus the detached diagnostic ``min_ade`` (m, best decoded mode per
        agent)."""
        if batch.num_cliques == 0:
            raise ValueError("loss: the batch has no cliques to predict")
        cfg = self.config
        lc = cfg.loss
        x, e_edges = self.encode(batch)
        width = cfg.latent.train_modes
        dec = self._decode(batch, x, e_edges, width, cfg.latent.train_random_modes, train=True)
        assert dec.score_q is not None
        t = dec.targets
        fut, fmask = batch.fut[t], batch.fut_mask[t]
        has_fut = fmask.any(-1)
        w = torch.softmax(dec.score_q, -1)  # [C, B]; invalid hypotheses -> 0
        w = torch.where(dec.valid, w, torch.zeros_like(w))
        pos_err = (L.frobenius_loss if lc.matching_norm == "frobenius" else L.displacement_loss)
        ade = L.displacement_loss(dec.traj[..., :2], fut[..., :2], fmask)  # [A_t, B] (m, for WTA / diagnostics)
        per_mode = ade if lc.matching_norm == "ade" else pos_err(dec.traj[..., :2], fut[..., :2], fmask)
        ref_w = lc.reference.value(step) if dec.ref is not None else 0.0
        if dec.ref is not None and ref_w > 0:  # the guide's waypoints should explain the future too
            per_mode = per_mode + ref_w * pos_err(dec.ref, fut[..., :2], fmask)
        c = batch.num_cliques
        b = ade.shape[1]
        clique_loss = ade.new_zeros((c, b)).index_add(0, dec.clique_of, per_mode)  # [C, B]
        n_fut = has_fut.sum().clamp(min=1).to(ade.dtype)
        gamma = lc.cvar_gamma.value(step) if lc.matching == "cvar" else 1.0
        if lc.matching == "cvar" and lc.cvar_scope == "agent":  # ScePT: every agent ranks the joint modes itself
            matching = self._agent_cvar_matching(w, per_mode, dec.valid, dec.score_q, dec.clique_of, has_fut,
                                                 gamma) / n_fut
        else:
            if lc.matching == "cvar":
                w = L.cvar_weights(w, torch.where(dec.valid, clique_loss, torch.full_like(clique_loss, float("inf"))),
                                   min(max(gamma, 1e-6), 1.0))
                if gamma >= lc.cvar_argmax_from:  # ScePT: late in training only the most probable mode is fitted
                    clique_loss = L.fit_most_probable_only(clique_loss, dec.score_q)
            matching = (w * clique_loss).sum() / n_fut
        if lc.wta_weight > 0:  # winner-takes-all over the decoded joint hypotheses of each clique
            best_c = torch.where(dec.valid, clique_loss, torch.full_like(clique_loss, float("inf"))).min(-1).values
            wta = torch.where(torch.isfinite(best_c), best_c, torch.zeros_like(best_c)).sum() / n_fut
            matching = (1.0 - lc.wta_weight) * matching + lc.wta_weight * wta
        tracking = ade.new_zeros(())
        if dec.ref is not None and lc.tracking_form == "scept":  # ScePT's: the last decoded column, per type
            tracking = L.scept_tracking_loss(dec.traj[:, -1, :, :2], dec.ref[:, -1], self.type_index[batch.types[t]])
        elif dec.ref is not None:  # the rollout should follow its guide
            tracking = L.tracking_loss(dec.traj[..., :2], dec.ref, dec.valid[dec.clique_of])
        heading = ade.new_zeros(())
        if lc.heading_weight > 0:
            uni = (self.dyn_of_type[self.type_index[batch.types[t]]] == dyn.UNICYCLE).to(ade.dtype)
            hl = L.heading_loss(dec.traj[..., 2], fut[..., 2], fmask) * uni[:, None]
            heading = (w * ade.new_zeros((c, b)).index_add(0, dec.clique_of, hl)).sum() / n_fut
        kl = dec.kl.mean()
        kl_clique = dec.kl_loss  # [C] nats, summed over the latent steps
        if cfg.latent.kl_step_reduction == "mean":
            kl_clique = kl_clique / cfg.num_latent_steps
        kl_term = kl_clique.sum() if cfg.latent.kl_reduction == "sum" else kl_clique.mean()
        collision = ade.new_zeros(())
        upair = dec.pair_dst < dec.pair_src
        if upair.any():
            pi, pj = dec.pair_dst[upair], dec.pair_src[upair]
            pos0, th0 = batch.pos0[t], batch.heading0[t]
            tr = dec.traj
            a_t, _, tl, _ = tr.shape
            pw, thw, _ = self._world_pose(tr.reshape(a_t, b * tl, 5), pos0, th0)
            pw, thw = pw.reshape(a_t, b, tl, 2), thw.reshape(a_t, b, tl)
            sz = batch.sizes[t]
            sdist = L.signed_distance(pw[pi], thw[pi], sz[pi][:, None, None], pw[pj], thw[pj], sz[pj][:, None, None])
            pen = L.collision_penalty(sdist, lc.collision_alpha, lc.collision_margin_m).mean(-1)  # [Pu, B]
            collision = (w.detach()[dec.pair_clique[upair]] * pen).sum() / max(a_t, 1)
        ranking = ade.new_zeros(())
        if lc.ranking_weight > 0:  # prior and posterior rank each clique's best decoded joint mode first
            fit_c = ade.new_zeros(c).index_add(0, dec.clique_of, has_fut.to(ade.dtype)) > 0
            ce = (L.best_mode_ranking(dec.score_p, clique_loss, dec.valid)
                  + L.best_mode_ranking(dec.score_q, clique_loss, dec.valid)) * fit_c.to(ade.dtype)
            ranking = ce.sum() / fit_c.sum().clamp(min=1)  # per clique, on the scale of the matching term
        kl_w = lc.kl.value(step)
        col_w = lc.collision.value(step)
        total = (lc.trajectory_weight * matching + lc.heading_weight * heading + kl_w * kl_term + col_w * collision
                 + lc.tracking_weight * tracking + lc.ranking_weight * ranking)
        with torch.no_grad():
            best = torch.where(dec.valid[dec.clique_of], ade, torch.full_like(ade, float("inf"))).min(-1).values
            min_ade = (best * has_fut).sum() / n_fut
        return {
            "total": total,
            "matching": matching,
            "heading": heading,
            "kl": kl,
            "collision": collision,
            "tracking": tracking,
            "ranking": ranking,
            "kl_weight": ade.new_tensor(kl_w),
            "reference_weight": ade.new_tensor(ref_w),
            "cvar_gamma": ade.new_tensor(gamma),
            "collision_weight": ade.new_tensor(col_w),
            "min_ade": min_ade,
        }

    def _agent_cvar_matching(self, w: Tensor, per_mode: Tensor, valid: Tensor, score_q: Tensor, clique_of: Tensor,
                             has_fut: Tensor, gamma: float) -> Tensor:
        """Sum over agents of the CVaR-weighted per-mode loss, each agent re-weighting its clique's joint-mode
        posterior ``w [C, B]`` by its own ``per_mode [A_t, B]`` loss (m); from ``gamma >= cvar_argmax_from``
        only the clique's most probable mode keeps the gradient of its loss."""
        lc = self.config.loss
        valid_a = valid[clique_of]  # [A_t, B]
        inf = torch.full_like(per_mode, float("inf"))
        wa = L.cvar_weights(w[clique_of], torch.where(valid_a, per_mode, inf), min(max(gamma, 1e-6), 1.0))
        if gamma >= lc.cvar_argmax_from:
            per_mode = L.fit_most_probable_only(per_mode, score_q[clique_of])
        per_mode = torch.where(valid_a, per_mode, torch.zeros_like(per_mode))
        return (wa * per_mode * has_fut[:, None].to(per_mode.dtype)).sum()

    def _empty_prediction(self, batch: CliqueBatch, num_modes: int) -> Prediction:
        dev = batch.device
        t, s = self.config.time.horizon_steps, self.config.num_latent_steps
        z = torch.zeros(0, dtype=torch.int64, device=dev)
        return Prediction(
            trajectories=torch.zeros((0, num_modes, t, 2), dtype=torch.float64, device=dev),
            headings=torch.zeros((0, num_modes, t), device=dev),
            probabilities=torch.zeros((0, num_modes), device=dev),
            mode_valid=torch.zeros((0, num_modes), dtype=torch.bool, device=dev),
            latents=torch.zeros((0, num_modes, s), dtype=torch.int64, device=dev),
            clique=z, clique_label=z, scene_index=z, timestep=z, scene_agent=z, agent_ids=[], scene_ids=[],
        )

    @torch.no_grad()
    def predict(self, batch: CliqueBatch, num_modes: int = 10) -> Prediction:
        """The ``num_modes`` most likely joint latent sequences per clique (beam search over latent steps,
        Hamming-diverse) decoded to world-frame trajectories, with probabilities normalised over the
        returned set (see :class:`Prediction`). With ``latent.eval_selection: endpoints`` or ``medoids`` they are
        instead picked from a larger beam by their endpoints, in pick order (see :class:`LatentConfig`)."""
        if num_modes < 1:
            raise ValueError(f"predict: num_modes must be >= 1, got {num_modes}")
        cfg = self.config
        if batch.num_cliques == 0:
            return self._empty_prediction(batch, num_modes)
        x, e_edges = self.encode(batch)
        by_endpoints = cfg.latent.eval_selection in ENDPOINT_RULES
        pool = (cfg.latent.eval_pool or candidate_pool(num_modes)) if by_endpoints else 0
        width = max(num_modes, cfg.latent.beam_width, pool)
        dec = self._decode(batch, x, e_edges, width, 0, train=False)
        score = dec.score_p  # [C, B]
        if by_endpoints:  # [C, N] in pick order: the endpoint medoid, then each the farthest from those before
            order = select_by_endpoints(dec.traj[:, :, -1, :2], dec.clique_of, score, num_modes,
                                        cfg.latent.eval_selection)
        else:
            order = torch.argsort(score, dim=1, descending=True, stable=True)[:, :num_modes]
        top = score.gather(1, order)
        nm = order.shape[1]
        valid = torch.isfinite(top)
        prob = torch.softmax(top, -1)
        prob = torch.where(valid, prob, torch.zeros_like(prob))
        t = dec.targets
        cl = dec.clique_of
        o_a = order[cl]  # [A_t, N]
        traj = torch.gather(dec.traj, 1, o_a[:, :, None, None].expand(-1, -1, dec.traj.shape[2], 5))
        pos0, th0 = batch.pos0[t], batch.heading0[t]
        world = frames.agent_to_world(traj[..., :2], pos0, th0, batch.anchor[batch.agent_item[t]])  # float64
        wx, wy = world[..., 0], world[..., 1]
        heading = frames.wrap_angle(th0[:, None, None] + traj[..., 2])
        lat = torch.gather(dec.zseq, 1, order[:, :, None, None].expand(-1, -1, dec.zseq.shape[2], dec.zseq.shape[3]))
        lat_a = lat[cl, :, :, dec.slot_of] if t.numel() else lat.new_zeros((0, nm, dec.zseq.shape[2]))
        if nm < num_modes:  # fewer hypotheses than asked (tiny K**n without temporal latents)
            pad = num_modes - nm
            wx = torch.cat([wx, wx[:, :1].expand(-1, pad, -1)], 1)
            wy = torch.cat([wy, wy[:, :1].expand(-1, pad, -1)], 1)
            heading = torch.cat([heading, heading[:, :1].expand(-1, pad, -1)], 1)
            lat_a = torch.cat([lat_a, lat_a[:, :1].expand(-1, pad, -1)], 1)
            prob = torch.cat([prob, prob.new_zeros((prob.shape[0], pad))], 1)
            valid = torch.cat([valid, valid.new_zeros((valid.shape[0], pad))], 1)
        item = batch.agent_item[t]
        return Prediction(
            trajectories=torch.stack([wx, wy], -1),
            headings=heading,
            probabilities=prob[cl],
            mode_valid=valid[cl],
            latents=lat_a,
            clique=cl,
            clique_label=batch.clique_label[cl],
            scene_index=batch.item_source[item],
            timestep=batch.item_t[item],
            scene_agent=batch.scene_agent[t],
            agent_ids=[batch.agent_ids[i] for i in t.tolist()],
            scene_ids=[batch.scene_ids[i] for i in item.tolist()],
        )
