"""Configuration of the clique former: :class:`CliqueConfig` and the ablation presets.

Per-agent-type-pair radii are given as mappings from an unordered pair code to metres. Codes use
one letter per :class:`~simmf.scene.types.AgentType`: ``V`` vehicle, ``P`` pedestrian, ``C``
cyclist; ``"VP"`` and ``"PV"`` name the same pair. Every pair must be covered (a missing pair is an
error, so that a new agent type is never silently ignored).

Defaults (metres):

===== ========== ============ ===========
pair  distance   direction    lane cap
      ``d0``     ``D``        ``c``
===== ========== ============ ===========
VV    20         6            40
VP    5          3            15
VC    10         4            30
PP    3          2            0 (no lane relation between pedestrians)
PC    4          2.5          10
CC    5          3            20
===== ========== ============ ===========

``d0`` for VV/VP/PP are ScePT's nuScenes ``adj_radius``. Cyclists are not in ScePT; we put them
between the two: they share the carriageway with vehicles at moderate speed (VC 10 m, half of VV)
and move faster than pedestrians (CC 5 m, PC 4 m). ``D`` (the direction criterion's separation)
must be below ``d0`` to have any effect (a pair whose straight-line futures come within ``D < d0``
is also within ``d0``); the defaults are about a third of ``d0`` for vehicles (a lane and a half)
and two thirds for pedestrians (personal space). ``c`` is how far the lane criterion reaches.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.maps.elements import BARRIER_KINDS_DEFAULT, DividerKind
from simmf.scene.types import AgentType

#: Letter of each agent type in pair codes.
TYPE_LETTER: dict[AgentType, str] = {AgentType.VEHICLE: "V", AgentType.PEDESTRIAN: "P", AgentType.CYCLIST: "C"}
NUM_TYPES = len(AgentType)

DEFAULT_DISTANCE_RADIUS: dict[str, float] = {"VV": 20.0, "VP": 5.0, "VC": 10.0, "PP": 3.0, "PC": 4.0, "CC": 5.0}
DEFAULT_DIRECTION_RADIUS: dict[str, float] = {"VV": 6.0, "VP": 3.0, "VC": 4.0, "PP": 2.0, "PC": 2.5, "CC": 3.0}
DEFAULT_LANE_RADIUS: dict[str, float] = {"VV": 40.0, "VP": 15.0, "VC": 30.0, "PP": 0.0, "PC": 10.0, "CC": 20.0}

#: Names accepted by :meth:`CliqueConfig.preset` (the paper's ablations).
PRESETS: tuple[str, ...] = ("simmf", "scept", "wo_B", "wo_O", "wo_D")


_CANONICAL: tuple[str, ...] = ("VV", "VP", "VC", "PP", "PC", "CC")


class PairTable(Mapping[str, float]):
    """Immutable, hashable table of radii (m) by unordered type pair (``"VP"`` == ``"PV"``).

    Keys are stored in canonical order (``VV, VP, VC, PP, PC, CC``); lookups accept either order.
    Built by :class:`CliqueConfig` from any mapping (validated by :func:`pair_matrix`).
    """

    __slots__ = ("_d",)

    def __init__(self, name: str, table: Mapping[str, float], allow_zero: bool = False) -> None:
        m = pair_matrix(name, table, allow_zero)
        idx = {v: int(k) for k, v in TYPE_LETTER.items()}
        self._d = {k: float(m[idx[k[0]], idx[k[1]]]) for k in _CANONICAL}

    def __getitem__(self, key: str) -> float:
        k = str(key).strip().upper()
        return self._d[k] if k in self._d else self._d[k[::-1]]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(tuple(self._d.items()))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, PairTable):
            return self._d == other._d
        if isinstance(other, Mapping):
            try:
                return self._d == PairTable("other", other, allow_zero=True)._d
            except ValueError:
                return False
        return NotImplemented

    def __repr__(self) -> str:
        return f"PairTable({self._d})"


def pair_matrix(name: str, table: Mapping[str, float], allow_zero: bool = False) -> NDArray[np.float64]:
    """Symmetric ``[3, 3]`` matrix (indexed by AgentType codes) from a pair-code table (m).

    Raises ``ValueError`` naming ``name`` for an unknown code, a missing pair, conflicting values
    for ``"XY"``/``"YX"``, or a negative / non-finite (or zero unless ``allow_zero``) radius.
    """
    letter_to_type = {v: int(k) for k, v in TYPE_LETTER.items()}
    m = np.full((NUM_TYPES, NUM_TYPES), np.nan)
    for code, value in table.items():
        key = str(code).strip().upper()
        if len(key) != 2 or key[0] not in letter_to_type or key[1] not in letter_to_type:
            raise ValueError(
                f"CliqueConfig.{name}: unknown type-pair code {code!r}; expected two of "
                f"{sorted(letter_to_type)} (e.g. 'VP')"
            )
        v = float(value)
        if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
            need = ">= 0" if allow_zero else "> 0"
            raise ValueError(f"CliqueConfig.{name}[{code!r}] must be a finite radius {need} m, got {value!r}")
        a, b = letter_to_type[key[0]], letter_to_type[key[1]]
        for x, y in ((a, b), (b, a)):
            if np.isfinite(m[x, y]) and m[x, y] != v:
                raise ValueError(f"CliqueConfig.{name}: pair {key} given twice with different values")
            m[x, y] = v
    if np.isnan(m).any():
        i, j = np.argwhere(np.isnan(m))[0]
        missing = TYPE_LETTER[AgentType(int(i))] + TYPE_LETTER[AgentType(int(j))]
        raise ValueError(f"CliqueConfig.{name}: missing type pair {missing!r}")
    return m


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.flags.writeable = False
    return a


@dataclasses.dataclass(frozen=True)
class CliqueConfig:
    """All knobs of semantics-aware clique formation (see :mod:`simmf.cliques` for the formula).

    Switches (the paper's ablations): ``use_distance_only`` (ScePT, "w/o S") overrides the three
    semantic switches ``use_direction`` ("D"), ``use_barrier`` ("B"), ``use_lanes`` ("O").

    Distance: ``horizon_steps`` propagated steps of the scene ``dt``; ``include_current_step``
    also counts step 0 (ScePT measures from the first propagated step, so the default is False);
    ``distance_radius`` is ``d0`` per type pair; ``alpha_cap`` bounds each term of alpha (guards
    ``d = 0``: a term is ``min(radius / d, alpha_cap)``).

    Direction: ``direction_radius`` is ``D`` per type pair, ``direction_horizon_s`` is ``eta`` in
    seconds (None: the distance horizon, ``horizon_steps * dt``); ``receding_speed_mps`` is the
    rate of separation (m/s) above which a pair counts as moving apart.

    Barrier: ``barrier_kinds`` are the divider kinds that separate agents.

    Lanes: ``lane_radius`` is the lane term's reach ``c`` per type pair; ``lane_weight`` scales
    the lane term; ``lane_assign_max_dist_m`` / ``lane_assign_max_heading_rad`` bound the lane
    assignment; an agent reaches lanes within ``max(speed * horizon, lane_min_reach_m)`` metres
    along successors (and lane changes when ``lane_include_neighbors``); a pedestrian whose
    straight-line future (``horizon``) comes within ``crosswalk_margin_m`` of a crosswalk uses it.

    Partition (:mod:`simmf.cliques.partition`): ``edge_threshold`` (an edge counts when ``alpha >
    edge_threshold``), ``max_clique_size``, ``split_method`` (``"agglomerate"``, the default: a
    bounded size-constrained agglomeration in numpy, about linear in the edges; ``"louvain"``: seeded
    networkx Louvain with a greedy fallback, as before; ``"greedy"``: the greedy grouping only;
    ``"scept"``: ScePT's own recursive Louvain split as it runs with python-louvain 0.16, mostly single
    agents out of crowded components, never merged), ``merge_small_cliques`` (louvain / greedy: re-merge
    fragments joined by edges while they fit),
    ``louvain_resolution`` (networkx Louvain's starting resolution), ``louvain_max_level`` (Louvain
    levels per call, None: all), ``seed`` (Louvain's seed, so results are deterministic).

    Candidates (:func:`simmf.cliques.distance.candidate_pair_chunks`): ``max_neighbours`` (a number of
    agents, per propagated step): at each step ``k0 .. horizon_steps`` every agent takes the
    ``max_neighbours`` agents nearest to it at that step (Euclidean distance between the propagated
    positions) as candidate partners, and a pair is judged when one of the two took the other at some
    step. An agent thus has at most ``2 * max_neighbours * steps`` candidates whatever the density (in the
    benchmark's crowds, 14-25 candidate pairs per agent with the default 8 and 11 steps), so the cost
    grows as ``N`` rather than as the number of pairs within the radii (``N^2`` on a fixed map area).
    ``None``: every pair within reach is judged (the former behaviour; use it where every weak edge must
    be kept). What the cap drops are the weak edges to agents farther than the ``max_neighbours``
    nearest: on the crowded INTERACTION sweep up to 200 agents the partition keeps at least 99 % of the
    all-pairs intra-clique share of alpha; on real scenes with many parked vehicles (nuScenes) up to 3 %
    less, from lane-term edges 15-40 m long to an agent's 10th-40th nearest (``benchmarks/bench_cliques.py``
    reports both).

    ``chunk_agents``: agents per block of the pair computation (bounds peak memory).
    """

    horizon_steps: int = 11
    include_current_step: bool = False
    distance_radius: Mapping[str, float] = dataclasses.field(default_factory=lambda: dict(DEFAULT_DISTANCE_RADIUS))
    alpha_cap: float = 10.0
    edge_threshold: float = 0.0

    use_distance_only: bool = False
    use_direction: bool = True
    direction_radius: Mapping[str, float] = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_DIRECTION_RADIUS)
    )
    direction_horizon_s: float | None = None
    receding_speed_mps: float = 0.1

    use_barrier: bool = True
    barrier_kinds: frozenset[DividerKind] = BARRIER_KINDS_DEFAULT

    use_lanes: bool = True
    lane_radius: Mapping[str, float] = dataclasses.field(default_factory=lambda: dict(DEFAULT_LANE_RADIUS))
    lane_weight: float = 1.0
    lane_assign_max_dist_m: float = 3.0
    lane_assign_max_heading_rad: float = float(np.pi / 3)
    lane_min_reach_m: float = 10.0
    lane_include_neighbors: bool = True
    crosswalk_margin_m: float = 1.0

    max_clique_size: int = 4
    split_method: str = "agglomerate"
    merge_small_cliques: bool = True
    louvain_resolution: float = 1.0
    louvain_max_level: int | None = 1
    seed: int = 0
    max_neighbours: int | None = 8
    chunk_agents: int = 512

    def __post_init__(self) -> None:
        def check(name: str, ok: bool | np.bool_, need: str) -> None:
            if not ok:
                raise ValueError(f"CliqueConfig.{name} must be {need}, got {getattr(self, name)!r}")

        for f in ("horizon_steps", "max_clique_size", "chunk_agents"):
            v = getattr(self, f)
            check(f, isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1, "an integer >= 1")
        check("seed", isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool), "an integer")
        for f in ("alpha_cap", "lane_weight", "louvain_resolution"):
            v = getattr(self, f)
            check(f, isinstance(v, (int, float)) and np.isfinite(v) and v > 0, "a finite number > 0")
        for f in ("edge_threshold", "receding_speed_mps", "lane_assign_max_dist_m", "lane_min_reach_m",
                  "crosswalk_margin_m"):
            v = getattr(self, f)
            check(f, isinstance(v, (int, float)) and np.isfinite(v) and v >= 0, "a finite number >= 0")
        v = self.lane_assign_max_heading_rad
        check("lane_assign_max_heading_rad", isinstance(v, (int, float)) and 0 <= v <= np.pi, "in [0, pi] rad")
        if self.direction_horizon_s is not None:
            v = self.direction_horizon_s
            check("direction_horizon_s", isinstance(v, (int, float)) and np.isfinite(v) and v > 0,
                  "None or a finite number of seconds > 0")
        if self.max_neighbours is not None:
            v = self.max_neighbours
            check("max_neighbours", isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1,
                  "None or an integer >= 1 (agents per step)")
        if self.louvain_max_level is not None:
            check("louvain_max_level", isinstance(self.louvain_max_level, int) and self.louvain_max_level >= 1,
                  "None or an integer >= 1")
        if self.split_method not in ("agglomerate", "louvain", "greedy", "scept"):
            raise ValueError("CliqueConfig.split_method must be 'agglomerate', 'louvain', 'greedy' or 'scept', "
                             f"got {self.split_method!r}")
        kinds = frozenset(DividerKind.parse(k) for k in self.barrier_kinds)
        object.__setattr__(self, "barrier_kinds", kinds)
        # validate the tables once (raises naming the field) and freeze them (hashable config)
        for f in ("distance_radius", "direction_radius", "lane_radius"):
            object.__setattr__(self, f, PairTable(f, getattr(self, f), allow_zero=f == "lane_radius"))

    # ------------------------------------------------------------------ effective switches
    @property
    def direction_on(self) -> bool:
        return self.use_direction and not self.use_distance_only

    @property
    def barrier_on(self) -> bool:
        return self.use_barrier and not self.use_distance_only

    @property
    def lanes_on(self) -> bool:
        return self.use_lanes and not self.use_distance_only

    @functools.cached_property
    def d0(self) -> NDArray[np.float64]:
        """``[3, 3]`` distance radius ``d0`` (m) by AgentType codes. Read-only, computed once per config."""
        return _frozen(pair_matrix("distance_radius", self.distance_radius))

    @functools.cached_property
    def direction_d(self) -> NDArray[np.float64]:
        """``[3, 3]`` direction separation ``D`` (m). Read-only, computed once per config."""
        return _frozen(pair_matrix("direction_radius", self.direction_radius))

    @functools.cached_property
    def lane_c(self) -> NDArray[np.float64]:
        """``[3, 3]`` lane-term reach ``c`` (m). Read-only, computed once per config."""
        return _frozen(pair_matrix("lane_radius", self.lane_radius, allow_zero=True))

    def horizon_s(self, dt: float) -> float:
        """Distance horizon in seconds (``horizon_steps * dt``)."""
        return float(self.horizon_steps * dt)

    def eta_s(self, dt: float) -> float:
        """Direction horizon ``eta`` in seconds."""
        return float(self.direction_horizon_s) if self.direction_horizon_s is not None else self.horizon_s(dt)

    def replace(self, **changes: Any) -> CliqueConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (YAML / JSON): radii as ``{pair: m}``, barrier kinds as sorted names."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, PairTable):
                v = dict(v)
            elif f.name == "barrier_kinds":
                v = sorted(k.name for k in v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CliqueConfig:
        """Inverse of :meth:`to_dict`. An optional ``"preset"`` key starts from that preset; unknown keys
        are an error naming them. Radii tables may be partial: missing pairs keep their defaults."""
        d = dict(data)
        preset = d.pop("preset", None)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"CliqueConfig: unknown field(s) {unknown}; known: {sorted(names)}")
        base = cls.preset(str(preset)) if preset is not None else cls()
        for f in ("distance_radius", "direction_radius", "lane_radius"):
            if f in d:
                d[f] = {**dict(getattr(base, f)), **dict(d[f])}
        if "barrier_kinds" in d:
            d["barrier_kinds"] = frozenset(DividerKind.parse(k) for k in d["barrier_kinds"])
        return dataclasses.replace(base, **d)

    @property
    def name(self) -> str:
        """Preset-style label of the active criteria (``simmf``, ``scept``, ``wo_B`` ...)."""
        if self.use_distance_only or not (self.use_direction or self.use_barrier or self.use_lanes):
            return "scept"
        off = [k for k, on in (("D", self.use_direction), ("B", self.use_barrier), ("O", self.use_lanes)) if not on]
        return "simmf" if not off else "wo_" + "".join(off)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> CliqueConfig:
        """Named presets for the paper's ablations.

        ``"simmf"``: all criteria; ``"scept"``: distance only (w/o S); ``"wo_B"``: no barrier;
        ``"wo_O"``: no overlapping lanes; ``"wo_D"``: no direction. ``overrides`` replace fields.
        """
        switches: dict[str, dict[str, bool]] = {
            "simmf": {},
            "scept": {"use_distance_only": True},
            "wo_B": {"use_barrier": False},
            "wo_O": {"use_lanes": False},
            "wo_D": {"use_direction": False},
        }
        if name not in switches:
            raise ValueError(f"unknown clique preset {name!r}; expected one of {list(PRESETS)}")
        return cls(**{**switches[name], **overrides})
