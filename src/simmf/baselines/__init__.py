"""Physics baselines: constant velocity and constant turn rate and velocity (CTRV).

Both read only past states (``history_states [A, H, 5]`` with ``valid [A, H]``; the last index is the
current time) and return a :class:`KinematicForecast` (``positions [A, K, T, 2]``, ``headings [A, K, T]``,
``probs [A, K]``) that the metrics in :mod:`simmf.metrics` accept directly.
"""

from simmf.baselines.constant_velocity import constant_velocity_predict, last_two_velocity
from simmf.baselines.ctrv import ctrv_predict, estimate_yaw_rate
from simmf.baselines.kinematic import KinematicForecast

__all__ = [
    "KinematicForecast",
    "constant_velocity_predict",
    "ctrv_predict",
    "estimate_yaw_rate",
    "last_two_velocity",
]
