"""Procedural road layouts of the synthetic world, each an ordinary :class:`~simmf.maps.VectorMap`.

Conventions: world-frame metres, traffic drives on the right, lanes are 3.5 m wide, sidewalks 3 m,
crosswalks 4 m. Every road is built by :func:`_road` in a local frame (axis ``u`` from ``p0`` to
``p1``, left normal ``n``): *forward* lanes (travelling along ``u``) lie on the ``-n`` side, *backward*
lanes on the ``+n`` side; lane ``k = 0`` is the one next to the centre line. Divider kinds:

* ``DASHED`` between lanes of the same direction (also between an acceleration lane and the main lane),
* ``ROAD_DIVIDER`` along the median of divided roads (broken only where a crosswalk passes),
* ``DOUBLE_SOLID`` on the centre line of undivided two-way roads,
* ``CURB`` along every road edge,
* ``VIRTUAL`` for the continuation of lane lines through intersections.

Intersections are four-way: the box is a chamfered rectangle (the chamfer leaves a triangular corner
walkway joining the sidewalks of both roads); each arm has a crosswalk just outside the box; lane
connectors (``is_intersection=True``) link every incoming lane straight on, the innermost lane left
and the outermost lane right. Right-of-way is not stored in the map: the simulator derives it from the
approach speed limits (see :mod:`simmf.sources.synthetic.network`).

Layouts: ``"arterial"`` (divided 3+3 lane road with two mid-block crosswalks), ``"intersection"``
(a divided 2+2 arterial crossing an undivided 1+1 minor road), ``"merge"`` (a divided 2+2 road with an
on-ramp, acceleration lane and taper) and ``"town"`` (an ``nx`` x ``ny`` grid of blocks mixing arterials,
collectors and minor roads, with stub roads leading off the map).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps import Divider, DividerKind, Lane, PolygonElement, VectorMap
from simmf.maps.geometry import resample_polyline

F64 = NDArray[np.float64]

LANE_WIDTH = 3.5  #: m
SIDEWALK_WIDTH = 3.0  #: m
CROSSWALK_WIDTH = 4.0  #: m
CORNER = 3.0  #: m, chamfer leg at intersection corners (= sidewalk width)
MAP_VERSION = "v1"
SOURCE = "synthetic"

SPEED_FAST = 16.7  #: m/s (60 km/h)
SPEED_ARTERIAL = 13.9  #: m/s (50 km/h)
SPEED_COLLECTOR = 12.5  #: m/s (45 km/h)
SPEED_MINOR = 11.1  #: m/s (40 km/h)
SPEED_RAMP = 13.9  #: m/s
LATERAL_ACCEL = 2.5  #: m/s^2, used for the speed limit of turning connectors

LAYOUTS: tuple[str, ...] = ("arterial", "intersection", "merge", "town")

_DIRS: dict[str, tuple[float, float]] = {"E": (1.0, 0.0), "N": (0.0, 1.0), "W": (-1.0, 0.0), "S": (0.0, -1.0)}
_CCW = ("E", "N", "W", "S")


def _v(x: float, y: float) -> F64:
    return np.array([x, y], dtype=np.float64)


def _left(d: F64) -> F64:
    return np.array([-d[1], d[0]], dtype=np.float64)


def vertex_normals(pl: F64) -> F64:
    """Unit left normals ``[P, 2]`` at the vertices of a polyline ``[P, 2]`` (central differences)."""
    t = np.empty_like(pl)
    t[1:-1] = pl[2:] - pl[:-2]
    t[0] = pl[1] - pl[0]
    t[-1] = pl[-1] - pl[-2]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def offset_polyline(pl: F64, offset: float) -> F64:
    """The polyline shifted ``offset`` metres to its left (negative: right)."""
    return pl + offset * vertex_normals(pl)


def bezier(p0: F64, h0: F64, p3: F64, h3: F64, c0: float, c3: float, spacing: float = 0.5) -> F64:
    """Cubic Bezier from ``p0`` (unit heading ``h0``) to ``p3`` (heading ``h3``), control arms ``c0``, ``c3``
    metres; returned resampled at ``spacing`` metres, ``[P, 2]``."""
    t = np.linspace(0.0, 1.0, 200)[:, None]
    p1, p2 = p0 + c0 * h0, p3 - c3 * h3
    pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
    return resample_polyline(pts, spacing)


def strip_polygon(pl: F64, off0: float, off1: float) -> F64:
    """Polygon ``[P, 2]`` between the polyline offset by ``off0`` and by ``off1`` metres (left positive)."""
    a = offset_polyline(pl, off0)
    b = offset_polyline(pl, off1)
    return np.concatenate([a, b[::-1]])


@dataclasses.dataclass(frozen=True)
class RoadSpec:
    """Cross-section of a road: lane counts per direction, centre treatment and speed limit (m/s)."""

    fwd: int
    bwd: int
    median: str  # "barrier" (raised median, ROAD_DIVIDER) | "double_solid" | "none" (one-way)
    speed: float
    lane_width: float = LANE_WIDTH

    @property
    def median_half(self) -> float:
        return 0.5 if self.median == "barrier" else 0.0

    @property
    def right_half(self) -> float:
        """Distance (m) from the axis to the curb on the forward lanes' side (``-n``)."""
        return self.median_half + self.fwd * self.lane_width

    @property
    def left_half(self) -> float:
        return self.median_half + self.bwd * self.lane_width

    @property
    def half_width(self) -> float:
        return max(self.right_half, self.left_half)

    def reversed(self) -> RoadSpec:
        return dataclasses.replace(self, fwd=self.bwd, bwd=self.fwd)


