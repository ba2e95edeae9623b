"""Collision rate: SAT / box-disc / disc-disc against shapely, rate definitions, AV2 parity."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from simmf.metrics import (
    collision_flags,
    collision_rate,
    collision_rate_per_agent,
    ground_truth_overlap_pairs,
    path_headings,
)
from simmf.metrics.collision import _overlap_np
from simmf.scene import AgentType

VEH, PED = int(AgentType.VEHICLE), int(AgentType.PEDESTRIAN)


def box(c: np.ndarray, h: float, length: float, width: float) -> shapely.Polygon:
    u = np.array([math.cos(h), math.sin(h)]) * length / 2
    v = np.array([-math.sin(h), math.cos(h)]) * width / 2
    return shapely.Polygon([c + u + v, c - u + v, c - u - v, c + u - v])


def shapely_overlap(ca, ha, sa, da, cb, hb, sb, db) -> bool:  # type: ignore[no-untyped-def]
    if da and db:
        return bool(np.hypot(*(cb - ca)) < max(sa) / 2 + max(sb) / 2)
    if da or db:
        (cd, sd), (cx, hx, sx) = ((ca, sa), (cb, hb, sb)) if da else ((cb, sb), (ca, ha, sa))
        return bool(box(cx, hx, *sx).distance(shapely.Point(cd)) < max(sd) / 2) or box(cx, hx, *sx).contains(
            shapely.Point(cd)
        )
    return bool(box(ca, ha, *sa).intersection(box(cb, hb, *sb)).area > 1e-12)


def overlap(ca, ha, sa, da, cb, hb, sb, db) -> bool:  # type: ignore[no-untyped-def]
    f = np.asarray
    return bool(
        _overlap_np(f(ca, float), f(ha, float), f(sa, float) / 2, f(da), f(cb, float), f(hb, float), f(sb, float) / 2,
                    f(db))
    )


def test_golden_box_box() -> None:
    s = (4.0, 2.0)
    assert overlap((0, 0), 0, s, False, (3.9, 0), 0, s, False)
    assert not overlap((0, 0), 0, s, False, (4.1, 0), 0, s, False)
    # B rotated 90 deg spans x in [cx - 1, cx + 1]
    assert overlap((0, 0), 0, s, False, (2.9, 0), math.pi / 2, s, False)
    assert not overlap((0, 0), 0, s, False, (3.0, 0), math.pi / 2, s, False)  # touching is not a collision
    # parallel thin boxes at 45 deg, offset 1.1 m along their normal: AABBs overlap, boxes do not
    n = np.array([-1.0, 1.0]) / math.sqrt(2)
    assert not overlap((0, 0), math.pi / 4, (4.0, 1.0), False, tuple(1.1 * n), math.pi / 4, (4.0, 1.0), False)
    assert overlap((0, 0), math.pi / 4, (4.0, 1.0), False, tuple(0.9 * n), math.pi / 4, (4.0, 1.0), False)


def test_golden_box_disc_and_disc_disc() -> None:
    s, p = (4.0, 2.0), (1.0, 1.0)  # pedestrian disc radius 0.5
    assert overlap((0, 0), 0, s, False, (2.4, 0), 0, p, True)
    assert not overlap((0, 0), 0, s, False, (2.6, 0), 0, p, True)
    # near the corner (2, 1): inside the radius-expanded AABB but 0.566 m from the corner
    assert not overlap((0, 0), 0, s, False, (2.4, 1.4), 0, p, True)
    assert overlap((2.3, 1.3), 0, p, True, (0, 0), 0, s, False)  # order does not matter (0.42 m)
    assert overlap((0, 0), 0, s, False, (0.5, 0.2), 0, p, True)  # centre inside the box
    assert overlap((0, 0), 0, p, True, (0.99, 0), 0, p, True)
    assert not overlap((0, 0), 0, p, True, (1.01, 0), 0, p, True)


def test_overlap_matches_shapely_random() -> None:
    rng = np.random.default_rng(0)
    n = 1500
    ca, cb = rng.uniform(-4, 4, (n, 2)), rng.uniform(-4, 4, (n, 2))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    sa = np.stack([rng.uniform(0.5, 5, n), rng.uniform(0.3, 2.5, n)], 1)
    sb = np.stack([rng.uniform(0.5, 5, n), rng.uniform(0.3, 2.5, n)], 1)
    da, db = rng.random(n) < 0.3, rng.random(n) < 0.3
    ours = _overlap_np(ca, ha, sa / 2, da, cb, hb, sb / 2, db)
    ref = np.array([shapely_overlap(ca[i], ha[i], sa[i], da[i], cb[i], hb[i], sb[i], db[i]) for i in range(n)])
    np.testing.assert_array_equal(ours, ref)
    assert 0.2 < ref.mean() < 0.8  # both outcomes well represented


def random_scene(seed: int, a: int = 14, k: int = 3, t: int = 6):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    start = rng.uniform(0, 25, (a, 2))
    vel = rng.normal(0, 2.0, (a, k, 1, 2))
    pred = start[:, None, None] + vel * np.arange(1, t + 1)[None, None, :, None] * 0.5
    types = np.where(rng.random(a) < 0.35, PED, VEH)
    car = np.stack([rng.uniform(3.5, 5, a), rng.uniform(1.6, 2.1, a)], 1)
    sizes = np.where((types == PED)[:, None], [[0.7, 0.7]], car)
    headings = rng.uniform(-np.pi, np.pi, (a, k, t))
    scenes = rng.integers(0, 2, a)
    mask = rng.random((a, t)) > 0.1
    prob = rng.random((a, k))
    return pred, types, sizes, headings, scenes, mask, prob


def brute_force_flags(pred, types, sizes, headings, scenes, mask, excluded=()):  # type: ignore[no-untyped-def]
    a, k, t, _ = pred.shape
    out = np.zeros((a, k), bool)
    for i in range(a):
        for j in range(a):
            if i == j or scenes[i] != scenes[j] or (min(i, j), max(i, j)) in excluded:
                continue
            for m in range(k):
                for s in range(t):
                    if mask[i, s] and mask[j, s] and shapely_overlap(
                        pred[i, m, s], headings[i, m, s], sizes[i], types[i] == PED,
                        pred[j, m, s], headings[j, m, s], sizes[j], types[j] == PED,
                    ):
                        out[i, m] = True
    return out


def test_flags_match_brute_force_and_respect_scenes() -> None:
    pred, types, sizes, headings, scenes, mask, _ = random_scene(1)
    fl = collision_flags(pred, types, sizes, scenes, headings=headings, mask=mask)
    ref = brute_force_flags(pred, types, sizes, headings, scenes, mask)
    np.testing.assert_array_equal(fl.agent, ref)
    assert ref.any() and not ref.all()
    n0, n1 = int((scenes == 0).sum()), int((scenes == 1).sum())
    assert fl.num_pairs == n0 * (n0 - 1) // 2 + n1 * (n1 - 1) // 2
    # all agents in their own scene: nothing collides
    iso = collision_flags(pred, types, sizes, np.arange(len(types)), headings=headings, mask=mask)
    assert not iso.agent.any() and iso.num_pairs == 0


def test_excluded_pairs_match_brute_force() -> None:
    """Excluded pairs (given in either order) neither collide nor count as pairs; the rest is unchanged."""
    pred, types, sizes, headings, scenes, mask, _ = random_scene(1)
    full = collision_flags(pred, types, sizes, scenes, headings=headings, mask=mask)
    hit_pairs = full.pairs[full.pair.any(axis=1)]
    assert len(hit_pairs) >= 3
    drop = hit_pairs[::2]
    given = np.concatenate([drop[:1, ::-1], drop[1:]])  # one pair reversed
    fl = collision_flags(pred, types, sizes, scenes, headings=headings, mask=mask, exclude_pairs=given)
    excluded = {(int(i), int(j)) for i, j in drop}
    np.testing.assert_array_equal(fl.agent, brute_force_flags(pred, types, sizes, headings, scenes, mask, excluded))
    assert fl.num_pairs == full.num_pairs - len(drop)
    assert not (set(map(tuple, fl.pairs.tolist())) & excluded)
    with pytest.raises(ValueError, match="exclude_pairs"):
        collision_flags(pred, types, sizes, scenes, headings=headings, exclude_pairs=np.array([[0, 99]]))


def test_ground_truth_overlap_pairs_golden() -> None:
    """Pedestrians 0 and 1 walk side by side 0.6 m apart (discs r = 0.35 overlap), 2 is far; 3 overlaps 0 but is
    in another scene. A prediction equal to the ground truth has collision rate 2/4, and 0 with the ground
    truth's pairs excluded; a prediction that also puts 2 onto 1 collides through (1, 2) only."""
    t = np.arange(4.0)
    gt = np.zeros((4, 4, 2))
    gt[0, :, 0], gt[1, :, 0], gt[1, :, 1], gt[2, :, 0], gt[2, :, 1] = t, t, 0.6, t, 10.0
    gt[3, :, 0] = t
    types, sizes, scenes = np.full(4, PED), np.full((4, 2), 0.7), np.array([0, 0, 0, 1])
    pairs = ground_truth_overlap_pairs(gt, types, sizes, scenes)
    np.testing.assert_array_equal(pairs, [[0, 1]])
    assert collision_rate(gt[:, None], types, sizes, scenes) == pytest.approx(0.5)
    assert collision_rate(gt[:, None], types, sizes, scenes, exclude_pairs=pairs) == 0.0
    pred = gt.copy()
    pred[2, 2:] = pred[1, 2:] + [0.0, 0.3]  # 0.3 m from 1, 0.9 m from 0
    fl = collision_flags(pred[:, None], types, sizes, scenes, exclude_pairs=pairs)
    np.testing.assert_array_equal(fl.agent[:, 0], [False, True, True, False])
    assert fl.num_pairs == 2  # (0, 2), (1, 2); (0, 1) excluded, 3 alone in its scene


