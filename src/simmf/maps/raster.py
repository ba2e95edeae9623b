"""Local semantic rasters of a :class:`~simmf.maps.VectorMap`, cropped and rotated to each agent's heading.

Channels (any subset, in the order asked for; at most 8):

=============== ===========================================================================
``drivable``    lane areas (boundary polygons, or centerlines buffered by a half width) and
                drivable-area polygons
``road_divider`` physical separators: ``ROAD_DIVIDER``, ``CURB``, ``GUARD_RAIL`` dividers
``lane_divider`` painted lines: dashed / solid / double / unknown dividers (``VIRTUAL`` not drawn)
``crosswalk``   crosswalk polygons
``walkway``     walkway / sidewalk polygons
=============== ===========================================================================

**Patch layout.** A patch of ``K x K`` pixels at ``r`` m/px (:class:`~simmf.model.config.RasterSpec`
carries ``size_px``, ``resolution_m``, ``behind_m``) is ``raster[c, i, j]`` with ``i`` along the agent's
forward axis and ``j`` along its left axis, in the agent frame of :mod:`simmf.scene.frames`::

    x_i = -behind_m + (i + 0.5) * r        (m, forward)
    y_j = -K * r / 2 + (j + 0.5) * r        (m, left)

so the agent sits ``behind_m`` metres from the patch's back edge (row 0), centred laterally. A world
point ``w`` shows at agent-frame ``R(-heading) (w - origin)``: the heading is in radians,
counter-clockwise from world +x (the rotation ScePT gets wrong by passing radians as degrees).

**Speed.** Rasterising exactly at every rotated pixel centre costs a point-in-polygon test per pixel.
Instead each map is rasterised once, lazily, into world-aligned bit-packed tiles (one byte per
pixel, one bit per channel) at ``resolution_m / supersample``; a patch is then a vectorised
nearest-neighbour gather of its rotated pixel centres from the tiles (about 1 ms per 10 agents
at 64 x 64 px). A tile is filled by scanlines (:func:`scanline_fill`): the polygons of a channel
that touch the tile (``STRtree`` query) are turned, once per map, into oriented edges (exteriors
counter-clockwise, holes clockwise), and each row of pixel centres takes the nonzero winding number
of its crossings, so a pixel is set exactly when its centre is inside some polygon (the union of
the channel's polygons, holes respected), at the cost of the crossings rather than a point-in-polygon
test per pixel. :func:`reference_patch` rasterises with shapely at the rotated pixel centres and is
what the tests hold the fast path against.

Divider lines are drawn ``max(line_width_m, 1.8 * resolution_m)`` wide so that a line crossing the
patch at any angle leaves no gaps after the nearest-neighbour resampling.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from simmf.maps.elements import DividerKind
from simmf.maps.vector_map import VectorMap
from simmf.scene.frames import agent_to_world

CHANNELS: tuple[str, ...] = ("drivable", "road_divider", "lane_divider", "crosswalk", "walkway")
ROAD_DIVIDER_KINDS: frozenset[DividerKind] = frozenset(
    {DividerKind.ROAD_DIVIDER, DividerKind.CURB, DividerKind.GUARD_RAIL}
)
LANE_DIVIDER_KINDS: frozenset[DividerKind] = frozenset(
    {
        DividerKind.DASHED,
        DividerKind.SOLID,
        DividerKind.DOUBLE_SOLID,
        DividerKind.DOUBLE_DASHED,
        DividerKind.SOLID_DASHED,
        DividerKind.UNKNOWN,
    }
)

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]


def patch_pixel_centers(size_px: int, resolution_m: float, behind_m: float) -> F64:
    """Agent-frame centres ``[K, K, 2]`` (m) of a patch's pixels: ``[i, j] = (x_i, y_j)`` (module docstring)."""
    k = np.arange(size_px, dtype=np.float64) + 0.5
    xs = -behind_m + k * resolution_m
    ys = -size_px * resolution_m / 2.0 + k * resolution_m
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx, gy], axis=-1)


