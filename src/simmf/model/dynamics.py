"""Agent dynamics the policy's controls are rolled through (no parameters).

Every agent carries the same state layout in its own frame at the current time (the frame of
:mod:`simmf.model.batch`): ``[..., 5] = x, y (m), heading (rad), vx, vy (m/s)``.

* **Unicycle** (vehicles, cyclists), control ``[a (m/s^2), omega (rad/s)]``, speed ``v`` (m/s,
  signed along the heading):

  ``v' = v + a dt``, ``theta' = theta + omega dt``,
  ``p' = p + (v + a dt / 2) dt sinc(omega dt / 2) [cos, sin](theta + omega dt / 2)``.

  The displacement is the exact chord of the arc for constant speed and yaw rate, and exact for
  constant acceleration on a straight line; otherwise second-order accurate.
* **Double integrator** (pedestrians), control ``[a_x, a_y]`` (m/s^2, same frame):
  ``p' = p + v dt + a dt^2 / 2``, ``v' = v + a dt`` (exact for constant acceleration). The heading
  follows the velocity when the speed exceeds ``min_speed`` and is held otherwise.

Controls are bounded by :func:`bound_controls` (``tanh`` squashing times per-row limits).
"""

from __future__ import annotations

import torch
from torch import Tensor

UNICYCLE = 0
DOUBLE_INTEGRATOR = 1


def bound_controls(raw: Tensor, limits: Tensor) -> Tensor:
    """``tanh(raw) * limits``: raw outputs ``[..., 2]`` to controls within ``[-limits, limits]``."""
    return torch.tanh(raw) * limits


def unicycle_step(state: Tensor, speed: Tensor, control: Tensor, dt: float) -> tuple[Tensor, Tensor]:
    """One unicycle step. ``state [..., 5]``, ``speed [...]`` (m/s), ``control [..., 2]`` -> ``(state', speed')``."""
    a, w = control[..., 0], control[..., 1]
    theta = state[..., 2]
    mid = theta + 0.5 * w * dt
    dist = (speed + 0.5 * a * dt) * dt * torch.sinc(0.5 * w * dt / torch.pi)
    x = state[..., 0] + dist * torch.cos(mid)
    y = state[..., 1] + dist * torch.sin(mid)
    v = speed + a * dt
    th = theta + w * dt
    out = torch.stack([x, y, th, v * torch.cos(th), v * torch.sin(th)], dim=-1)
    return out, v


def _safe_atan2(y: Tensor, x: Tensor, fallback: Tensor, min_norm: float) -> Tensor:
    n2 = x * x + y * y
    ok = n2 > min_norm * min_norm
    xs = torch.where(ok, x, torch.ones_like(x))
    ys = torch.where(ok, y, torch.zeros_like(y))
    return torch.where(ok, torch.atan2(ys, xs), fallback)


def double_integrator_step(state: Tensor, control: Tensor, dt: float, min_speed: float = 0.2) -> tuple[
        Tensor, Tensor]:
    """One double-integrator step. ``state [..., 5]``, ``control [..., 2]`` -> ``(state', speed')``."""
    vx, vy = state[..., 3], state[..., 4]
    ax, ay = control[..., 0], control[..., 1]
    x = state[..., 0] + vx * dt + 0.5 * ax * dt * dt
    y = state[..., 1] + vy * dt + 0.5 * ay * dt * dt
    nvx, nvy = vx + ax * dt, vy + ay * dt
    th = _safe_atan2(nvy, nvx, state[..., 2], min_speed)
    speed = torch.sqrt(nvx * nvx + nvy * nvy + 1e-12)
    return torch.stack([x, y, th, nvx, nvy], dim=-1), speed


def step(state: Tensor, speed: Tensor, control: Tensor, model: Tensor, dt: float) -> tuple[Tensor, Tensor]:
    """Mixed step: rows with ``model == UNICYCLE`` use the unicycle, the others the double integrator.

    ``state [R, 5]``, ``speed [R]``, ``control [R, 2]``, ``model [R]`` (int) -> ``(state' [R, 5], speed' [R])``.
    """
    su, vu = unicycle_step(state, speed, control, dt)
    sd, vd = double_integrator_step(state, control, dt)
    uni = model == UNICYCLE
    return torch.where(uni[..., None], su, sd), torch.where(uni, vu, vd)


def rollout(state0: Tensor, speed0: Tensor, controls: Tensor, model: Tensor, dt: float) -> Tensor:
    """Integrate controls ``[R, T, 2]`` from ``state0 [R, 5]`` -> states ``[R, T, 5]`` after each step."""
    out = []
    s, v = state0, speed0
    for k in range(controls.shape[1]):
        s, v = step(s, v, controls[:, k], model, dt)
        out.append(s)
    return torch.stack(out, dim=1)


def initial_speed(state: Tensor, model: Tensor) -> Tensor:
    """Speed (m/s) of ``state [R, 5]``: ``|v|`` (the paper's ``nu`` = L2 norm of ``(vx, vy)``)."""
    del model
    return torch.sqrt(state[..., 3] ** 2 + state[..., 4] ** 2 + 1e-12)