def test_rate_definitions_golden() -> None:
    # 3 pedestrians (discs r = 0.5), K = 2, T = 1: in mode 0 agents 0 and 1 overlap; nobody in mode 1
    pred = np.array([[[[0.0, 0.0]], [[0.0, 0.0]]], [[[0.5, 0.0]], [[5.0, 0.0]]], [[[10.0, 0.0]], [[20.0, 0.0]]]])
    types = np.full(3, PED)
    sizes = np.full((3, 2), 1.0)
    fl = collision_flags(pred, types, sizes)
    np.testing.assert_array_equal(fl.agent, [[True, False], [True, False], [False, False]])
    assert collision_rate(pred, types, sizes) == pytest.approx(1 / 3)  # (0.5 + 0.5 + 0) / 3
    assert collision_rate(pred, types, sizes, unit="pair") == pytest.approx(0.5 / 3)
    prob = np.array([[0.9, 0.1]] * 3)
    assert collision_rate(pred, types, sizes, prob=prob, reduce="most_likely") == pytest.approx(2 / 3)
    assert collision_rate(pred, types, sizes, prob=prob[:, ::-1], reduce="most_likely") == 0.0
    assert collision_rate(pred, types, sizes, prob=prob) == pytest.approx(0.9 * 2 / 3)
    assert collision_rate(pred, types, sizes, prob=prob, unit="pair", reduce="most_likely") == pytest.approx(1 / 3)
    np.testing.assert_allclose(collision_rate_per_agent(fl), [0.5, 0.5, 0.0])