@dataclasses.dataclass
class RoadLanes:
    """Lane ids of a built road: ``fwd[k]`` / ``bwd[k]`` list the segments of lane ``k`` in travel order."""

    fwd: list[list[str]]
    bwd: list[list[str]]


class _Builder:
    """Accumulates lanes (with their graph), dividers and polygons, then freezes a :class:`VectorMap`."""

    def __init__(self, map_id: str) -> None:
        self.map_id = map_id
        self._lanes: dict[str, dict[str, Any]] = {}
        self.dividers: list[Divider] = []
        self.crosswalks: list[PolygonElement] = []
        self.walkways: list[PolygonElement] = []
        self.drivable: list[PolygonElement] = []

    def lane(self, lane_id: str, centerline: F64, speed: float, width: float = LANE_WIDTH,
             is_intersection: bool = False) -> str:
        if lane_id in self._lanes:
            raise ValueError(f"duplicate lane id {lane_id!r} while building {self.map_id!r}")
        c = np.asarray(centerline, dtype=np.float64)
        if len(c) == 2:  # interior vertices every 5 m keep the lane-segment KD-tree queries local
            c = resample_polyline(c, 5.0)
        self._lanes[lane_id] = {
            "centerline": c, "width": width, "speed": float(speed), "is_intersection": is_intersection,
            "succ": [], "pred": [], "left": [], "right": [],
        }
        return lane_id

    def link(self, a: str, b: str) -> None:
        self._lanes[a]["succ"].append(b)
        self._lanes[b]["pred"].append(a)

    def neighbors(self, left: str, right: str) -> None:
        """``left`` lies to the left of ``right`` (same direction of travel)."""
        self._lanes[right]["left"].append(left)
        self._lanes[left]["right"].append(right)

    def centerline(self, lane_id: str) -> F64:
        c: F64 = self._lanes[lane_id]["centerline"]
        return c

    def divider(self, kind: DividerKind, pl: F64, spacing: float = 5.0) -> None:
        pl = np.asarray(pl, dtype=np.float64)
        if np.linalg.norm(np.diff(pl, axis=0), axis=1).sum() < 0.5:
            return
        if len(pl) == 2:
            pl = resample_polyline(pl, spacing)
        self.dividers.append(Divider(f"div{len(self.dividers):05d}", kind, pl))

    def crosswalk(self, poly: F64) -> None:
        self.crosswalks.append(PolygonElement(f"cw{len(self.crosswalks):04d}", np.asarray(poly, np.float64)))

    def walkway(self, poly: F64) -> None:
        self.walkways.append(PolygonElement(f"walk{len(self.walkways):04d}", np.asarray(poly, np.float64)))

    def drivable_area(self, poly: F64) -> None:
        self.drivable.append(PolygonElement(f"drv{len(self.drivable):04d}", np.asarray(poly, np.float64)))

    def build(self) -> VectorMap:
        lanes = []
        for lid, d in self._lanes.items():
            c, w = d["centerline"], d["width"]
            lanes.append(Lane(
                lane_id=lid,
                centerline=c,
                left_boundary=offset_polyline(c, w / 2),
                right_boundary=offset_polyline(c, -w / 2),
                successors=tuple(d["succ"]),
                predecessors=tuple(d["pred"]),
                left_neighbors=tuple(d["left"]),
                right_neighbors=tuple(d["right"]),
                is_intersection=d["is_intersection"],
                speed_limit=d["speed"],
            ))
        return VectorMap(
            map_id=self.map_id,
            lanes=tuple(lanes),
            dividers=tuple(self.dividers),
            crosswalks=tuple(self.crosswalks),
            walkways=tuple(self.walkways),
            drivable_areas=tuple(self.drivable),
            source=SOURCE,
        )


