"""The decoder lab's ScePT single-agent path (``scripts/eth_ucy_decoder_lab.py``): dynamics, bounds, frozen layers."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch


def _lab() -> ModuleType:
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("eth_ucy_decoder_lab", root / "scripts" / "eth_ucy_decoder_lab.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _histories(w: int) -> torch.Tensor:
    """``[W, 8, 5]`` straight walks ending at the origin (agent frame: x, y, heading, vx, vy)."""
    g = torch.Generator().manual_seed(0)
    v = torch.rand((w, 2), generator=g) * 1.5
    t = torch.arange(-7, 1, dtype=torch.float32) * 0.4
    pos = t[None, :, None] * v[:, None, :]
    head = torch.atan2(v[:, 1], v[:, 0])[:, None, None].expand(w, 8, 1)
    return torch.cat([pos, head, v[:, None, :].expand(w, 8, 2)], -1)


def test_scept_single_rollout_is_a_bounded_double_integrator_from_the_current_state() -> None:
    lab = _lab()
    torch.manual_seed(0)
    net = lab.ScePTSingle(6, 12, 0.4).eval()
    hist = _histories(5)
    with torch.no_grad():
        roll, wp, tracking = net(hist)
    assert roll.shape == wp.shape == (5, 6, 12, 2)
    dt = 0.4
    # rebuild the accelerations from the positions: p_t = p_{t-1} + (v_{t-1} + a_t dt / 2) dt, v_t = v_{t-1} + a_t dt
    p_prev, v_prev = torch.zeros(5, 6, 2), hist[:, None, -1, 3:5].expand(5, 6, 2)
    for t in range(12):
        a = ((roll[:, :, t] - p_prev) / dt - v_prev) * 2 / dt
        assert float(a.abs().max()) <= lab.SCEPT_ACC_LIMIT + 1e-3  # tanh * 5 m/s^2
        p_prev, v_prev = roll[:, :, t], v_prev + a * dt
    assert float(tracking) >= 0.0
    # the modes differ only through z: different categories give different guides
    assert float((wp[:, 0] - wp[:, 1]).abs().max()) > 1e-4


def test_scept_single_middle_layers_stay_untrained() -> None:
    lab = _lab()
    torch.manual_seed(1)
    net = lab.ScePTSingle(6, 12, 0.4)
    middle = [m for layers in (net.pre, net.action) for m in lab._linears(layers)[1:-1]]
    assert [tuple(m.weight.shape) for m in middle] == [(32, 64), (64, 128)]  # pre-encoder 64 -> 32, action 128 -> 64
    frozen = [m.weight.detach().clone() for m in middle]
    trained = lab._linears(net.action)[0].weight.detach().clone()
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-2)
    roll, wp, tracking = net(_histories(8))
    (roll.square().mean() + wp.square().mean() + tracking).backward()
    opt.step()
    assert all(torch.equal(a, m.weight) for a, m in zip(frozen, middle, strict=True))
    assert not torch.equal(trained, lab._linears(net.action)[0].weight)


@pytest.mark.parametrize("decoder", ["mlp", "scept_single"])
def test_lab_decoders_train_and_score_on_toy_windows(decoder: str) -> None:
    """A few steps on toy windows: finite scores, the lone-agent subset scored on its own."""
    lab = _lab()
    hist = _histories(40)
    fut = hist[:, -1:, 3:5] * (torch.arange(1, 13, dtype=torch.float32) * 0.4)[None, :, None]  # constant velocity
    alone = torch.arange(40) % 2 == 0
    ade, fde, ade_alone, fde_alone, wall = lab.train_and_score(decoder, 0, 3, 6, 0.4, (hist, fut), (hist, fut), alone)
    assert all(x == x and x >= 0 for x in (ade, fde, ade_alone, fde_alone, wall))  # finite, not NaN
