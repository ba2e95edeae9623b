"""Local encoders: node-history LSTMs (one per agent type), edge-history LSTMs (one per ordered type
pair), the map CNN, and the posterior's future encoder.

Shapes (``A`` agents, ``E`` edges, ``H`` history frames, ``T`` horizon steps):

* :class:`NodeHistoryEncoder`: ``hist [A, H, 5]``, ``hist_len [A]`` -> ``[A, Dh]``. Unicycle-type agents
  (vehicles, cyclists) see ``(x, y, speed, cos heading, sin heading)``, double-integrator agents
  (pedestrians) ``(x, y, vx, vy)`` (positions / ``position_scale_m``, velocities /
  ``velocity_scale_mps``), a per-type ``Linear -> ReLU`` lifts them to ``Dh``, a per-type LSTM reads the
  valid suffix and its output at the last valid frame is the encoding.
  Parameters per type: ``(F + 1) Dh + 8 Dh^2 + 8 Dh`` (``Dh = 32``: 8,640 with ``F = 5``, 8,608 with
  ``F = 4``; 25,888 for three types).
* :class:`EdgeHistoryEncoder`: ``edge_hist [E, H, 9]``, ``edge_len [E]`` -> ``[E, De]``, one pre-encoder +
  LSTM per ordered type pair (9 pairs for 3 types); :meth:`aggregate` averages each agent's incoming
  edges -> ``[A, De]`` (zeros for agents without clique mates). Parameters per pair: ``10 De + 8 De^2 + 8 De``
  (8,768 for ``De = 32``; 78,912 for nine pairs).
* :class:`MapEncoder`: ``maps [A, L, K, K]`` (0/1 uint8 -> float) -> ``[A, Dm]``: a 4 x 4 stride-4
  convolution (non-overlapping 2 m cells at 0.5 m/px), then 3 x 3 stride-2 convolutions (widths
  ``map_conv_channels``), LeakyReLU(0.2), adaptive average pooling to 4 x 4, ReLU(Linear) to ``Dm``.
  Default ``L = 5, K = 64``, widths ``(16, 32, 32)``: ``[A, 5, 64, 64] -> [A, 16, 16, 16] ->
  [A, 32, 8, 8] -> [A, 32, 4, 4] -> [A, 32]``; 31,600 parameters, about 0.8 MMAC per agent.
* :class:`FutureEncoder` (posterior only): ``fut [A, T, 5]``, ``fut_mask [A, T]`` -> per-step features
  ``[A, T, 2 Df]`` from a bidirectional GRU over ``(x, y, cos, sin, vx, vy, valid)``;
  :meth:`segments` turns them into one encoding per latent step ``[A, S, 2 Df]`` (forward state at the
  segment's end, backward state at its start). 12,928 parameters for ``Df = 32``.

Every layer is an attribute or inside ``nn.ModuleList`` / ``nn.ModuleDict``, so it is registered,
trained and moved by ``.to()`` (ScePT's plain-list layers were not).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from simmf.model.dynamics import UNICYCLE


def left_align(x: Tensor, length: Tensor) -> Tensor:
    """Move each row's valid suffix (its last ``length`` frames) to the front: ``[R, H, F]`` -> ``[R, H, F]``
    (the tail is padding from clamped indices and never read by :func:`last_output`)."""
    h = x.shape[1]
    idx = (h - length)[:, None] + torch.arange(h, device=x.device)[None, :]
    idx = idx.clamp(max=h - 1)
    return torch.gather(x, 1, idx[..., None].expand(-1, -1, x.shape[-1]))


def last_output(rnn: nn.LSTM | nn.GRU, x: Tensor, length: Tensor) -> Tensor:
    """Run a batch-first RNN on the left-aligned suffixes and return the output at frame ``length - 1``
    (``[R, D]``). Equal to running it on the suffix alone, because the RNN is causal."""
    if x.shape[0] == 0:
        return x.new_zeros((0, rnn.hidden_size))
    out, _ = rnn(left_align(x, length))
    idx = (length - 1).clamp(min=0)
    return out[torch.arange(x.shape[0], device=x.device), idx]


class NodeHistoryEncoder(nn.Module):
    """Per-type node-history encoder (see module docstring)."""

    def __init__(self, type_codes: tuple[int, ...], dynamics: tuple[int, ...], hidden: int, pos_scale: float,
                 vel_scale: float, dropout: float) -> None:
        super().__init__()
        self.type_codes = type_codes
        self.dynamics = dynamics
        self.pos_scale, self.vel_scale = pos_scale, vel_scale
        self.hidden = hidden
        self.pre = nn.ModuleList(
            nn.Sequential(nn.Linear(5 if d == UNICYCLE else 4, hidden), nn.ReLU()) for d in dynamics
        )
        self.lstm = nn.ModuleList(nn.LSTM(hidden, hidden, batch_first=True) for _ in type_codes)
        self.drop = nn.Dropout(dropout)

    def features(self, hist: Tensor, unicycle: bool) -> Tensor:
        p = hist[..., 0:2] / self.pos_scale
        v = hist[..., 3:5] / self.vel_scale
        if unicycle:
            speed = torch.sqrt((hist[..., 3:5] ** 2).sum(-1, keepdim=True) + 1e-12) / self.vel_scale
            return torch.cat([p, speed, torch.cos(hist[..., 2:3]), torch.sin(hist[..., 2:3])], -1)
        return torch.cat([p, v], -1)

    def forward(self, hist: Tensor, hist_len: Tensor, types: Tensor) -> Tensor:
        out = hist.new_zeros((hist.shape[0], self.hidden))
        for k, (code, dyn) in enumerate(zip(self.type_codes, self.dynamics, strict=True)):
            sel = torch.nonzero(types == code).reshape(-1)
            if sel.numel() == 0:
                continue
            x = self.pre[k](self.features(hist[sel], dyn == UNICYCLE))
            out = out.index_copy(0, sel, last_output(self._rnn(k), x, hist_len[sel]))
        return self.drop(out)

    def _rnn(self, k: int) -> nn.LSTM:
        rnn = self.lstm[k]
        assert isinstance(rnn, nn.LSTM)
        return rnn


class EdgeHistoryEncoder(nn.Module):
    """Per ordered type pair edge-history encoder (see module docstring)."""

    scale: Tensor

    def __init__(self, type_codes: tuple[int, ...], in_features: int, hidden: int, pos_scale: float,
                 vel_scale: float, dropout: float) -> None:
        super().__init__()
        self.type_codes = type_codes
        self.hidden = hidden
        nt = len(type_codes)
        scale = torch.tensor([pos_scale, pos_scale, vel_scale, vel_scale, 1.0, 1.0, pos_scale, 5.0, 5.0])
        if in_features != scale.numel():
            raise ValueError(f"edge features: expected {scale.numel()}, got {in_features}")
        self.register_buffer("scale", scale, persistent=False)
        self.pre = nn.ModuleList(
            nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU()) for _ in range(nt * nt)
        )
        self.lstm = nn.ModuleList(nn.LSTM(hidden, hidden, batch_first=True) for _ in range(nt * nt))
        self.drop = nn.Dropout(dropout)

    def pair_index(self, dst_types: Tensor, src_types: Tensor, type_index: Tensor) -> Tensor:
        nt = len(self.type_codes)
        return type_index[dst_types] * nt + type_index[src_types]

    def forward(self, edge_hist: Tensor, edge_len: Tensor, pair: Tensor) -> Tensor:
        out = edge_hist.new_zeros((edge_hist.shape[0], self.hidden))
        if edge_hist.shape[0] == 0:
            return out
        x_all = edge_hist / self.scale
        for k in torch.unique(pair).tolist():
            sel = torch.nonzero(pair == k).reshape(-1)
            x = self.pre[k](x_all[sel])
            rnn = self.lstm[k]
            assert isinstance(rnn, nn.LSTM)
            out = out.index_copy(0, sel, last_output(rnn, x, edge_len[sel]))
        return self.drop(out)

    @staticmethod
    def aggregate(enc: Tensor, dst: Tensor, num_agents: int) -> Tensor:
        """Mean of edge encodings ``[E, De]`` per destination agent -> ``[A, De]`` (zeros when none)."""
        s = enc.new_zeros((num_agents, enc.shape[1])).index_add(0, dst, enc)
        c = enc.new_zeros(num_agents).index_add(0, dst, torch.ones_like(dst, dtype=enc.dtype))
        return s / c.clamp(min=1.0)[:, None]


class MapEncoder(nn.Module):
    """Map CNN (see module docstring)."""

    def __init__(self, in_channels: int, conv_channels: tuple[int, ...], out_dim: int, dropout: float) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = in_channels
        for i, c in enumerate(conv_channels):
            if i == 0:  # non-overlapping 4 x 4 px cells (2 m x 2 m at 0.5 m/px)
                layers += [nn.Conv2d(c_in, c, 4, stride=4), nn.LeakyReLU(0.2)]
            else:
                layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.LeakyReLU(0.2)]
            c_in = c
        layers.append(nn.AdaptiveAvgPool2d(4))
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Linear(c_in * 16, out_dim)
        self.drop = nn.Dropout(dropout)
        self.out_dim = out_dim

    def forward(self, maps: Tensor) -> Tensor:
        if maps.shape[0] == 0:
            return maps.new_zeros((0, self.out_dim), dtype=torch.float32)
        x = maps.to(torch.float32)  # 0/1 channels (an affine rescaling would only be absorbed by conv 1)
        return self.drop(torch.relu(self.fc(self.conv(x).flatten(1))))


class FutureEncoder(nn.Module):
    """Posterior future encoder (see module docstring)."""

    def __init__(self, hidden: int, pos_scale: float, vel_scale: float) -> None:
        super().__init__()
        self.pos_scale, self.vel_scale = pos_scale, vel_scale
        self.pre = nn.Sequential(nn.Linear(7, hidden), nn.ReLU())
        self.rnn = nn.GRU(hidden, hidden, batch_first=True, bidirectional=True)
        self.hidden = hidden

    def forward(self, fut: Tensor, fut_mask: Tensor) -> Tensor:
        m = fut_mask[..., None].to(fut.dtype)
        x = torch.cat(
            [fut[..., 0:2] / self.pos_scale, torch.cos(fut[..., 2:3]), torch.sin(fut[..., 2:3]),
             fut[..., 3:5] / self.vel_scale, m],
            -1,
        ) * torch.cat([m.expand(-1, -1, 6), torch.ones_like(m)], -1)
        out, _ = self.rnn(self.pre(x))
        return out  # [A, T, 2 Df]

    def segments(self, steps: Tensor, steps_per_latent: int, num_latent: int) -> Tensor:
        """Per-step features ``[A, T, 2 Df]`` -> per-latent-step encodings ``[A, S, 2 Df]``."""
        t = steps.shape[1]
        ends = [min((s + 1) * steps_per_latent, t) - 1 for s in range(num_latent)]
        starts = [s * steps_per_latent for s in range(num_latent)]
        fwd = steps[:, ends, : self.hidden]
        bwd = steps[:, starts, self.hidden:]
        return torch.cat([fwd, bwd], -1)
