"""Forecasting metrics: numpy functions (per agent / per group), the one implementation used by evaluation,
validation and the benchmarks (:mod:`simmf.metrics.suite` lists the evaluator's metrics over one
:class:`~simmf.metrics.suite.EvalArrays`).

Exact definitions, thresholds and references: ``docs/METRICS.md``. Shapes: ``pred [A, K, T, 2]``,
``prob [A, K] | None``, ``gt [A, T, 2]``, ``valid [A, T]``, ``agent_types [A]``, ``group_ids [A]``.
"""

from simmf.metrics.brier import brier_min_fde
from simmf.metrics.collision import (
        CollisionFlags,
        collision_flags,
        collision_rate,
        collision_rate_per_agent,
        ground_truth_overlap_pairs,
        path_headings,
)
from simmf.metrics.common import GroupValues, by_agent_type, count_by_agent_type, mean_finite, select_modes
from simmf.metrics.displacement import (
        ade_fde_per_mode,
        fde_at_horizons,
        fde_at_steps,
        horizon_steps,
        min_ade,
        min_fde,
        scept_ade,
)
from simmf.metrics.joint import joint_min_ade, joint_min_fde, joint_miss_rate, world_errors
from simmf.metrics.mac import (
        WAYMO_SPEED_SCALING,
        WAYMO_THRESHOLDS,
        base_thresholds,
        mac_misses,
        mac_per_group,
        mac_thresholds,
        mean_average_count,
        speed_scale,
)
from simmf.metrics.miss_rate import miss_rate
from simmf.metrics.offroad import offroad_flags, offroad_rate, offroad_rate_per_agent, sample_paths

__all__ = [
        "WAYMO_SPEED_SCALING",
        "WAYMO_THRESHOLDS",
        "CollisionFlags",
        "GroupValues",
        "ade_fde_per_mode",
        "base_thresholds",
        "brier_min_fde",
        "by_agent_type",
        "collision_flags",
        "collision_rate",
        "collision_rate_per_agent",
        "count_by_agent_type",
        "fde_at_horizons",
        "fde_at_steps",
        "ground_truth_overlap_pairs",
        "horizon_steps",
        "joint_min_ade",
        "joint_min_fde",
        "joint_miss_rate",
        "mac_misses",
        "mac_per_group",
        "mac_thresholds",
        "mean_average_count",
        "mean_finite",
        "min_ade",
        "min_fde",
        "miss_rate",
        "offroad_flags",
        "offroad_rate",
        "offroad_rate_per_agent",
        "path_headings",
        "sample_paths",
        "scept_ade",
        "select_modes",
        "speed_scale",
        "world_errors",
]