def _spans_minus(t0: float, t1: float, gaps: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """``[t0, t1]`` minus the union of ``gaps``, as sorted intervals longer than 0.5 m."""
    out: list[tuple[float, float]] = []
    cur = t0
    for g0, g1 in sorted(gaps):
        if g1 <= cur or g0 >= t1:
            continue
        if g0 > cur:
            out.append((cur, g0))
        cur = max(cur, g1)
    if cur < t1:
        out.append((cur, t1))
    return [(a, b) for a, b in out if b - a > 0.5]


def _road(
    b: _Builder,
    name: str,
    p0: F64,
    p1: F64,
    spec: RoadSpec,
    *,
    cut_every: float = 60.0,
    extra_cuts: Sequence[float] = (),
    crosswalks_at: Sequence[float] = (),
    sidewalk_right: bool = True,
    sidewalk_left: bool = True,
    right_edge_gaps: Sequence[tuple[float, float]] = (),
    right_sidewalk_gaps: Sequence[tuple[float, float]] | None = None,
    no_cuts: Sequence[tuple[float, float]] = (),
) -> RoadLanes:
    """A straight road from ``p0`` to ``p1`` (see module docstring for the frame).

    Lanes are split into segments at ``extra_cuts`` and about every ``cut_every`` metres (except inside the
    ``no_cuts`` intervals, e.g. beside an acceleration lane, so that neighbours stay aligned). Mid-block
    crosswalks (centred at the given distances along the axis) cut the median barrier. ``right_edge_gaps``
    (intervals along the axis) remove the right curb there (used where a ramp joins), and the right
    sidewalk too unless ``right_sidewalk_gaps`` is given.
    """
    length = float(np.linalg.norm(p1 - p0))
    u = (p1 - p0) / length
    n = _left(u)
    m, w = spec.median_half, spec.lane_width

    def at(t: float, off: float) -> F64:
        return p0 + u * t + n * off

    mandatory = sorted({float(c) for c in extra_cuts if 1.0 < c < length - 1.0})
    nseg = max(1, round(length / cut_every))
    ts = [0.0, *mandatory, length]
    for t in (length * i / nseg for i in range(1, nseg)):
        if min(abs(t - x) for x in ts) >= 10.0 and not any(a0 < t < a1 for a0, a1 in no_cuts):
            ts.append(t)
    ts = sorted(ts)
    segs = list(itertools.pairwise(ts))

    fwd: list[list[str]] = []
    for k in range(spec.fwd):
        off = -(m + (k + 0.5) * w)
        ids = [b.lane(f"{name}:f{k}:{i}", np.stack([at(t0, off), at(t1, off)]), spec.speed, w)
               for i, (t0, t1) in enumerate(segs)]
        for a, c in itertools.pairwise(ids):
            b.link(a, c)
        fwd.append(ids)
    bwd: list[list[str]] = []
    for k in range(spec.bwd):
        off = m + (k + 0.5) * w
        ids = [b.lane(f"{name}:b{k}:{i}", np.stack([at(t1, off), at(t0, off)]), spec.speed, w)
               for i, (t0, t1) in enumerate(reversed(segs))]
        for a, c in itertools.pairwise(ids):
            b.link(a, c)
        bwd.append(ids)
    for lanes in (fwd, bwd):
        for k in range(1, len(lanes)):
            for left, right in zip(lanes[k - 1], lanes[k], strict=True):
                b.neighbors(left, right)

    for t0, t1 in segs:
        for k in range(1, spec.fwd):
            b.divider(DividerKind.DASHED, np.stack([at(t0, -(m + k * w)), at(t1, -(m + k * w))]))
        for k in range(1, spec.bwd):
            b.divider(DividerKind.DASHED, np.stack([at(t0, m + k * w), at(t1, m + k * w)]))
    cw_gaps = [(tc - CROSSWALK_WIDTH / 2, tc + CROSSWALK_WIDTH / 2) for tc in crosswalks_at]
    if spec.median == "barrier":
        for t0, t1 in _spans_minus(0.0, length, cw_gaps):
            b.divider(DividerKind.ROAD_DIVIDER, np.stack([at(t0, 0.0), at(t1, 0.0)]))
    elif spec.median == "double_solid" and spec.fwd and spec.bwd:
        b.divider(DividerKind.DOUBLE_SOLID, np.stack([at(0.0, 0.0), at(length, 0.0)]))
    rh, lh = spec.right_half, spec.left_half
    for t0, t1 in _spans_minus(0.0, length, right_edge_gaps):
        b.divider(DividerKind.CURB, np.stack([at(t0, -rh), at(t1, -rh)]))
    sw_gaps = right_edge_gaps if right_sidewalk_gaps is None else right_sidewalk_gaps
    for t0, t1 in _spans_minus(0.0, length, sw_gaps):
        if sidewalk_right:
            b.walkway(np.stack([at(t0, -rh), at(t1, -rh), at(t1, -rh - SIDEWALK_WIDTH), at(t0, -rh - SIDEWALK_WIDTH)]))
    b.divider(DividerKind.CURB, np.stack([at(0.0, lh), at(length, lh)]))
    if sidewalk_left:
        b.walkway(np.stack([at(0.0, lh + SIDEWALK_WIDTH), at(length, lh + SIDEWALK_WIDTH), at(length, lh),
                            at(0.0, lh)]))
    b.drivable_area(np.stack([at(0.0, -rh), at(length, -rh), at(length, lh), at(0.0, lh)]))
    for tc in crosswalks_at:
        h = CROSSWALK_WIDTH / 2
        b.crosswalk(np.stack([at(tc - h, -rh), at(tc + h, -rh), at(tc + h, lh), at(tc - h, lh)]))
    return RoadLanes(fwd=fwd, bwd=bwd)


@dataclasses.dataclass
class _Arm:
    """One arm of an intersection as seen from its centre: ``spec`` oriented outward (``fwd`` = lanes
    leaving the intersection), ids of the first segments of outgoing lanes and last segments of incoming
    lanes (index ``k`` = lane ``k`` from the centre line)."""

    spec: RoadSpec
    out_ids: list[str]
    in_ids: list[str]


def _box(specs: dict[str, RoadSpec]) -> tuple[float, float]:
    """Half sizes ``(Bx, By)`` (m) of the intersection box for arms ``specs`` (keys among E, N, W, S)."""
    wns = max((specs[d].half_width for d in ("N", "S") if d in specs), default=LANE_WIDTH)
    wew = max((specs[d].half_width for d in ("E", "W") if d in specs), default=LANE_WIDTH)
    return wns + CORNER, wew + CORNER


def _intersection(b: _Builder, name: str, center: F64, arms: dict[str, _Arm], bx: float, by: float) -> None:
    """Lane connectors, virtual dividers, crosswalks, corner walkways and the box drivable area."""
    half = {"E": bx, "W": bx, "N": by, "S": by}

    def frame(d: str) -> tuple[F64, F64]:
        u = np.array(_DIRS[d])
        return u, _left(u)

    def in_point(d: str, k: int) -> F64:
        u, n = frame(d)
        sp = arms[d].spec
        return center + u * half[d] + n * (sp.median_half + (k + 0.5) * sp.lane_width)

    def out_point(d: str, k: int) -> F64:
        u, n = frame(d)
        sp = arms[d].spec
        return center + u * half[d] - n * (sp.median_half + (k + 0.5) * sp.lane_width)

    def dir_name(vec: F64) -> str:
        for k, dv in _DIRS.items():
            if float(np.dot(vec, dv)) > 0.9:
                return k
        raise AssertionError(vec)

    for d, arm in arms.items():
        u, n = frame(d)
        travel = -u
        targets = [("S", dir_name(-u)), ("L", dir_name(_left(travel))), ("R", dir_name(-_left(travel)))]
        n_in = len(arm.in_ids)
        for move, d2 in targets:
            if d2 not in arms or d2 == d:
                continue
            n_out = len(arms[d2].out_ids)
            if n_out == 0 or n_in == 0:
                continue
            if move == "S":
                pairs = [(k, min(k, n_out - 1)) for k in range(n_in)]
            elif move == "L":
                pairs = [(0, 0)]
            else:
                pairs = [(n_in - 1, n_out - 1)]
            u2 = np.array(_DIRS[d2])
            for k, k2 in pairs:
                p0, p3 = in_point(d, k), out_point(d2, k2)
                delta = p3 - p0
                if move == "S":
                    c = float(np.linalg.norm(delta)) / 3.0
                    cl = bezier(p0, travel, p3, u2, c, c)
                    speed = arm.spec.speed
                else:
                    a0 = abs(float(np.dot(delta, travel)))
                    a3 = abs(float(np.dot(delta, u2)))
                    cl = bezier(p0, travel, p3, u2, 0.5523 * a0, 0.5523 * a3)
                    speed = min(arm.spec.speed, math.sqrt(LATERAL_ACCEL * 0.5 * (a0 + a3)))
                lid = b.lane(f"{name}:{d}{k}>{d2}{k2}", cl, speed, arm.spec.lane_width, is_intersection=True)
                b.link(arm.in_ids[k], lid)
                b.link(lid, arms[d2].out_ids[k2])
        # virtual continuation of lane lines between adjacent straight connectors
        od = dir_name(-u)
        if od in arms:
            sp, spo = arm.spec, arms[od].spec
            uo, no = frame(od)
            for k in range(1, min(n_in, len(arms[od].out_ids))):
                a = center + u * half[d] + n * (sp.median_half + k * sp.lane_width)
                c = center + uo * half[od] - no * (spo.median_half + k * spo.lane_width)
                b.divider(DividerKind.VIRTUAL, np.stack([a, c]), spacing=2.0)
        # crosswalk just outside the box
        rh, lh = arm.spec.right_half, arm.spec.left_half
        t0, t1 = half[d] + 0.5, half[d] + 0.5 + CROSSWALK_WIDTH
        b.crosswalk(np.stack([center + u * t0 - n * rh, center + u * t1 - n * rh,
                              center + u * t1 + n * lh, center + u * t0 + n * lh]))

    # corner walkways (triangles) and the chamfered box
    ring: list[F64] = []
    for i, d1 in enumerate(_CCW):
        d2 = _CCW[(i + 1) % 4]
        u1, n1 = frame(d1)
        u2, n2 = frame(d2)
        w1 = arms[d1].spec.left_half if d1 in arms else 0.0
        w2 = arms[d2].spec.right_half if d2 in arms else 0.0
        pa = center + u1 * half[d1] + n1 * w1
        pc = center + u2 * half[d2] - n2 * w2
        corner = center + u1 * half[d1] + u2 * half[d2]
        b.walkway(np.stack([pa, corner, pc]))
        ring += [pa, pc]
    b.drivable_area(np.stack(ring))


# ---------------------------------------------------------------------------------------- layouts
def _map_id(layout: str, size: dict[str, Any], defaults: dict[str, Any], seed: int = 0) -> str:
    parts = [f"synthetic-{layout}"]
    if layout == "town":
        parts.append(f"{size['nx']}x{size['ny']}")
    for k in sorted(size):
        if k in ("nx", "ny"):
            continue
        if size[k] != defaults[k]:
            parts.append(f"{k}{size[k]:g}")
    if seed:
        parts.append(f"s{seed}")
    parts.append(MAP_VERSION)
    return "-".join(parts)


def arterial_map(length: float = 400.0, lanes: int = 3) -> VectorMap:
    """A divided arterial along +x from ``x = 0`` to ``length`` with ``lanes`` lanes per direction, a
    raised median (ROAD_DIVIDER), sidewalks on both sides and mid-block crosswalks at 1/3 and 7/10."""
    b = _Builder(_map_id("arterial", {"length": length, "lanes": lanes}, {"length": 400.0, "lanes": 3}))
    spec = RoadSpec(lanes, lanes, "barrier", SPEED_ARTERIAL)
    cws = [round(length / 3.0), round(0.7 * length)]
    _road(b, "art", _v(0.0, 0.0), _v(length, 0.0), spec, cut_every=50.0, crosswalks_at=cws)
    return b.build()


def intersection_map(arm_length: float = 150.0, major_lanes: int = 2, minor_lanes: int = 1) -> VectorMap:
    """A four-way intersection at the origin: a divided arterial (``major_lanes`` per direction) along x
    crossing an undivided minor road (``minor_lanes`` per direction, DOUBLE_SOLID centre) along y."""
    size = {"arm_length": arm_length, "major_lanes": major_lanes, "minor_lanes": minor_lanes}
    b = _Builder(_map_id("intersection", size, {"arm_length": 150.0, "major_lanes": 2, "minor_lanes": 1}))
    major = RoadSpec(major_lanes, major_lanes, "barrier", SPEED_ARTERIAL)
    minor = RoadSpec(minor_lanes, minor_lanes, "double_solid", SPEED_MINOR)
    specs = {"E": major, "W": major, "N": minor, "S": minor}
    bx, by = _box(specs)
    center = _v(0.0, 0.0)
    half = {"E": bx, "W": bx, "N": by, "S": by}
    arms: dict[str, _Arm] = {}
    for d, sp in specs.items():
        u = np.array(_DIRS[d])
        p0 = center + u * half[d]
        rl = _road(b, d, p0, p0 + u * arm_length, sp, cut_every=50.0)
        arms[d] = _Arm(sp, [ids[0] for ids in rl.fwd], [ids[-1] for ids in rl.bwd])
    _intersection(b, "X", center, arms, bx, by)
    return b.build()


def merge_map(length: float = 500.0) -> VectorMap:
    """A divided 2+2 road along x (``-length/2 .. length/2``) with an on-ramp from the south joining the
    eastbound carriageway: ramp -> 120 m acceleration lane (DASHED to the main lane, lane changes
    allowed) -> 40 m taper merging into the outer main lane (the lane graph merges there)."""
    b = _Builder(_map_id("merge", {"length": length}, {"length": 500.0}))
    w = LANE_WIDTH
    spec = RoadSpec(2, 2, "barrier", SPEED_FAST)
    x0, x1 = -length / 2, length / 2
    xa, xb, xc = -60.0, 60.0, 100.0  # acceleration lane start, taper start, taper end
    y_out = -(spec.median_half + 1.5 * w)  # outer eastbound lane centre
    y_acc = y_out - w
    r = 30.0  # ramp curve radius (m)
    xr = xa - r  # x of the straight part of the ramp
    rl = _road(b, "main", _v(x0, 0.0), _v(x1, 0.0), spec, cut_every=60.0,
               extra_cuts=[xa - x0, xb - x0, xc - x0], no_cuts=[(xa - x0, xb - x0)],
               crosswalks_at=[-170.0 - x0, 180.0 - x0],
               right_edge_gaps=[(xa - x0, xc - x0)], right_sidewalk_gaps=[(xr - w / 2 - x0, xc - x0)])
    main_out = rl.fwd[1]

    def seg_at(ids: list[str], x: float) -> str:
        for lid in ids:
            c = b.centerline(lid)
            if c[0, 0] - 1e-6 <= x < c[-1, 0] - 1e-6:
                return lid
        raise AssertionError(x)

    # ramp: straight north along x = xr, then a quarter circle (radius R, turning right) onto y_acc
    y_ramp0 = y_acc - r - 80.0
    ramp0 = b.lane("ramp:0", np.stack([_v(xr, y_ramp0), _v(xr, y_acc - r)]), SPEED_RAMP)
    th = np.linspace(np.pi, np.pi / 2, 60)
    arc = np.stack([xa + r * np.cos(th), (y_acc - r) + r * np.sin(th)], axis=1)
    ramp1 = b.lane("ramp:1", resample_polyline(arc, 0.5), min(SPEED_RAMP, math.sqrt(LATERAL_ACCEL * r)))
    acc = b.lane("acc:0", np.stack([_v(xa, y_acc), _v(xb, y_acc)]), SPEED_FAST)
    xs = np.linspace(xb, xc, 81)
    f = (xs - xb) / (xc - xb)
    taper_cl = np.stack([xs, y_acc + w * (3 * f**2 - 2 * f**3)], axis=1)
    taper = b.lane("acc:taper", taper_cl, SPEED_FAST)
    b.link(ramp0, ramp1)
    b.link(ramp1, acc)
    b.link(acc, taper)
    b.link(taper, seg_at(main_out, xc + 1.0))
    b.neighbors(seg_at(main_out, xa + 1.0), acc)
    # dividers: dashed between accel and main lane, curbs along ramp, accel lane and taper
    b.divider(DividerKind.DASHED, np.stack([_v(xa, y_out - w / 2), _v(xb, y_out - w / 2)]))
    ramp_cl = np.concatenate([b.centerline(ramp0), b.centerline(ramp1)[1:]])
    outer = np.concatenate([offset_polyline(ramp_cl, -w / 2),
                            offset_polyline(np.stack([_v(xa, y_acc), _v(xb, y_acc)]), -w / 2),
                            offset_polyline(taper_cl, -w / 2)[1:]])
    b.divider(DividerKind.CURB, resample_polyline(outer, 2.0))
    b.divider(DividerKind.CURB, resample_polyline(offset_polyline(ramp_cl, w / 2), 2.0))
    # drivable areas
    b.drivable_area(strip_polygon(ramp_cl, -w / 2, w / 2))
    b.drivable_area(strip_polygon(np.concatenate([np.stack([_v(xa, y_acc), _v(xb, y_acc)]), taper_cl[1:]]),
                                  -w / 2, w / 2))
    # sidewalks: main south side up to the gore, west of the ramp, east of the ramp (in straight pieces)
    rh = spec.right_half
    s = SIDEWALK_WIDTH
    b.walkway(np.stack([_v(xr - w / 2 - s, y_acc - r), _v(xr - w / 2, y_acc - r), _v(xr - w / 2, -rh - s),
                        _v(xr - w / 2 - s, -rh - s)]))
    b.walkway(np.stack([_v(xr - w / 2 - s, y_ramp0), _v(xr - w / 2, y_ramp0), _v(xr - w / 2, y_acc - r),
                        _v(xr - w / 2 - s, y_acc - r)]))
    b.walkway(np.stack([_v(xr + w / 2, y_ramp0), _v(xr + w / 2 + s, y_ramp0), _v(xr + w / 2 + s, y_acc - r),
                        _v(xr + w / 2, y_acc - r)]))
    for a0, a1 in ((np.pi, 5 * np.pi / 6), (5 * np.pi / 6, 2 * np.pi / 3), (2 * np.pi / 3, np.pi / 2)):
        tt = np.linspace(a0, a1, 12)
        piece = np.stack([xa + r * np.cos(tt), (y_acc - r) + r * np.sin(tt)], axis=1)
        b.walkway(strip_polygon(piece, -w / 2 - s, -w / 2))
    b.walkway(np.stack([_v(xa, y_acc - w / 2), _v(xb, y_acc - w / 2), _v(xb, y_acc - w / 2 - s),
                        _v(xa, y_acc - w / 2 - s)]))
    b.walkway(strip_polygon(taper_cl, -w / 2 - s, -w / 2))
    # crosswalk across the ramp (connects the sidewalks west and east of it)
    yc = y_acc - r - 40.0
    b.crosswalk(np.stack([_v(xr - w / 2, yc - 2), _v(xr + w / 2, yc - 2), _v(xr + w / 2, yc + 2),
                          _v(xr - w / 2, yc + 2)]))
    return b.build()


def _town_class(index: int, seed: int, kind: str) -> RoadSpec:
    k = (index + seed) % 3
    if kind == "row":
        return RoadSpec(2, 2, "barrier", SPEED_ARTERIAL) if k == 1 else RoadSpec(1, 1, "double_solid", SPEED_MINOR)
    return RoadSpec(2, 2, "double_solid", SPEED_COLLECTOR) if k == 1 else RoadSpec(1, 1, "double_solid", SPEED_MINOR)


def town_map(nx: int = 6, ny: int = 6, block: float = 140.0, stub: float = 60.0, seed: int = 0) -> VectorMap:
    """A grid of ``nx`` x ``ny`` blocks: ``(nx + 1) * (ny + 1)`` four-way intersections ``block`` metres
    apart, stub roads of ``stub`` metres leading off the map. Every third east-west road is a divided
    arterial (mid-block crosswalks), every third north-south road an undivided 2+2 collector, the rest
    undivided 1+1 minor roads. ``seed`` shifts which rows/columns get which class."""
    for name, val in (("nx", nx), ("ny", ny)):
        if not isinstance(val, (int, np.integer)) or val < 1:
            raise ValueError(f"town size {name} must be an integer >= 1, got {val!r}")
    if block < 60.0:
        raise ValueError(f"town size 'block' must be >= 60 m, got {block!r}")
    if stub < 20.0:
        raise ValueError(f"town size 'stub' must be >= 20 m, got {stub!r}")
    size = {"nx": int(nx), "ny": int(ny), "block": float(block), "stub": float(stub)}
    b = _Builder(_map_id("town", size, {"nx": 6, "ny": 6, "block": 140.0, "stub": 60.0}, seed))
    rows = [_town_class(j, seed, "row") for j in range(ny + 1)]
    cols = [_town_class(i, seed, "col") for i in range(nx + 1)]
    arms: dict[tuple[int, int], dict[str, _Arm]] = {(i, j): {} for i in range(nx + 1) for j in range(ny + 1)}
    boxes = {(i, j): _box({"E": rows[j], "W": rows[j], "N": cols[i], "S": cols[i]})
             for i in range(nx + 1) for j in range(ny + 1)}

    def add_arm(key: tuple[int, int], d: str, spec: RoadSpec, rl: RoadLanes, starts_here: bool) -> None:
        if starts_here:  # road axis points outward from this intersection
            arms[key][d] = _Arm(spec, [ids[0] for ids in rl.fwd], [ids[-1] for ids in rl.bwd])
        else:
            arms[key][d] = _Arm(spec.reversed(), [ids[0] for ids in rl.bwd], [ids[-1] for ids in rl.fwd])

    for j in range(ny + 1):  # east-west roads
        y = j * block
        sp = rows[j]
        for i in range(-1, nx + 1):
            xa = -stub - boxes[(0, j)][0] if i == -1 else i * block + boxes[(i, j)][0]
            xb = nx * block + boxes[(nx, j)][0] + stub if i == nx else (i + 1) * block - boxes[(i + 1, j)][0]
            inner = 0 <= i < nx
            cws = [0.5 * (xb - xa)] if inner and sp.median == "barrier" else []
            rl = _road(b, f"r{j}:{i}", _v(xa, y), _v(xb, y), sp, cut_every=max(xb - xa, 1.0) / (2 if inner else 1),
                       crosswalks_at=cws)
            if i >= 0:
                add_arm((i, j), "E", sp, rl, True)
            if i < nx:
                add_arm((i + 1, j), "W", sp, rl, False)
    for i in range(nx + 1):  # north-south roads
        x = i * block
        sp = cols[i]
        for j in range(-1, ny + 1):
            ya = -stub - boxes[(i, 0)][1] if j == -1 else j * block + boxes[(i, j)][1]
            yb = ny * block + boxes[(i, ny)][1] + stub if j == ny else (j + 1) * block - boxes[(i, j + 1)][1]
            inner = 0 <= j < ny
            rl = _road(b, f"c{i}:{j}", _v(x, ya), _v(x, yb), sp, cut_every=max(yb - ya, 1.0) / (2 if inner else 1))
            if j >= 0:
                add_arm((i, j), "N", sp, rl, True)
            if j < ny:
                add_arm((i, j + 1), "S", sp, rl, False)
    for (i, j), a in arms.items():
        bx, by = boxes[(i, j)]
        _intersection(b, f"X{i}.{j}", _v(i * block, j * block), a, bx, by)
    return b.build()


_BUILDERS: dict[str, Callable[..., VectorMap]] = {
    "arterial": arterial_map,
    "intersection": intersection_map,
    "merge": merge_map,
    "town": town_map,
}
_SIZE_KEYS: dict[str, tuple[str, ...]] = {
    "arterial": ("length", "lanes"),
    "intersection": ("arm_length", "major_lanes", "minor_lanes"),
    "merge": ("length",),
    "town": ("nx", "ny", "block", "stub"),
}
_CACHE: dict[tuple[str, int, tuple[tuple[str, Any], ...]], VectorMap] = {}


def build_map(layout: str, seed: int = 0, **size: Any) -> VectorMap:
    """Build (or return the cached) map of ``layout`` ("arterial", "intersection", "merge", "town").

    ``size`` takes the layout's size options (arterial: ``length``, ``lanes``; intersection:
    ``arm_length``, ``major_lanes``, ``minor_lanes``; merge: ``length``; town: ``nx``, ``ny``, ``block``,
    ``stub``). ``seed`` only changes the town (which roads are arterials); the other layouts are fixed.
    The same arguments always return the same object, so scenes share their map.
    """
    if layout not in _BUILDERS:
        raise ValueError(f"unknown synthetic layout {layout!r}; expected one of {list(LAYOUTS)}")
    bad = sorted(set(size) - set(_SIZE_KEYS[layout]))
    if bad:
        raise ValueError(f"layout {layout!r} has no size option(s) {bad}; known: {list(_SIZE_KEYS[layout])}")
    key = (layout, int(seed) if layout == "town" else 0, tuple(sorted(size.items())))
    if key not in _CACHE:
        if layout == "town":
            _CACHE[key] = town_map(seed=int(seed), **size)
        else:
            _CACHE[key] = _BUILDERS[layout](**size)
    return _CACHE[key]
