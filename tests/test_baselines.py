"""Constant-velocity and CTRV baselines: known answers (lines, arcs), partial history, bounds, metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simmf.baselines import constant_velocity_predict, ctrv_predict, estimate_yaw_rate
from simmf.metrics import min_ade, min_fde

DT = 0.5


def line_history(a: int = 1, h: int = 5, v: tuple[float, float] = (4.0, -3.0)) -> np.ndarray:
    t = np.arange(h) * DT
    st = np.zeros((a, h, 5))
    st[:, :, 0] = 1.0 + v[0] * t
    st[:, :, 1] = 2.0 + v[1] * t
    st[:, :, 2] = math.atan2(v[1], v[0])
    st[:, :, 3], st[:, :, 4] = v
    return st


def arc(r: float, speed: float, steps: np.ndarray, cw: bool = False) -> np.ndarray:
    """States on a circle of radius r centred at (0, r), starting at the origin heading +x."""
    w = (-1 if cw else 1) * speed / r
    tt = steps * DT
    if cw:
        th = np.pi / 2 + w * tt
        x, y = r * np.cos(th), r * np.sin(th) - r
        hd = th - np.pi / 2
    else:
        th = -np.pi / 2 + w * tt
        x, y = r * np.cos(th), r * np.sin(th) + r
        hd = th + np.pi / 2
    return np.stack([x, y, hd, speed * np.cos(hd), speed * np.sin(hd)], axis=-1)


def test_cv_straight_line() -> None:
    st = line_history()
    out = constant_velocity_predict(st, np.ones((1, 5), bool), 6, DT)
    want = np.stack([1.0 + 4.0 * np.arange(5, 11) * DT, 2.0 - 3.0 * np.arange(5, 11) * DT], -1)
    np.testing.assert_allclose(out.positions[0, 0], want, atol=1e-12)
    np.testing.assert_allclose(out.headings, math.atan2(-3, 4))
    np.testing.assert_allclose(out.probs, [[1.0]])


def test_cv_ignores_stored_velocity_and_future() -> None:
    st = line_history()
    st[:, -1, 3:] = [100.0, 100.0]  # stored (e.g. central-difference) velocity is not used
    out = constant_velocity_predict(st, np.ones((1, 5), bool), 2, DT)
    np.testing.assert_allclose(out.positions[0, 0, 0], st[0, -1, :2] + np.array([4.0, -3.0]) * DT)


def test_cv_partial_history() -> None:
    st = line_history(h=6)
    valid = np.array([[False, True, False, True, False, False]])  # last valid step 3, previous 1
    st[~valid] = np.nan
    out = constant_velocity_predict(st, valid, 3, DT)
    # velocity from steps 1 and 3; forecast step j is (6 - 1 - 3 + j) steps after step 3
    full = line_history(h=12)
    np.testing.assert_allclose(out.positions[0, 0], full[0, 6:9, :2], atol=1e-12)
    # single valid step: stored velocity
    v1 = np.array([[False, False, True, False, False, False]])
    st1 = line_history(h=6)
    st1[0, 2, 3:] = [1.0, 0.0]
    o1 = constant_velocity_predict(st1, v1, 2, DT)
    np.testing.assert_allclose(o1.positions[0, 0], st1[0, 2, :2] + np.array([[4 * DT, 0], [5 * DT, 0]]))
    # no valid step: NaN
    o0 = constant_velocity_predict(st1, np.zeros((1, 6), bool), 2, DT)
    assert np.isnan(o0.positions).all()


def test_cv_multimode_speed_scaling() -> None:
    st = line_history()
    out = constant_velocity_predict(st, np.ones((1, 5), bool), 4, DT, speed_scales=(0.5, 1.0, 1.5))
    assert out.positions.shape == (1, 3, 4, 2)
    disp = out.positions[0, :, -1] - st[0, -1, :2]
    np.testing.assert_allclose(np.linalg.norm(disp, axis=-1), np.array([0.5, 1.0, 1.5]) * 5.0 * 4 * DT)
    assert out.probs.sum() == pytest.approx(1.0) and int(np.argmax(out.probs[0])) == 1


def test_cv_stationary_keeps_heading() -> None:
    st = np.zeros((1, 3, 5))
    st[0, :, 2] = 1.2
    out = constant_velocity_predict(st, np.ones((1, 3), bool), 3, DT)
    np.testing.assert_allclose(out.positions, 0.0)
    np.testing.assert_allclose(out.headings, 1.2)


@pytest.mark.parametrize("source", ["heading", "motion"])
@pytest.mark.parametrize("cw", [False, True])
def test_ctrv_exact_on_circle_arc(source: str, cw: bool) -> None:
    r, speed = 20.0, 10.0  # yaw rate 0.5 rad/s (<= the 1 rad/s bound)
    hist = arc(r, speed, np.arange(5), cw)[None]
    out = ctrv_predict(hist, np.ones((1, 5), bool), 8, DT, yaw_rate_source=source)  # type: ignore[arg-type]
    fut = arc(r, speed, np.arange(5, 13), cw)
    np.testing.assert_allclose(out.positions[0, 0], fut[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.cos(out.headings[0, 0] - fut[:, 2]), 1.0, atol=1e-12)
    # constant velocity drifts off the arc; CTRV is exact
    cv = constant_velocity_predict(hist, np.ones((1, 5), bool), 8, DT)
    assert min_fde(cv.positions, fut[None, :, :2])[0] > 5.0
    assert min_ade(out.positions, fut[None, :, :2])[0] < 1e-8


def test_ctrv_partial_history_on_arc() -> None:
    hist = arc(15.0, 6.0, np.arange(8))[None]
    valid = np.array([[True, False, True, False, True, True, False, False]])
    hist[~valid] = np.nan
    for source in ("heading", "motion"):
        out = ctrv_predict(hist, valid, 4, DT, window=3, yaw_rate_source=source)
        np.testing.assert_allclose(out.positions[0, 0], arc(15.0, 6.0, np.arange(8, 12))[:, :2], atol=1e-9)


def test_ctrv_reduces_to_cv_on_lines_and_slow_agents() -> None:
    st = line_history(a=2)
    st[1, :, :2] = st[1, :1, :2] + 0.1 * np.arange(5)[:, None]  # 0.28 m/s: slow, omega forced to 0
    st[1, :, 2] = np.linspace(0, 1.0, 5)  # even with a changing heading
    valid = np.ones((2, 5), bool)
    c = ctrv_predict(st, valid, 6, DT)
    v = constant_velocity_predict(st, valid, 6, DT)
    np.testing.assert_allclose(c.positions, v.positions, atol=1e-9)
    np.testing.assert_allclose(c.headings[0], v.headings[0], atol=1e-12)
    np.testing.assert_allclose(c.headings[1], 1.0)  # slow: last observed heading


def test_ctrv_yaw_rate_is_bounded() -> None:
    hist = arc(4.0, 8.0, np.arange(5))[None]  # 2 rad/s
    omega, _ = estimate_yaw_rate(hist[:, :, :], np.ones((1, 5), bool), DT)
    assert omega[0] == pytest.approx(2.0)
    out = ctrv_predict(hist, np.ones((1, 5), bool), 4, DT, max_yaw_rate=1.0)
    dh = np.diff(np.unwrap(out.headings[0, 0]))
    np.testing.assert_allclose(dh, 1.0 * DT, atol=1e-12)
    speeds = np.linalg.norm(np.diff(out.positions[0, 0], axis=0), axis=1) / DT
    assert np.all(speeds <= 8.0 * 1.01)  # speed stays the arc speed (chord <= arc)


def test_ctrv_multimode_offsets() -> None:
    hist = arc(20.0, 10.0, np.arange(5))[None]
    out = ctrv_predict(hist, np.ones((1, 5), bool), 4, DT, yaw_rate_offsets=(0.0, -0.3, 0.3))
    assert out.positions.shape == (1, 3, 4, 2)
    rates = np.diff(np.unwrap(out.headings[0], axis=1), axis=1)[:, 0] / DT
    np.testing.assert_allclose(rates, [0.5, 0.2, 0.8], atol=1e-12)
    assert int(np.argmax(out.probs[0])) == 0 and out.probs.sum() == pytest.approx(1.0)


def test_bad_inputs() -> None:
    st = line_history()
    with pytest.raises(ValueError, match="'history_states'"):
        constant_velocity_predict(st[..., :4], np.ones((1, 5), bool), 3, DT)
    with pytest.raises(ValueError, match="'valid' must be boolean"):
        ctrv_predict(st, np.ones((1, 5)), 3, DT)
    with pytest.raises(ValueError, match="'horizon_steps'"):
        constant_velocity_predict(st, np.ones((1, 5), bool), 0, DT)
    with pytest.raises(ValueError, match="'dt'"):
        ctrv_predict(st, np.ones((1, 5), bool), 3, -1.0)
    bad = st.copy()
    bad[0, 2, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        constant_velocity_predict(bad, np.ones((1, 5), bool), 3, DT)
    with pytest.raises(ValueError, match="'yaw_rate_source'"):
        ctrv_predict(st, np.ones((1, 5), bool), 3, DT, yaw_rate_source="x")  # type: ignore[arg-type]
