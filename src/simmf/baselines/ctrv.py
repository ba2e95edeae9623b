"""Constant turn rate and velocity (CTRV) baseline.

Estimation, from the ``window`` most recent valid history steps ``w_0 > w_1 > ...`` (``w_0 = l``, the last
valid step; only past steps are read):

* yaw rate ``omega``:

  - ``yaw_rate_source="heading"`` (default): total wrapped heading change over the window divided by
    its duration, ``sum_i wrap(h[w_i] - h[w_{i+1}]) / ((w_0 - w_last) dt)``;
  - ``"motion"``: the same with the directions of the chords between consecutive valid positions
    (needs three valid steps), timed at the chord midpoints;

  set to 0 when the agent is slower than ``min_speed`` or fewer than two (three) steps are valid, then
  clipped to ``[-max_yaw_rate, max_yaw_rate]`` rad/s.
* heading ``theta_0`` and speed ``v`` at ``l``: the chord ``c = p[w_0] - p[w_1]`` over ``dt_c`` seconds
  points along the heading at the chord's middle on a circular arc, so ``theta_0 = atan2(c) + omega dt_c
  / 2`` and ``v = |c| / dt_c * (omega dt_c / 2) / sin(omega dt_c / 2)`` (exact on arcs). Agents below
  ``min_speed`` (or with one valid step, which uses the stored velocity) keep ``omega = 0`` and reduce to
  the constant-velocity baseline, with the last observed heading.

Propagation over ``tau = (H - 1 - l + j) dt``, ``j = 1..T``: ``theta = theta_0 + omega tau``;
``p = p[l] + v / omega * [sin(theta) - sin(theta_0), cos(theta_0) - cos(theta)]`` (straight line when
``|omega| < 1e-9``). ``yaw_rate_offsets`` add modes with ``omega + offset`` (clipped again).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from simmf.baselines.constant_velocity import last_two_velocity
from simmf.baselines.kinematic import (
    F64,
    HEADING,
    I64,
    B,
    KinematicForecast,
    X,
    Y,
    check_history,
    mode_probs,
    recent_valid_steps,
    wrap,
)

YawRateSource = Literal["heading", "motion"]


def estimate_yaw_rate(
    states: F64, valid: B, dt: float, window: int = 3, source: YawRateSource = "heading"
) -> tuple[F64, I64]:
    """Unclipped yaw rate ``[A]`` (rad/s; NaN where it cannot be estimated) and the window ``[A, window]``
    of recent valid steps (newest first, -1 padding)."""
    if window < 2:
        raise ValueError(f"'window' must be >= 2 valid steps, got {window!r}")
    a = states.shape[0]
    idx, count = recent_valid_steps(valid, window)
    rows = np.arange(a)[:, None]
    safe = np.maximum(idx, 0)
    pair_ok = (idx[:, 1:] >= 0) & (idx[:, :-1] >= 0)  # [A, window-1]
    if source == "heading":
        hd = states[rows, safe, HEADING]
        dh = np.where(pair_ok, wrap(hd[:, :-1] - hd[:, 1:]), 0.0)
        oldest = np.take_along_axis(idx, np.maximum(count - 1, 0)[:, None], axis=1)[:, 0]
        span = (idx[:, 0] - oldest) * dt
        with np.errstate(invalid="ignore", divide="ignore"):
            omega = np.where((count >= 2) & (span > 0), dh.sum(axis=1) / np.where(span > 0, span, 1.0), np.nan)
        return omega, idx
    if source != "motion":
        raise ValueError(f"'yaw_rate_source' must be 'heading' or 'motion', got {source!r}")
    xy = states[rows, safe][..., [X, Y]]  # [A, window, 2]
    chord = xy[:, :-1] - xy[:, 1:]  # newest first
    ang = np.arctan2(chord[..., 1], chord[..., 0])
    mid = 0.5 * (idx[:, :-1] + idx[:, 1:])
    nchord = np.maximum(count - 1, 0)
    da = np.where(pair_ok[:, 1:] & pair_ok[:, :-1], wrap(ang[:, :-1] - ang[:, 1:]), 0.0)
    oldest_mid = np.take_along_axis(mid, np.maximum(nchord - 1, 0)[:, None], axis=1)[:, 0]
    span = (mid[:, 0] - oldest_mid) * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        omega = np.where((count >= 3) & (span > 0), da.sum(axis=1) / np.where(span > 0, span, 1.0), np.nan)
    return omega, idx


def ctrv_predict(
    history_states: ArrayLike,
    valid: ArrayLike,
    horizon_steps: int,
    dt: float,
    window: int = 3,
    max_yaw_rate: float = 1.0,
    min_speed: float = 1.0,
    yaw_rate_source: YawRateSource = "heading",
    yaw_rate_offsets: Sequence[float] = (0.0,),
    offset_sigma: float = 0.2,
) -> KinematicForecast:
    """CTRV forecast (module docstring).

    Args:
        history_states: ``[A, H, 5]`` = x, y (m), heading (rad), vx, vy (m/s); last index = current time.
        valid: ``[A, H]`` bool.
        horizon_steps: ``T``. dt: step (s).
        window: number of most recent valid steps used for the yaw rate (>= 2).
        max_yaw_rate: bound on ``|omega|`` (rad/s). min_speed: m/s below which ``omega = 0``.
        yaw_rate_source: ``"heading"`` or ``"motion"``.
        yaw_rate_offsets: one mode per offset (rad/s) added to the estimated yaw rate; probabilities
            ``exp(-offset^2 / (2 offset_sigma^2))``, normalised.

    Returns:
        :class:`KinematicForecast` (``positions [A, K, T, 2]``, ``headings [A, K, T]``, ``probs [A, K]``).
    """
    s, v = check_history(history_states, valid, horizon_steps, dt)
    if not (max_yaw_rate >= 0):
        raise ValueError(f"'max_yaw_rate' must be >= 0 rad/s, got {max_yaw_rate!r}")
    offs = np.asarray(list(yaw_rate_offsets), dtype=np.float64)
    if offs.ndim != 1 or offs.size == 0 or not np.isfinite(offs).all():
        raise ValueError(f"'yaw_rate_offsets' must be a non-empty sequence of finite rad/s, got {yaw_rate_offsets!r}")
    a, h, _ = s.shape
    rows = np.arange(a)
    vel, last, count = last_two_velocity(s, v, dt)
    omega_raw, idx = estimate_yaw_rate(s, v, dt, window, yaw_rate_source)
    has = count > 0
    p0 = np.full((a, 2), np.nan)
    p0[has] = s[rows[has], last[has]][:, [X, Y]]
    h_last = np.full(a, np.nan)
    h_last[has] = s[rows[has], last[has], HEADING]

    chord_speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = (count >= 2) & (chord_speed >= min_speed)
    omega = np.where(moving & np.isfinite(omega_raw), omega_raw, 0.0)
    omega = np.clip(omega, -max_yaw_rate, max_yaw_rate)
    dt_c = np.where(count >= 2, (idx[:, 0] - idx[:, 1]) * dt, dt)
    half = 0.5 * omega * dt_c
    with np.errstate(invalid="ignore", divide="ignore"):
        arc = np.where(np.abs(half) > 1e-9, half / np.sin(half), 1.0)
    theta0 = np.where(moving, np.arctan2(vel[:, 1], vel[:, 0]) + half, h_last)
    speed = np.where(moving, chord_speed * arc, 0.0)

    tau = ((h - 1 - last)[:, None] + np.arange(1, horizon_steps + 1)[None]) * dt  # [A, T]
    om = np.clip(omega[:, None] + offs[None, :], -max_yaw_rate, max_yaw_rate)  # [A, K]
    om = np.where(moving[:, None], om, 0.0)
    th = theta0[:, None, None] + om[:, :, None] * tau[:, None, :]  # [A, K, T]
    turning = np.abs(om) > 1e-9
    safe_om = np.where(turning, om, 1.0)[:, :, None]
    sp = speed[:, None, None]
    t0 = theta0[:, None, None]
    dx_turn = sp / safe_om * (np.sin(th) - np.sin(t0))
    dy_turn = sp / safe_om * (np.cos(t0) - np.cos(th))
    dx_line = sp * tau[:, None, :] * np.cos(t0)
    dy_line = sp * tau[:, None, :] * np.sin(t0)
    tr = turning[:, :, None]
    disp = np.stack([np.where(tr, dx_turn, dx_line), np.where(tr, dy_turn, dy_line)], axis=-1)
    # slow agents / a single valid step: constant velocity with the observed velocity vector
    cv = vel[:, None, None, :] * tau[:, None, :, None]
    disp = np.where(moving[:, None, None, None], disp, np.broadcast_to(cv, disp.shape))
    positions = p0[:, None, None, :] + disp
    headings = wrap(np.where(moving[:, None, None], th, h_last[:, None, None]))
    headings = np.broadcast_to(headings, positions.shape[:3]).copy()
    probs = np.broadcast_to(mode_probs(offs, offset_sigma), (a, offs.size)).copy()
    return KinematicForecast(positions, headings, probs)
