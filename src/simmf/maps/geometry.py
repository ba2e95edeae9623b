"""Small vectorised geometry kernels (numpy). All coordinates in metres."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def project_to_segments(p: F64, a: F64, b: F64) -> tuple[F64, F64]:
    """Project points ``p`` onto segments ``a -> b`` (all ``[M, 2]``, broadcastable).

    Returns ``(distance [M], u [M])`` with ``u`` in ``[0, 1]`` the clamped position along the segment.
    """
    ab = b - a
    ap = p - a
    denom = np.einsum("...i,...i->...", ab, ab)
    u = np.where(denom > 0, np.einsum("...i,...i->...", ap, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    closest = a + u[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1), u


def orientation(a: F64, b: F64, c: F64) -> F64:
    """Signed doubled area of triangle ``a, b, c`` (``[..., 2]``): > 0 counter-clockwise, < 0 clockwise."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def segments_intersect(p1: F64, p2: F64, q1: F64, q2: F64) -> NDArray[np.bool_]:
    """Whether segments ``p1-p2`` and ``q1-q2`` (``[..., 2]``) properly cross or touch.

    The orientation test: they intersect iff ``p1, p2`` lie on opposite sides of ``q`` and ``q1, q2``
    on opposite sides of ``p`` (collinear overlaps and touching endpoints count as intersecting).
    """
    o1 = orientation(p1, p2, q1)
    o2 = orientation(p1, p2, q2)
    o3 = orientation(q1, q2, p1)
    o4 = orientation(q1, q2, p2)
    proper = (np.sign(o1) * np.sign(o2) < 0) & (np.sign(o3) * np.sign(o4) < 0)

    def on_seg(a: F64, b: F64, c: F64, o: F64) -> NDArray[np.bool_]:
        return (
            (o == 0)
            & (np.minimum(a[..., 0], b[..., 0]) <= c[..., 0])
            & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
            & (np.minimum(a[..., 1], b[..., 1]) <= c[..., 1])
            & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]))
        )

    touch = on_seg(p1, p2, q1, o1) | on_seg(p1, p2, q2, o2) | on_seg(q1, q2, p1, o3) | on_seg(q1, q2, p2, o4)
    return np.asarray(proper | touch)


def resample_polyline(points: F64, spacing_m: float) -> F64:
    """Resample a polyline ``[P, 2]`` at (at most) ``spacing_m`` metres, keeping both end points."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return points[:1].copy()
    n = max(int(np.ceil(total / spacing_m)), 1) + 1
    q = np.linspace(0.0, total, n)
    return np.stack([np.interp(q, s, points[:, 0]), np.interp(q, s, points[:, 1])], axis=1)
