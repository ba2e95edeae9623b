"""Local semantic rasters (simmf.maps.raster): rotation to the agent's heading, the tiled fast path
against the exact reference, channel semantics, no-map behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from simmf.maps import Divider, DividerKind, Lane, PolygonElement, VectorMap
from simmf.maps.raster import (
    CHANNELS,
    MapRasterizer,
    get_rasterizer,
    local_rasters,
    patch_pixel_centers,
    reference_patch,
)
from test_model_builders import cross_map

K, RES, BEHIND = 32, 0.5, 4.0


def lane_ahead_map(origin: np.ndarray, heading: float) -> VectorMap:
    """One lane from 5 m behind to 40 m ahead of ``origin`` along ``heading``, with a road divider 3 m
    to the agent's left."""
    d = np.array([np.cos(heading), np.sin(heading)])
    left = np.array([-np.sin(heading), np.cos(heading)])
    lane = Lane("l", np.stack([origin - 5 * d, origin + 40 * d]))
    div = Divider("d", DividerKind.ROAD_DIVIDER, np.stack([origin - 5 * d + 3 * left, origin + 40 * d + 3 * left]))
    return VectorMap(f"ahead_{heading:.3f}", (lane,), (div,))


@pytest.mark.parametrize("heading", [0.0, 0.7, np.pi / 2, 2.5, np.pi, -2.2, -np.pi / 2, -0.3])
def test_lane_straight_ahead_appears_straight_ahead(heading: float) -> None:
    origin = np.array([123.4, -56.7])
    vm = lane_ahead_map(origin, heading)
    patch = local_rasters(vm, origin[None], np.array([heading]), K, RES, BEHIND)[0]
    centers = patch_pixel_centers(K, RES, BEHIND)  # [K, K, 2] agent frame (x forward, y left)
    x, y = centers[..., 0], centers[..., 1]
    drivable = patch[CHANNELS.index("drivable")].astype(bool)
    # the lane (half width 1.75 m) covers |y| < 1.5 m everywhere on the patch, nothing beyond |y| > 2 m
    assert drivable[np.abs(y) < 1.5].all()
    assert not drivable[np.abs(y) > 2.0].any()
    # the road divider is drawn along y = +3 m (left of the agent), never on the right
    road = patch[CHANNELS.index("road_divider")].astype(bool)
    cols = np.flatnonzero(road.any(axis=0))
    assert road[:, np.argmin(np.abs(y[0] - 3.0))].all()
    assert np.all(y[0, cols] > 1.5)
    del x


def test_rotation_uses_radians_not_degrees() -> None:
    # ScePT's defect: heading in radians passed as degrees. A lane at 90° must be straight ahead for an
    # agent facing pi/2 rad, and sideways (across the patch) for an agent facing 0 rad.
    origin = np.array([0.0, 0.0])
    vm = lane_ahead_map(origin, np.pi / 2)
    ahead = local_rasters(vm, origin[None], np.array([np.pi / 2]), K, RES, BEHIND)[0, 0].astype(bool)
    side = local_rasters(vm, origin[None], np.array([0.0]), K, RES, BEHIND)[0, 0].astype(bool)
    c = patch_pixel_centers(K, RES, BEHIND)
    assert ahead[np.abs(c[..., 1]) < 1.5].all()
    # facing 0 rad the lane (from 5 m before to 40 m past the origin along world +y) crosses the patch
    # along the agent's left axis
    assert side[(np.abs(c[..., 0]) < 1.5) & (c[..., 1] > -4.5)].all()
    assert not side[np.abs(c[..., 0]) > 2.0].any()


def test_fast_path_matches_reference() -> None:
    vm = cross_map()
    rng = np.random.default_rng(3)
    origins = rng.uniform(-20, 20, (12, 2))
    headings = rng.uniform(-np.pi, np.pi, 12)
    fast = local_rasters(vm, origins, headings, 48, 0.5, 8.0)
    for a in range(12):
        ref = reference_patch(vm, origins[a], headings[a], 48, 0.5, 8.0)
        agree = (fast[a] == ref).mean(axis=(1, 2))
        assert agree.min() > 0.97, (a, agree)
        # every channel that is present in the reference is present in the fast patch
        assert np.all(fast[a].any(axis=(1, 2)) == ref.any(axis=(1, 2)))


def test_channel_semantics_on_cross_map() -> None:
    vm = cross_map()
    r = get_rasterizer(vm, 0.5)
    pts = np.array([[50.0, 1.0], [50.0, 20.0], [9.5, 0.0], [50.0, 6.5], [-50.0, 0.0], [50.0, -3.5]])
    bits = r.sample(pts)
    on = lambda b, ch: bool((b >> CHANNELS.index(ch)) & 1)  # noqa: E731
    assert on(bits[0], "drivable") and not on(bits[1], "drivable")
    assert on(bits[2], "crosswalk") and on(bits[2], "drivable")
    assert on(bits[3], "walkway") and not on(bits[3], "drivable")
    assert on(bits[4], "road_divider") and not on(bits[4], "lane_divider")
    assert on(bits[5], "lane_divider") and not on(bits[5], "road_divider")