def test_centre_method_equals_argoverse2() -> None:
    av2m = pytest.importorskip("av2.datasets.motion_forecasting.eval.metrics")
    rng = np.random.default_rng(3)
    pred = np.cumsum(rng.normal(0, 0.4, (10, 6, 20, 2)), axis=2) + rng.uniform(0, 6, (10, 1, 1, 2))
    fl = collision_flags(pred, np.zeros(10, int), np.ones((10, 2)), method="centre", centre_threshold=1.0)
    ref = av2m.compute_world_collisions(pred, 1.0)
    np.testing.assert_array_equal(fl.agent, ref)
    assert ref.any() and not ref.all()


def test_path_headings() -> None:
    pred = np.zeros((1, 1, 4, 2))
    pred[0, 0, :, 0] = [1.0, 2.0, 2.0, 2.0]  # moves east, then stops
    pred[0, 0, 3] = (2.0, 1.0)  # then north
    h = path_headings(pred, np.array([2.0]), np.zeros((1, 2)))
    np.testing.assert_allclose(h[0, 0], [0.0, 0.0, 0.0, math.pi / 2])
    h2 = path_headings(np.zeros((1, 1, 3, 2)), np.array([0.7]))
    np.testing.assert_allclose(h2, 0.7)


def test_headings_from_path_for_boxes() -> None:
    # two cars driving side by side northwards 1.5 m apart: with path headings they do not overlap;
    # a world-aligned heading (0 rad) would make their 4.5 m lengths overlap across x
    t = np.arange(1, 5)
    pred = np.zeros((2, 1, 4, 2))
    pred[0, 0, :, 1] = 5 * t
    pred[1, 0, :, 0], pred[1, 0, :, 1] = 2.5, 5 * t
    sizes = np.array([[4.5, 1.9], [4.5, 1.9]])
    types = np.array([VEH, VEH])
    start = np.array([[0.0, 0.0], [2.5, 0.0]])
    assert not collision_flags(pred, types, sizes, init_heading=np.full(2, math.pi / 2), init_xy=start).agent.any()
    assert collision_flags(pred, types, sizes, headings=np.zeros((2, 1, 4))).agent.all()
    with pytest.raises(ValueError, match="'headings'"):
        collision_flags(pred, types, sizes)


def test_speed_many_agents() -> None:
    import time

    rng = np.random.default_rng(0)
    a, k, t = 300, 6, 12
    pred = rng.uniform(0, 150, (a, 1, 1, 2)) + np.cumsum(rng.normal(0, 1, (a, k, t, 2)), axis=2)
    types = np.where(rng.random(a) < 0.3, PED, VEH)
    sizes = np.where((types == PED)[:, None], 0.7, [[4.5, 1.9]])
    t0 = time.perf_counter()
    fl = collision_flags(pred, types, sizes, init_heading=np.zeros(a))
    assert time.perf_counter() - t0 < 5.0
    assert fl.num_pairs == a * (a - 1) // 2
