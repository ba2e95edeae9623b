"""Semantics-aware clique formation (SIMMF §III-A).

Agents of one snapshot become a weighted graph whose edge weight ``alpha_ij`` combines four
criteria, each switchable for the paper's ablations (:class:`CliqueConfig` presets ``"simmf"``,
``"scept"`` = w/o S, ``"wo_B"``, ``"wo_O"``, ``"wo_D"``):

* distance (:mod:`~simmf.cliques.distance`, ScePT): closest future distance under constant-control
  propagation, ``d0 / d`` below ``d0``;
* direction (:mod:`~simmf.cliques.direction`): ``min_{t<=eta} ||(p_o - p_i) + t (v_o - v_i)|| < D``;
* barrier (:mod:`~simmf.cliques.barrier`): a separator between the two agents removes the distance
  edge;
* overlapping lanes (:mod:`~simmf.cliques.lanes`): reachable lane sets that meet or conflict (and
  pedestrians' crosswalks crossed by reachable lanes) gate and extend the graph.

The combination (:mod:`~simmf.cliques.combine`)::

    alpha = Bar * Dir * Ov * a_dist + Apart * a_lane,   edge <=> alpha > edge_threshold

Cliques are the connected components, split by seeded Louvain (then a greedy fallback) to at most
``max_clique_size`` (:mod:`~simmf.cliques.partition`). :class:`CliqueResult` keeps the edges and,
for every pruned pair, the reasons. Without a map the barrier and lane criteria are skipped.
"""

from simmf.cliques.combine import (
    REASON_BARRIER,
    REASON_BELOW_THRESHOLD,
    REASON_DIRECTION,
    REASON_NAMES,
    REASON_NO_LANE_OVERLAP,
    reason_names,
)
from simmf.cliques.config import PRESETS, CliqueConfig
from simmf.cliques.former import (
    CliqueFormer,
    CliqueResult,
    form_cliques,
    form_cliques_from_states,
    form_cliques_over_time,
)

__all__ = [
    "PRESETS",
    "REASON_BARRIER",
    "REASON_BELOW_THRESHOLD",
    "REASON_DIRECTION",
    "REASON_NAMES",
    "REASON_NO_LANE_OVERLAP",
    "CliqueConfig",
    "CliqueFormer",
    "CliqueResult",
    "form_cliques",
    "form_cliques_from_states",
    "form_cliques_over_time",
    "reason_names",
]