def _patch_world_points(origins: F64, headings: F64, size_px: int, resolution_m: float, behind_m: float) -> F64:
    local = patch_pixel_centers(size_px, resolution_m, behind_m).reshape(1, size_px * size_px, 2)
    return agent_to_world(local, origins, headings).reshape(len(origins), size_px, size_px, 2)  # [A, K, K, 2]


def _valid_polygons(rings: Sequence[NDArray[np.floating]]) -> NDArray[np.object_]:
    """``make_valid`` polygons of the rings ``[k_i, 2]`` (m), built in one vectorised call each."""
    if not rings:
        return np.zeros(0, dtype=object)
    coords = np.concatenate([np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in rings])
    idx = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    closed = shapely.linearrings(coords, indices=idx)
    return np.asarray(shapely.make_valid(shapely.polygons(closed)), dtype=object)


def _lane_polygons(vmap: VectorMap, lane_half_width_m: float) -> NDArray[np.object_]:
    """One drivable polygon per lane: the ring of its left and right boundaries (made valid), or, without both
    boundaries or where that ring has no area, its centerline buffered by ``lane_half_width_m`` (flat caps)."""
    lanes = vmap.lanes
    out = np.empty(len(lanes), dtype=object)
    ringed, rings = [], []
    for i, ln in enumerate(lanes):
        if ln.left_boundary is not None and ln.right_boundary is not None:
            ring = np.concatenate([ln.left_boundary, ln.right_boundary[::-1]])
            if len(ring) >= 3:
                ringed.append(i)
                rings.append(ring)
    if ringed:
        polys = _valid_polygons(rings)
        good = ~shapely.is_empty(polys) & (shapely.area(polys) > 0)
        out[np.asarray(ringed)[good]] = polys[good]
    rest = [i for i in range(len(lanes)) if out[i] is None]
    if rest:
        lines = shapely.linestrings(np.concatenate([lanes[i].centerline for i in rest]),
                                    indices=np.repeat(np.arange(len(rest)), [len(lanes[i].centerline) for i in rest]))
        out[np.asarray(rest)] = shapely.buffer(lines, lane_half_width_m, cap_style="flat")
    return out


def channel_geometries(
    vmap: VectorMap,
    channels: Sequence[str] = CHANNELS,
    lane_half_width_m: float = 1.75,
    divider_half_width_m: float = 0.25,
) -> list[NDArray[np.object_]]:
    """Shapely polygons per channel (``list`` of object arrays, one per channel, possibly empty)."""
    out: list[NDArray[np.object_]] = []
    for ch in channels:
        geoms: list[shapely.Geometry] = []
        if ch == "drivable":
            geoms += list(_lane_polygons(vmap, lane_half_width_m))
            geoms += list(_valid_polygons([e.polygon for e in vmap.drivable_areas]))
        elif ch in ("road_divider", "lane_divider"):
            kinds = ROAD_DIVIDER_KINDS if ch == "road_divider" else LANE_DIVIDER_KINDS
            lines = [d.polyline for d in vmap.dividers if d.kind in kinds]
            if lines:
                geoms += list(shapely.buffer(np.array([shapely.linestrings(ln) for ln in lines], dtype=object),
                                              divider_half_width_m))
        elif ch == "crosswalk":
            geoms += list(_valid_polygons([e.polygon for e in vmap.crosswalks]))
        elif ch == "walkway":
            geoms += list(_valid_polygons([e.polygon for e in vmap.walkways]))
        else:
            raise ValueError(f"unknown raster channel {ch!r}; expected one of {list(CHANNELS)}")
        out.append(np.array(geoms, dtype=object))
    return out


