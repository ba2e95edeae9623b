"""Constant-velocity (CV) baseline.

For each agent, ``l`` is its last valid history step and ``l2`` the valid step before it. The velocity is
``(p[l] - p[l2]) / ((l - l2) * dt)``: a backward difference of the last two *valid* positions, never a
central difference (which would read the future). With a single valid step the stored ``vx, vy`` are
used. The forecast step ``j = 1..T`` lies ``tau_j = (H - 1 - l + j) * dt`` seconds after the last
observation (gaps before the current step are bridged), at ``p[l] + s_m * v * tau_j`` for each speed
scale ``s_m`` (mode ``m``). The heading is the direction of ``v`` when ``|v| >= min_speed``, the last
observed heading otherwise, and stays constant.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from simmf.baselines.kinematic import (
    F64,
    HEADING,
    I64,
    VX,
    VY,
    B,
    KinematicForecast,
    X,
    Y,
    check_history,
    mode_probs,
    recent_valid_steps,
    wrap,
)


def last_two_velocity(states: F64, valid: B, dt: float) -> tuple[F64, I64, I64]:
    """``(velocity [A, 2] m/s, last valid step [A] (-1 if none), valid steps counted [A] (0..2))``.

    Backward difference of the last two valid positions; stored ``vx, vy`` with one valid step; NaN
    without any."""
    a = states.shape[0]
    idx, count = recent_valid_steps(valid, 2)
    rows = np.arange(a)
    last = idx[:, 0]
    vel = np.full((a, 2), np.nan)
    one = count == 1
    vel[one] = states[rows[one], last[one]][:, [VX, VY]]
    two = count == 2
    if two.any():
        l1, l2 = idx[two, 0], idx[two, 1]
        d = states[rows[two], l1][:, [X, Y]] - states[rows[two], l2][:, [X, Y]]
        vel[two] = d / ((l1 - l2)[:, None] * dt)
    return vel, last, count


def constant_velocity_predict(
    history_states: ArrayLike,
    valid: ArrayLike,
    horizon_steps: int,
    dt: float,
    speed_scales: Sequence[float] = (1.0,),
    min_speed: float = 0.5,
    scale_sigma: float = 0.25,
) -> KinematicForecast:
    """Constant-velocity forecast (module docstring).

    Args:
        history_states: ``[A, H, 5]`` = x, y (m), heading (rad), vx, vy (m/s); last index = current time.
        valid: ``[A, H]`` bool.
        horizon_steps: ``T`` future steps. dt: step (s).
        speed_scales: one mode per factor applied to the velocity; ``(1.0,)`` gives the plain CV baseline.
        min_speed: m/s below which the heading is the last observed heading.
        scale_sigma: mode probabilities are ``exp(-(s - 1)^2 / (2 sigma^2))``, normalised.

    Returns:
        :class:`KinematicForecast` with ``positions [A, K, T, 2]``, ``headings [A, K, T]``, ``probs [A, K]``.
    """
    s, v = check_history(history_states, valid, horizon_steps, dt)
    scales = np.asarray(list(speed_scales), dtype=np.float64)
    if scales.ndim != 1 or scales.size == 0 or not np.isfinite(scales).all():
        raise ValueError(f"'speed_scales' must be a non-empty sequence of finite factors, got {speed_scales!r}")
    a, h, _ = s.shape
    vel, last, count = last_two_velocity(s, v, dt)
    rows = np.arange(a)
    has = count > 0
    p0 = np.full((a, 2), np.nan)
    p0[has] = s[rows[has], last[has]][:, [X, Y]]
    h_last = np.full(a, np.nan)
    h_last[has] = s[rows[has], last[has], HEADING]
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed >= min_speed
    heading = np.where(moving, np.arctan2(vel[:, 1], vel[:, 0]), h_last)
    tau = ((h - 1 - last)[:, None] + np.arange(1, horizon_steps + 1)[None]) * dt  # [A, T]
    disp = vel[:, None, None, :] * scales[None, :, None, None] * tau[:, None, :, None]  # [A, K, T, 2]
    positions = p0[:, None, None, :] + disp
    headings = np.broadcast_to(wrap(heading)[:, None, None], positions.shape[:3]).copy()
    probs = np.broadcast_to(mode_probs(scales - 1.0, scale_sigma), (a, scales.size)).copy()
    return KinematicForecast(positions, headings, probs)
