"""Dynamics: known controls integrate to known positions (both models); controls stay bounded."""

from __future__ import annotations

import math

import torch

from simmf.model import dynamics as dyn


def _state(x: float, y: float, th: float, vx: float, vy: float) -> torch.Tensor:
    return torch.tensor([[x, y, th, vx, vy]], dtype=torch.float64)


def test_unicycle_constant_acceleration_straight_line() -> None:
    dt, a, v0 = 0.5, 1.5, 4.0
    s = _state(0.0, 0.0, 0.3, v0 * math.cos(0.3), v0 * math.sin(0.3))
    u = torch.tensor([[[a, 0.0]] * 8], dtype=torch.float64)
    out = dyn.rollout(s, torch.tensor([v0], dtype=torch.float64), u, torch.tensor([dyn.UNICYCLE]), dt)
    t = dt * torch.arange(1, 9, dtype=torch.float64)
    dist = v0 * t + 0.5 * a * t**2
    torch.testing.assert_close(out[0, :, 0], dist * math.cos(0.3))
    torch.testing.assert_close(out[0, :, 1], dist * math.sin(0.3))
    torch.testing.assert_close(torch.hypot(out[0, :, 3], out[0, :, 4]), v0 + a * t)


def test_unicycle_constant_turn_is_exact_circle() -> None:
    dt, v, w = 0.5, 5.0, 0.4
    s = _state(0.0, 0.0, 0.0, v, 0.0)
    u = torch.tensor([[[0.0, w]] * 8], dtype=torch.float64)
    out = dyn.rollout(s, torch.tensor([v], dtype=torch.float64), u, torch.tensor([dyn.UNICYCLE]), dt)
    t = dt * torch.arange(1, 9, dtype=torch.float64)
    r = v / w  # circle centred at (0, r)
    torch.testing.assert_close(out[0, :, 0], r * torch.sin(w * t))
    torch.testing.assert_close(out[0, :, 1], r * (1 - torch.cos(w * t)))
    torch.testing.assert_close(out[0, :, 2], w * t)


def test_unicycle_zero_speed_zero_control_stays_put() -> None:
    s = _state(1.0, 2.0, 0.5, 0.0, 0.0)
    out = dyn.rollout(s, torch.zeros(1, dtype=torch.float64), torch.zeros(1, 4, 2, dtype=torch.float64),
                      torch.tensor([dyn.UNICYCLE]), 0.5)
    torch.testing.assert_close(out[0, :, :3], torch.tensor([[1.0, 2.0, 0.5]] * 4, dtype=torch.float64))


def test_double_integrator_known_positions_and_heading() -> None:
    dt = 0.4
    s = _state(0.0, 0.0, 0.0, 1.0, 0.5)
    a = torch.tensor([0.5, -0.25], dtype=torch.float64)
    u = a.expand(1, 12, 2).clone()
    out = dyn.rollout(s, torch.tensor([1.118], dtype=torch.float64), u, torch.tensor([dyn.DOUBLE_INTEGRATOR]), dt)
    t = dt * torch.arange(1, 13, dtype=torch.float64)
    torch.testing.assert_close(out[0, :, 0], 1.0 * t + 0.5 * 0.5 * t**2)
    torch.testing.assert_close(out[0, :, 1], 0.5 * t + 0.5 * -0.25 * t**2)
    torch.testing.assert_close(out[0, :, 3], 1.0 + 0.5 * t)
    torch.testing.assert_close(out[0, :, 2], torch.atan2(out[0, :, 4], out[0, :, 3]))


def test_double_integrator_standing_keeps_heading_and_finite_gradient() -> None:
    s = _state(0.0, 0.0, 1.2, 0.0, 0.0).requires_grad_(True)
    u = torch.zeros(1, 3, 2, dtype=torch.float64, requires_grad=True)
    out = dyn.rollout(s, torch.zeros(1, dtype=torch.float64), u, torch.tensor([dyn.DOUBLE_INTEGRATOR]), 0.5)
    assert torch.allclose(out[0, :, 2], torch.tensor(1.2, dtype=torch.float64))
    out.sum().backward()
    assert s.grad is not None and u.grad is not None
    assert torch.isfinite(s.grad).all() and torch.isfinite(u.grad).all()


def test_mixed_step_dispatches_per_row() -> None:
    s = torch.cat([_state(0, 0, 0, 2, 0), _state(0, 0, 0, 2, 0)])
    u = torch.tensor([[1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    out, v = dyn.step(s, torch.tensor([2.0, 2.0], dtype=torch.float64), u,
                      torch.tensor([dyn.UNICYCLE, dyn.DOUBLE_INTEGRATOR]), 1.0)
    torch.testing.assert_close(out[0, :2], torch.tensor([2.5, 0.0], dtype=torch.float64))  # accelerate along x
    torch.testing.assert_close(out[1, :2], torch.tensor([2.0, 0.5], dtype=torch.float64))  # a_y = 1
    torch.testing.assert_close(v, torch.tensor([3.0, math.sqrt(5.0)], dtype=torch.float64))


def test_controls_are_bounded() -> None:
    raw = torch.tensor([[1e6, -1e6], [-3.0, 0.2], [0.0, 0.0]])
    lim = torch.tensor([[5.0, 1.0], [5.0, 1.0], [2.0, 2.0]])
    u = dyn.bound_controls(raw, lim)
    assert (u.abs() <= lim + 1e-6).all()
    torch.testing.assert_close(u[0], torch.tensor([5.0, -1.0]))
    assert u[2].abs().sum() == 0