def test_no_map_gives_zeros_and_tiles_are_cached() -> None:
    z = local_rasters(None, np.zeros((3, 2)), np.zeros(3), 16, 1.0, 4.0)
    assert z.shape == (3, 5, 16, 16) and not z.any()
    vm = cross_map()
    r = MapRasterizer(vm, 0.5, max_tiles=4)
    r.patches(np.zeros((2, 2)), np.zeros(2), 16, 0.5, 4.0)
    built = r.tiles_built
    r.patches(np.zeros((2, 2)), np.zeros(2), 16, 0.5, 4.0)
    assert r.tiles_built == built  # cached
    # far apart queries exceed max_tiles: the cache restarts and stays correct
    far = r.patches(np.array([[500.0, 1.75]]), np.array([0.0]), 16, 0.5, 4.0)
    near = r.patches(np.array([[50.0, 1.75]]), np.array([0.0]), 16, 0.5, 4.0)
    assert not far[0, 0].any() and near[0, 0].any()


def test_polygon_lanes_use_boundaries() -> None:
    left = np.array([[0.0, 5.0], [100.0, 5.0]])
    right = np.array([[0.0, -5.0], [100.0, -5.0]])
    vm = VectorMap("wide", (Lane("l", np.array([[0.0, 0.0], [100.0, 0.0]]), left, right),),
                   drivable_areas=(PolygonElement("d", np.array([[0.0, 20.0], [10.0, 20.0], [10.0, 30.0]])),))
    p = local_rasters(vm, np.array([[50.0, 0.0]]), np.array([0.0]), K, RES, BEHIND, channels=("drivable",))[0, 0]
    y = patch_pixel_centers(K, RES, BEHIND)[..., 1]
    assert p[np.abs(y) < 4.5].all() and p.shape == (K, K)


def _shapely_tile(r: MapRasterizer, tx: int, ty: int) -> np.ndarray:
    """Reference tile: shapely's point-in-polygon at every pixel centre of the channel's union."""
    import shapely

    t, px = r.tile_px, r.pixel_m
    x0, y0 = tx * t * px, ty * t * px
    box = shapely.box(x0, y0, x0 + t * px, y0 + t * px)
    c = (np.arange(t) + 0.5) * px
    gx, gy = np.meshgrid(x0 + c, y0 + c, indexing="xy")
    out = np.zeros((t, t), np.uint8)
    for ch, geoms in enumerate(r._geoms):
        hit = [g for g in geoms if g.intersects(box)]
        if hit:
            out |= shapely.intersects_xy(shapely.union_all(hit), gx, gy).astype(np.uint8) << ch
    return out


def holed_map() -> VectorMap:
    """A drivable square with a square hole, an overlapping second square, a crosswalk given clockwise."""
    ring = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [0.0, 30.0]])
    return VectorMap("holed", (Lane("l", np.array([[-20.0, 3.3], [60.0, 17.1]])),),
                     drivable_areas=(PolygonElement("sq", ring), PolygonElement("sq2", ring * 0.77 + 12.3)),
                     crosswalks=(PolygonElement("cw", ring[::-1] * 0.31 + 4.1),))


@pytest.mark.parametrize("make_map", [cross_map, holed_map])
def test_scanline_tiles_equal_point_in_polygon(make_map: object) -> None:
    import shapely

    vm = make_map()  # type: ignore[operator]
    r = MapRasterizer(vm, 0.5, tile_px=64)
    if vm.map_id == "holed":  # punch the hole into the first drivable polygon
        g = r._geoms[0]
        g[1] = shapely.Polygon(g[1].exterior.coords, [[(8, 8), (20, 8), (20, 20), (8, 20)]])
        r._trees[0] = shapely.STRtree(g)
        from simmf.maps.raster import polygon_edges

        r._edges[0] = polygon_edges(g)
    rng = np.random.default_rng(0)
    r.patches(rng.uniform(-40, 60, (30, 2)), rng.uniform(-np.pi, np.pi, 30), 32, 0.5, 8.0)
    assert r.tiles_built >= 4
    for key, slot in r._slots.items():
        want = _shapely_tile(r, *key)
        assert np.array_equal(r._tiles[slot], want), (key, int((r._tiles[slot] != want).sum()))
    if vm.map_id == "holed":  # the hole is empty, the overlap of the two squares is filled
        bits = r.sample(np.array([[9.0, 18.0], [25.0, 25.0], [5.0, 5.0]]))
        assert [(int(b) & 1) for b in bits] == [0, 1, 1]
