"""Closed-loop policy decoder conditioned on the current latent ``z_t``.

Rows are (agent, hypothesis) pairs, ``R = A_t * B``; pairs are (ordered clique pair, hypothesis),
``Pr = E_c * B``. At every policy step, for every row:

1. ego features ``[R, 7]`` of the current predicted state in the agent's frame at ``t``:
   ``x, y`` / pos_scale, ``cos, sin`` heading, ``vx, vy, speed`` / vel_scale;
2. interaction: each clique neighbour's current predicted state relative to the agent (pair
   features ``[Pr, 9 + NT]``: :func:`~simmf.model.attention.relative_geometry`, neighbour size / 5 m,
   neighbour type one-hot) -> ``phi = MLP`` ``[Pr, Di]``, additive attention with the GRU state as
   query (segment softmax over the row's neighbours: no padding, zeros when alone) -> ``[R, Di]``;
3. ``h' = GRUCell([ego, one-hot z_t, interaction, ctx], h)`` with ``ctx = ReLU(Linear(x))`` the static
   encoding and ``h_0 = tanh(Linear(x))``; with ``static_context`` off (ScePT's obs LSTM) the input has no
   ``ctx`` and ``h_0 = tanh(Linear(ego_0))``, a map of the current state;
4. raw controls ``[R, 2]`` from a per-dynamics head ``MLP([h', ego])``; the model bounds them
   (``tanh * limits``) and integrates them (:mod:`simmf.model.dynamics`).

With the **guide** on (ScePT's guide GRU, ``PolicyConfig.guide``), a second GRU cell ``g`` (width
``Hg``) runs one step ahead of the policy: ``g' = GRUCell([ctx, one-hot z_t], g)`` with
``g_0 = tanh(Linear(x))`` (``tanh(Linear([x, one-hot z_0]))`` with ``guide_h0_latent``, ScePT's) and the
reference waypoint ``w_t = Linear(g') * pos_scale`` (agent frame at
``t``, m; with ``guide_output: velocity_residual`` the output is a velocity offset from the current velocity,
integrated: ``w_t = w_{t-1} + (v_0 + Linear(g') * vel_scale) dt``). The policy's GRU input and head then
also take the offsets ``(w_{t-1} - p, w_t - p) / pos_scale`` ``[R, 4]`` from the current predicted position
``p`` (``w_{-1} = 0``, the start). With ``z_to_head`` the one-hot ``z_t`` enters the action head as well.

The GRU state ``h`` is also "what has been decoded so far" for the next latent step's potentials.
Parameters (defaults ``x = 196, H = 64, Di = 32, K = 4``, hidden ``(64,)``): 72,516 (60,228 with
``x = 100``, i.e. without attention); the GRU cell is 33,216 of them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from simmf.model.attention import segment_softmax
from simmf.model.latent import mlp

EGO_FEATURES = 7
#: Guide features of a row: offsets (m / pos_scale) to the previous and the next reference waypoint.
GUIDE_FEATURES = 4


def gru_cell_update(cell: nn.GRUCell, gates_in: Tensor, h: Tensor) -> Tensor:
    """``cell``'s update ``h' [R, Hc]`` from precomputed input gates ``gates_in = W_ih x + b_ih [R, 3 Hc]`` (gates in
    PyTorch's order: reset, update, new) and the state ``h [R, Hc]``: the same function as ``cell(x, h)``, for
    inputs whose gates are (partly) computed once and reused over several steps."""
    i_r, i_u, i_n = gates_in.chunk(3, -1)
    h_r, h_u, h_n = F.linear(h, cell.weight_hh, cell.bias_hh).chunk(3, -1)
    reset, update = torch.sigmoid(i_r + h_r), torch.sigmoid(i_u + h_u)
    new = torch.tanh(i_n + reset * h_n)
    return new + update * (h - new)  # (1 - update) * new + update * h


def guide_waypoint(raw: Tensor, prev_wp: Tensor, v0: Tensor, dt: float, output: str, pos_scale: float,
                   vel_scale: float) -> Tensor:
    """The guide's output layer ``raw [R, 2]`` -> the step's waypoint ``[R, 2]`` (agent frame, m), by
    ``PolicyConfig.guide_output``: ``raw * pos_scale`` (``"position"``, ScePT's) or, from the previous waypoint
    ``prev_wp [R, 2]`` and the current velocity ``v0 [R, 2]`` (m/s), ``prev_wp + (v0 + raw * vel_scale) * dt``
    (``"velocity_residual"``)."""
    if output == "velocity_residual":
        return prev_wp + (v0 + raw * vel_scale) * dt
    return raw * pos_scale


def ego_features(state: Tensor, speed: Tensor, pos_scale: float, vel_scale: float) -> Tensor:
    """``state [R, 5]`` (x, y, heading, vx, vy), ``speed [R]`` -> ``[R, 7]``."""
    return torch.cat(
        [state[:, 0:2] / pos_scale, torch.cos(state[:, 2:3]), torch.sin(state[:, 2:3]), state[:, 3:5] / vel_scale,
         speed[:, None] / vel_scale],
        -1,
    )


class ClosedLoopPolicy(nn.Module):
    """See module docstring."""

    def __init__(self, x_dim: int, pair_dim: int, num_categories: int, hidden: int, interaction_hidden: int,
                 mlp_hidden: tuple[int, ...], num_dynamics: int, guide_hidden: int = 0, z_to_head: bool = False,
                 head_frozen_middle: bool = False, static_context: bool = True, guide_h0_latent: bool = False) -> None:
        super().__init__()
        self.hidden = hidden
        self.static_context = static_context
        self.ctx_width = hidden if static_context else 0  # columns of the static context in the GRU input
        self.h0 = nn.Linear(x_dim if static_context else EGO_FEATURES, hidden)
        self.ctx = nn.Linear(x_dim, hidden)
        self.phi = mlp([pair_dim, interaction_hidden, interaction_hidden])
        self.att_q = nn.Linear(hidden, interaction_hidden)
        self.att_k = nn.Linear(interaction_hidden, interaction_hidden, bias=False)
        self.att_w = nn.Linear(interaction_hidden, 1, bias=False)
        self.guided = guide_hidden > 0
        self.z_to_head = z_to_head
        g_dim = GUIDE_FEATURES if self.guided else 0
        self.gru = nn.GRUCell(EGO_FEATURES + num_categories + interaction_hidden + self.ctx_width + g_dim, hidden)
        head_in = hidden + EGO_FEATURES + g_dim + (num_categories if z_to_head else 0)
        self.heads = nn.ModuleList(mlp([head_in, *mlp_hidden, 2]) for _ in range(num_dynamics))
        if head_frozen_middle:  # PolicyConfig.head_frozen_middle: ScePT's untrained simplelinear middle layers
            for layer in self.head_middle_layers():
                layer.requires_grad_(False)
        self.interaction_hidden = interaction_hidden
        self.guide_h0_latent = guide_h0_latent and self.guided
        if self.guided:
            self.guide_h0 = nn.Linear(x_dim + (num_categories if self.guide_h0_latent else 0), guide_hidden)
            self.guide_gru = nn.GRUCell(hidden + num_categories, guide_hidden)
            self.guide_out = nn.Linear(guide_hidden, 2)

    def head_middle_layers(self) -> list[nn.Linear]:
        """The action heads' hidden-to-hidden Linear layers (all but each head's first and last)."""
        return [m for head in self.heads for m in [m for m in head.modules() if isinstance(m, nn.Linear)][1:-1]]

    def guide_initial_state(self, x: Tensor, z_onehot: Tensor | None = None) -> Tensor:
        """Static encodings ``x [U, Dx]`` (and, with ``guide_h0_latent``, the first latent step's one-hot
        ``z_onehot [U, K]``) -> guide state ``g_0 [U, Hg]``."""
        if self.guide_h0_latent:
            if z_onehot is None:
                raise ValueError("ClosedLoopPolicy: guide_h0_latent needs the first latent step's z_onehot")
            x = torch.cat([x, z_onehot], -1)
        return torch.tanh(self.guide_h0(x))

    def guide_input_gates(self, ctx: Tensor, agent: Tensor, z: Tensor) -> Tensor:
        """The guide GRU's input gates ``W_ih [ctx, one-hot z] + b_ih`` ``[U, 3 Hg]`` of rows (agent ``agent [U]``,
        category ``z [U]``) from the static context ``ctx [A, H]``. The guide's input is constant over a latent
        segment, so this is computed once per segment, its ``ctx`` part once per agent and its ``z`` part as a
        column lookup, instead of a ``[U, H + K] x [H + K, 3 Hg]`` product at every step."""
        h = ctx.shape[-1]
        w_ih = self.guide_gru.weight_ih  # [3 Hg, H + K], gates in PyTorch's order (reset, update, new)
        per_agent = F.linear(ctx, w_ih[:, :h], self.guide_gru.bias_ih)  # [A, 3 Hg]
        return per_agent[agent] + w_ih[:, h:].t()[z]

    def guide_step(self, g: Tensor, gates_in: Tensor) -> tuple[Tensor, Tensor]:
        """One guide step from precomputed input gates: ``g [R, Hg]``, ``gates_in [R, 3 Hg]``
        (:meth:`guide_input_gates`) -> (the output layer's ``Linear(g') [R, 2]``, unscaled; ``g' [R, Hg]``).
        The model turns the output into a waypoint (``PolicyConfig.guide_output``)."""
        g = gru_cell_update(self.guide_gru, gates_in, g)
        return self.guide_out(g), g

    def static_input_gates(self, z_onehot: Tensor, ctx: Tensor, agent_of_row: Tensor) -> Tensor:
        """The policy GRU's input gates of the inputs that stay fixed over a latent segment, ``[R, 3 H]``: the
        latent ``z_onehot [R, K]`` and the static context ``ctx [A, H]`` of each row's agent ``agent_of_row [R]``
        (plus ``b_ih``). :meth:`forward` adds the gates of the per-step inputs."""
        w = self.gru.weight_ih  # [3 H, Dg]; columns: ego, z, interaction, ctx (if static_context), guide offsets
        k, c0 = z_onehot.shape[-1], EGO_FEATURES + z_onehot.shape[-1] + self.interaction_hidden
        z_gates = F.linear(z_onehot, w[:, EGO_FEATURES:EGO_FEATURES + k], self.gru.bias_ih)  # [R, 3 H]
        if not self.static_context:
            return z_gates
        return F.linear(ctx, w[:, c0:c0 + self.hidden])[agent_of_row] + z_gates

    def initial_state(self, x: Tensor, ego0: Tensor) -> tuple[Tensor, Tensor]:
        """Static encodings ``x [A, Dx]`` and ego features of the current state ``ego0 [A, 7]`` -> (``h_0 [A, H]``,
        ``ctx [A, H]``). ``h_0`` is a map of ``x`` with ``static_context``, of ``ego0`` without (ScePT's obs LSTM
        starts from the current state)."""
        return torch.tanh(self.h0(x if self.static_context else ego0)), torch.relu(self.ctx(x))

    def interaction(self, h: Tensor, pair_feats: Tensor, dst: Tensor) -> Tensor:
        """Attention summary ``[R, Di]`` of the neighbours ``pair_feats [Pr, Dp]`` of rows ``dst [Pr]``."""
        out = h.new_zeros((h.shape[0], self.interaction_hidden))
        if dst.numel() == 0:
            return out
        phi = self.phi(pair_feats)
        s = self.att_w(torch.tanh(self.att_q(h)[dst] + self.att_k(phi))).squeeze(-1)
        w = segment_softmax(s, dst, h.shape[0])
        return out.index_add(0, dst, w[:, None] * phi)

    def forward(self, h: Tensor, ego: Tensor, z_onehot: Tensor, static_gates: Tensor, pair_feats: Tensor,
                pair_dst: Tensor, dyn: Tensor, guide_feats: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """One step: rows' GRU state ``h [R, H]``, ``ego [R, 7]``, ``z_onehot [R, K]``, the gates of the segment's
        fixed inputs ``static_gates [R, 3 H]`` (:meth:`static_input_gates`), pair features ``[Pr, Dp]`` of rows
        ``pair_dst [Pr]``, dynamics id ``dyn [R]``, guide offsets ``guide_feats [R, 4]`` (required when guided)
        -> (raw controls ``[R, 2]``, ``h' [R, H]``). The GRU input is ``[ego, z, interaction, ctx, guide]`` (no ``ctx``
        without ``static_context``)."""
        inter = self.interaction(h, pair_feats, pair_dst)
        extra = []
        if self.guided:
            if guide_feats is None:
                raise ValueError("ClosedLoopPolicy: guide_feats are required when the guide is on")
            extra = [guide_feats]
        w = self.gru.weight_ih
        c_inter = EGO_FEATURES + z_onehot.shape[-1]
        c_guide = c_inter + self.interaction_hidden + self.ctx_width
        w_step = torch.cat([w[:, :EGO_FEATURES], w[:, c_inter:c_inter + self.interaction_hidden], w[:, c_guide:]], 1)
        h = gru_cell_update(self.gru, static_gates + F.linear(torch.cat([ego, inter, *extra], -1), w_step), h)
        inp = torch.cat([h, ego, *extra, *([z_onehot] if self.z_to_head else [])], -1)
        if len(self.heads) == 1:
            return self.heads[0](inp), h
        raw = inp.new_zeros((inp.shape[0], 2))
        for d, head in enumerate(self.heads):  # each dynamics' head on its own rows only
            idx = (dyn == d).nonzero().squeeze(-1)
            if idx.numel():
                raw = raw.index_copy(0, idx, head(inp[idx]))
            else:  # unused here: a zero gradient (not None), so the optimiser treats every head alike
                raw = raw + 0.0 * head(inp[:1]).sum()
        return raw, h