class MapRasterizer:
    """Lazily tiled, bit-packed raster of one map at one resolution (see the module docstring).

    ``resolution_m`` is the patch resolution; tiles are drawn at ``resolution_m / supersample``.
    At most ``max_tiles`` tiles (``tile_px**2`` bytes each) are kept; past that the cache is cleared.
    """

    def __init__(
        self,
        vmap: VectorMap,
        resolution_m: float,
        channels: Sequence[str] = CHANNELS,
        lane_half_width_m: float = 1.75,
        line_width_m: float = 0.5,
        supersample: int = 2,
        tile_px: int = 256,
        max_tiles: int = 2048,
    ) -> None:
        if len(channels) > 8:
            raise ValueError(f"at most 8 raster channels can be bit-packed, got {len(channels)}")
        if resolution_m <= 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        self.map_id = vmap.map_id
        self.channels = tuple(channels)
        self.resolution_m = float(resolution_m)
        self.pixel_m = float(resolution_m) / supersample
        self.tile_px = int(tile_px)
        if self.tile_px < 1 or self.tile_px & (self.tile_px - 1):
            raise ValueError(f"tile_px must be a power of two, got {tile_px}")
        self._tile_shift = self.tile_px.bit_length() - 1
        # pixel indices and tile offsets (slot << 2 shift) in int32 where they fit: half the memory traffic
        fits = (int(max_tiles) << (2 * self._tile_shift)) < 2**31
        self._index_dtype: type[np.signedinteger[Any]] = np.int32 if fits else np.int64
        self.max_tiles = int(max_tiles)
        half = max(line_width_m, 1.8 * resolution_m) / 2.0
        self._geoms = channel_geometries(vmap, self.channels, lane_half_width_m, half)
        self._trees = [shapely.STRtree(g) if len(g) else None for g in self._geoms]
        self._edges = [polygon_edges(g) for g in self._geoms]
        self._slots: dict[tuple[int, int], int] = {}
        self._tiles: U8 = np.zeros((16, self.tile_px, self.tile_px), dtype=np.uint8)
        self.tiles_built = 0

    # ------------------------------------------------------------------ tiles
    def _draw_tile(self, tx: int, ty: int) -> U8:
        """Bit-packed tile ``[tile_px (y), tile_px (x)]``: bit ``c`` set where channel ``c`` covers the
        pixel centre."""
        t, r = self.tile_px, self.pixel_m
        x0, y0 = tx * t * r, ty * t * r
        box = shapely.box(x0, y0, x0 + t * r, y0 + t * r)
        out = np.zeros((t, t), dtype=np.uint8)
        for c, (tree, edges) in enumerate(zip(self._trees, self._edges, strict=True)):
            if tree is None:
                continue
            hit = tree.query(box, predicate="intersects")
            if hit.size == 0:
                continue
            inside = scanline_fill(edges.of(hit), x0, y0, r, t)
            out |= (inside.astype(np.uint8) << c).astype(np.uint8)
        return out

    def _slot(self, key: tuple[int, int]) -> int:
        s = self._slots.get(key)
        if s is not None:
            return s
        s = len(self._slots)
        if s >= self._tiles.shape[0]:
            grown = np.zeros((self._tiles.shape[0] * 2, self.tile_px, self.tile_px), dtype=np.uint8)
            grown[: self._tiles.shape[0]] = self._tiles
            self._tiles = grown
        self._tiles[s] = self._draw_tile(*key)
        self._slots[key] = s
        self.tiles_built += 1
        return s

    def _gather(self, px: NDArray[Any], py: NDArray[Any]) -> U8:
        """Bit-packed values at global tile-pixel indices ``px``, ``py`` (same shape), building tiles as needed."""
        t, sh = self.tile_px, self._tile_shift
        tx, ty = px >> sh, py >> sh  # floor division by the power-of-two tile size, also for negatives
        tx0, ty0 = int(tx.min()), int(ty.min())
        w, h = int(tx.max()) - tx0 + 1, int(ty.max()) - ty0 + 1
        flat = (ty - ty0) * w + (tx - tx0)
        if w * h <= 4 * flat.size:
            used = np.flatnonzero(np.bincount(flat.reshape(-1), minlength=w * h))
        else:
            used = np.unique(flat)
        lut = np.full(w * h, -1, dtype=px.dtype)
        keys = [(tx0 + u % w, ty0 + u // w) for u in used.tolist()]
        missing = sum(k not in self._slots for k in keys)
        if self._slots and len(self._slots) + missing > self.max_tiles:
            self._slots.clear()  # simple bounded cache: start over rather than evict one by one
        for u, k in zip(used.tolist(), keys, strict=True):
            lut[u] = self._slot(k)
        if (len(self._slots) << (2 * sh)) >= 2**31:  # more tiles at once than int32 offsets can address
            lut, px, py = lut.astype(np.int64), px.astype(np.int64), py.astype(np.int64)
        mask = t - 1
        offset = (lut[flat] << (2 * sh)) + ((py & mask) << sh) + (px & mask)
        return self._tiles.reshape(-1)[offset]

    def sample(self, xy: ArrayLike) -> U8:
        """Bit-packed channel mask at world points ``xy [..., 2]`` (m): nearest tile pixel. Returns ``[...]``."""
        p = np.asarray(xy, dtype=np.float64)
        shape = p.shape[:-1]
        p = p.reshape(-1, 2)
        if p.shape[0] == 0:
            return np.zeros(shape, dtype=np.uint8)
        px = np.floor(p[:, 0] / self.pixel_m).astype(self._index_dtype)
        py = np.floor(p[:, 1] / self.pixel_m).astype(self._index_dtype)
        return self._gather(px, py).reshape(shape)

    def patches(self, origins: ArrayLike, headings: ArrayLike, size_px: int, resolution_m: float,
                behind_m: float) -> U8:
        """Rotated local patches ``uint8 [A, L, K, K]`` (0/1) for agents at ``origins [A, 2]`` (m)
        facing ``headings [A]`` (rad); layout in the module docstring."""
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
        h = np.asarray(headings, dtype=np.float64).reshape(-1)
        n = o.shape[0]
        nc = len(self.channels)
        if n == 0:
            return np.zeros((0, nc, size_px, size_px), dtype=np.uint8)
        # world = origin + R(h) [x_i, y_j]: separable in i and j, evaluated in tile-pixel units
        k = np.arange(size_px, dtype=np.float64) + 0.5
        lx = (-behind_m + k * resolution_m) / self.pixel_m  # [K]
        ly = (-size_px * resolution_m / 2.0 + k * resolution_m) / self.pixel_m
        c, s = np.cos(h)[:, None], np.sin(h)[:, None]
        ox, oy = (o[:, 0] / self.pixel_m)[:, None, None], (o[:, 1] / self.pixel_m)[:, None, None]
        wx = ox + (c * lx)[:, :, None] - (s * ly)[:, None, :]
        wy = oy + (s * lx)[:, :, None] + (c * ly)[:, None, :]
        dt = self._index_dtype
        bits = self._gather(np.floor(wx).astype(dt), np.floor(wy).astype(dt))  # [A, K, K]
        out = np.empty((n, nc, size_px, size_px), dtype=np.uint8)
        for ch in range(nc):
            np.bitwise_and(np.right_shift(bits, ch), 1, out=out[:, ch])
        return out


class PolygonEdges:
    """Oriented boundary edges of an array of polygonal geometries: ``xy [E, 4]`` rows ``(xa, ya, xb, yb)``
    (m), exterior rings counter-clockwise and holes clockwise, and ``start [G + 1]`` so that geometry ``g``
    owns rows ``start[g]:start[g + 1]``. Non-polygonal parts (lines, points of a ``make_valid`` result)
    have no area and no edges."""

    def __init__(self, xy: F64, start: NDArray[np.int64]) -> None:
        self.xy = xy
        self.start = start

    def of(self, geoms: NDArray[np.int64]) -> F64:
        """Edge rows of the geometries ``geoms`` (indices), concatenated."""
        a, b = self.start[geoms], self.start[geoms + 1]
        n = b - a
        if n.sum() == 0:
            return np.zeros((0, 4))
        rows = np.repeat(a - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
        return self.xy[rows]


def polygon_edges(geoms: NDArray[np.object_]) -> PolygonEdges:
    """:class:`PolygonEdges` of ``geoms`` (shapely geometries, any mix of polygons, multipolygons and
    collections)."""
    g = len(geoms)
    if g == 0:
        return PolygonEdges(np.zeros((0, 4)), np.zeros(1, np.int64))
    parts, owner = shapely.get_parts(np.asarray(geoms, dtype=object), return_index=True)
    poly = shapely.get_type_id(parts) == 3  # Polygon (multi-parts and collections were split above)
    parts, owner = parts[poly], owner[poly]
    rings = [shapely.get_exterior_ring(parts)]
    ring_owner = [owner]
    hole = [np.zeros(len(parts), bool)]
    n_holes = shapely.get_num_interior_rings(parts)
    for k in range(int(n_holes.max()) if len(parts) else 0):
        has = n_holes > k
        rings.append(shapely.get_interior_ring(parts[has], k))
        ring_owner.append(owner[has])
        hole.append(np.ones(int(has.sum()), bool))
    ring_arr = np.concatenate(rings) if rings else np.zeros(0, dtype=object)
    r_owner = np.concatenate(ring_owner).astype(np.int64)
    r_hole = np.concatenate(hole)
    xy, idx = shapely.get_coordinates(ring_arr, return_index=True)  # closed rings: last point == first
    same = idx[1:] == idx[:-1]
    seg = np.concatenate([xy[:-1][same], xy[1:][same]], axis=1)  # [E, 4] consecutive points of one ring
    seg_ring = idx[:-1][same]
    # shoelace: twice the signed area of each ring; counter-clockwise is positive
    cross = seg[:, 0] * seg[:, 3] - seg[:, 2] * seg[:, 1]
    area2 = np.bincount(seg_ring, weights=cross, minlength=len(ring_arr))
    flip = (area2[seg_ring] < 0) != r_hole[seg_ring]  # exteriors turned counter-clockwise, holes clockwise
    seg[flip] = seg[flip][:, [2, 3, 0, 1]]
    seg_owner = r_owner[seg_ring]
    order = np.argsort(seg_owner, kind="stable")
    counts = np.bincount(seg_owner, minlength=g)
    return PolygonEdges(seg[order], np.concatenate([[0], np.cumsum(counts)]).astype(np.int64))


def scanline_fill(edges: F64, x0: float, y0: float, pixel_m: float, size_px: int) -> NDArray[np.bool_]:
    """``bool [size_px (y), size_px (x)]``: which pixel centres ``(x0 + (j + 0.5) p, y0 + (i + 0.5) p)`` lie
    inside the union of the closed, oriented rings whose edges are ``edges [E, 4]`` (:class:`PolygonEdges`),
    by the nonzero winding rule. Every ring must be whole (not clipped to the tile), so that the
    crossings of each row sum to zero."""
    t = int(size_px)
    if edges.shape[0] == 0:
        return np.zeros((t, t), dtype=bool)
    xa, ya, xb, yb = (edges[:, k] for k in range(4))
    # rows whose centre y_i = y0 + (i + 0.5) p satisfies min(ya, yb) <= y_i < max(ya, yb) (half open)
    lo = np.ceil((np.minimum(ya, yb) - y0) / pixel_m - 0.5)
    hi = np.ceil((np.maximum(ya, yb) - y0) / pixel_m - 0.5)  # exclusive
    lo, hi = np.clip(lo, 0, t).astype(np.int64), np.clip(hi, 0, t).astype(np.int64)
    n = hi - lo
    keep = n > 0
    if not keep.any():
        return np.zeros((t, t), dtype=bool)
    e = np.repeat(np.flatnonzero(keep), n[keep])
    row = np.repeat(lo[keep] - np.cumsum(n[keep]) + n[keep], n[keep]) + np.arange(int(n[keep].sum()))
    yc = y0 + (row + 0.5) * pixel_m
    xc = xa[e] + (yc - ya[e]) * (xb[e] - xa[e]) / (yb[e] - ya[e])
    up = yb[e] > ya[e]
    # a centre right of an upward crossing is one winding more inside (left of the edge), and of a downward
    # crossing one less; the first affected column is the first centre strictly right of the crossing
    col = np.clip(np.floor((xc - x0) / pixel_m - 0.5).astype(np.int64) + 1, 0, t)
    acc = np.bincount(row * (t + 1) + col, weights=np.where(up, -1.0, 1.0), minlength=t * (t + 1))
    winding = np.cumsum(acc.astype(np.int16).reshape(t, t + 1)[:, :t], axis=1, dtype=np.int16)  # 4x the f64
    return winding != 0


_REGISTRY: weakref.WeakKeyDictionary[VectorMap, dict[tuple[object, ...], MapRasterizer]] = (
    weakref.WeakKeyDictionary()
)


def get_rasterizer(
    vmap: VectorMap,
    resolution_m: float,
    channels: Sequence[str] = CHANNELS,
    lane_half_width_m: float = 1.75,
    line_width_m: float = 0.5,
) -> MapRasterizer:
    """The cached :class:`MapRasterizer` of ``vmap`` for these settings (built on first use; dropped
    when the map object is garbage-collected)."""
    per_map = _REGISTRY.setdefault(vmap, {})
    key = (float(resolution_m), tuple(channels), float(lane_half_width_m), float(line_width_m))
    r = per_map.get(key)
    if r is None:
        r = MapRasterizer(vmap, resolution_m, channels, lane_half_width_m, line_width_m)
        per_map[key] = r
    return r


def local_rasters(
    vmap: VectorMap | None,
    origins: ArrayLike,
    headings: ArrayLike,
    size_px: int,
    resolution_m: float,
    behind_m: float,
    channels: Sequence[str] = CHANNELS,
    lane_half_width_m: float = 1.75,
    line_width_m: float = 0.5,
) -> U8:
    """Patches ``uint8 [A, L, K, K]`` (see :meth:`MapRasterizer.patches`); all zeros when ``vmap`` is None."""
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    if vmap is None:
        return np.zeros((o.shape[0], len(channels), size_px, size_px), dtype=np.uint8)
    r = get_rasterizer(vmap, resolution_m, channels, lane_half_width_m, line_width_m)
    return r.patches(o, headings, size_px, resolution_m, behind_m)


def reference_patch(
    vmap: VectorMap,
    origin: ArrayLike,
    heading: float,
    size_px: int,
    resolution_m: float,
    behind_m: float,
    channels: Sequence[str] = CHANNELS,
    lane_half_width_m: float = 1.75,
    line_width_m: float = 0.5,
) -> U8:
    """Exact patch ``uint8 [L, K, K]``: each channel's geometry tested at each rotated pixel centre
    (slow; the reference the tiled fast path is tested against)."""
    half = max(line_width_m, 1.8 * resolution_m) / 2.0
    geoms = channel_geometries(vmap, channels, lane_half_width_m, half)
    pts = _patch_world_points(np.asarray(origin, np.float64).reshape(1, 2), np.array([float(heading)]),
                              size_px, resolution_m, behind_m)[0]
    out = np.zeros((len(channels), size_px, size_px), dtype=np.uint8)
    for c, g in enumerate(geoms):
        if len(g) == 0:
            continue
        region = shapely.union_all(g)
        out[c] = shapely.intersects_xy(region, pts[..., 0], pts[..., 1]).astype(np.uint8)
    return out
