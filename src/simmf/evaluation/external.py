"""Predictions made by other code (e.g. the original ScePT), scored by simmf's own evaluator.

:class:`ExternalForecaster` replays a predictions file behind the :class:`~simmf.evaluation.forecasters.Forecaster`
interface, so :func:`~simmf.evaluation.evaluator.evaluate` scores it on exactly the agents, windows and metric
implementations it scores simmf's models on. The file is an ``.npz`` with one row per predicted agent:

==========  ================  ==============================================================================
key         shape / dtype     meaning
==========  ================  ==============================================================================
scene_id    [R] str           the scene's id as simmf names it (ETH/UCY: the file stem, e.g. ``crowds_zara01``)
time_s      [R] float         the last observed timestep, in the scene's ``timestamps`` (seconds)
agent_id    [R] str           the agent's id in the scene (ETH/UCY: the ``ped_id`` as an integer, ``"12"``)
group       [R] int           joint-mode group (clique): rows of one (scene_id, time_s, group) share their modes
traj        [R, K, T, 2]      predicted world positions (metres) of the ``T >= horizon`` future steps; a mode
                              that is NaN for a row means that row has fewer than ``K`` modes
prob        [R, K] float      mode scores (joint within a group); best of ``N`` takes the ``N`` highest
==========  ================  ==============================================================================

Missing modes (NaN) are replaced by a copy of the row's highest-scored mode with score 0, which changes no
best-of-N value. Scores are normalised to sum to 1 per row. Headings are those of each step's displacement.

Best of N ranks the modes by ``prob``. Code whose own N-mode output is the first N modes of its K-mode output
(a prefix-consistent selection, as ScePT's greedy one, whose list is not sorted by probability) is scored as it
scores itself with ``first=N``: the forecaster then returns the first ``N`` modes in the file's order, which
is what ``--decode-per-n`` asks of the benchmark's externals (one forecaster per N, merged by
:func:`~simmf.evaluation.evaluator.merge_per_n`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from simmf.evaluation.forecasters import SamplePrediction
from simmf.scene.scene import Scene

#: the keys an external predictions file must hold (module docstring)
EXTERNAL_KEYS: tuple[str, ...] = ("scene_id", "time_s", "agent_id", "group", "traj", "prob")
_TIME_TOL_S = 1e-3


class ExternalPredictionsError(ValueError):
    """An external predictions file is malformed; the message names the file and the field."""


def _time_key(t_s: float) -> int:
    return round(float(t_s) / _TIME_TOL_S)


def fill_missing_modes(traj: NDArray[np.float64], prob: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                                       NDArray[np.float64]]:
    """``(traj [R, K, T, 2], prob [R, K])`` with every mode that has a NaN position replaced by the row's
    best finite mode at score 0, and scores normalised per row. A row with no finite mode is an error."""
    traj = np.array(traj, np.float64)
    prob = np.where(np.isfinite(prob), np.asarray(prob, np.float64), 0.0)
    ok = np.isfinite(traj).all(axis=(2, 3))  # [R, K]
    if not ok.any(axis=1).all():
        r = int(np.flatnonzero(~ok.any(axis=1))[0])
        raise ExternalPredictionsError(f"row {r}: no mode has finite positions")
    prob = np.where(ok, np.maximum(prob, 0.0), 0.0)
    best = np.argmax(np.where(ok, prob, -1.0), axis=1)  # [R]
    rows = np.arange(traj.shape[0])
    traj = np.where(ok[:, :, None, None], traj, traj[rows, best][:, None])
    total = prob.sum(axis=1, keepdims=True)
    n_ok = ok.sum(axis=1, keepdims=True)
    prob = np.where(total > 0, prob / np.where(total > 0, total, 1.0), ok / n_ok)
    return traj, prob


def step_headings(xy0: NDArray[np.float64], traj: NDArray[np.float64],
                  heading0: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[A, K, T]`` headings (rad) of each step's displacement from ``xy0 [A, 2]``; a step that does not move
    (under 1 mm) keeps the previous heading, starting from ``heading0 [A]``."""
    prev = np.concatenate([np.broadcast_to(xy0[:, None, None], (*traj.shape[:2], 1, 2)), traj[:, :, :-1]], axis=2)
    d = traj - prev
    moving = np.linalg.norm(d, axis=-1) > 1e-3
    ang = np.arctan2(d[..., 1], d[..., 0])
    out = np.empty(traj.shape[:3])
    last = np.broadcast_to(heading0[:, None], traj.shape[:2]).astype(np.float64)
    for k in range(traj.shape[2]):
        last = np.where(moving[:, :, k], ang[:, :, k], last)
        out[:, :, k] = last
    return out


class ExternalForecaster:
    """Replays an external predictions file (module docstring) as a forecaster named ``name``.

    ``horizon_steps`` is the number of future steps the evaluator scores (the file's ``T`` may be longer);
    ``first`` keeps only the first ``first`` modes of every row, in the file's order (module docstring).
    :meth:`predict` raises when the file has no row for the scene and timestep asked for, or names an agent
    the scene does not have."""

    def __init__(self, path: str | Path, name: str, horizon_steps: int, first: int | None = None) -> None:
        if first is not None and first < 1:
            raise ValueError(f"first must be >= 1, got {first}")
        self.path = Path(path)
        self.name = name
        try:
            data = np.load(self.path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise ExternalPredictionsError(f"{self.path}: cannot read an .npz predictions file ({e})") from None
        with data:
            missing = [k for k in EXTERNAL_KEYS if k not in data.files]
            if missing:
                raise ExternalPredictionsError(f"{self.path}: missing field(s) {missing}; expected "
                                               f"{list(EXTERNAL_KEYS)}")
            arr = {k: data[k] for k in EXTERNAL_KEYS}
        r = arr["scene_id"].shape[0] if arr["scene_id"].ndim == 1 else -1
        traj, prob = arr["traj"], arr["prob"]
        shapes = {"scene_id": (r,), "time_s": (r,), "agent_id": (r,), "group": (r,)}
        for k, shape in shapes.items():
            if arr[k].shape != shape:
                raise ExternalPredictionsError(f"{self.path}: field '{k}' must have shape [R] like scene_id "
                                               f"({r} rows), got {list(arr[k].shape)}")
        if traj.ndim != 4 or traj.shape[0] != r or traj.shape[3] != 2:
            raise ExternalPredictionsError(f"{self.path}: field 'traj' must have shape [R={r}, K, T, 2], "
                                           f"got {list(traj.shape)}")
        if traj.shape[2] < horizon_steps:
            raise ExternalPredictionsError(f"{self.path}: field 'traj' has {traj.shape[2]} future steps; the "
                                           f"evaluation needs {horizon_steps}")
        if prob.shape != traj.shape[:2]:
            raise ExternalPredictionsError(f"{self.path}: field 'prob' must have shape [R, K] = "
                                           f"{list(traj.shape[:2])}, got {list(prob.shape)}")
        if not np.issubdtype(arr["time_s"].dtype, np.number) or not np.isfinite(arr["time_s"]).all():
            raise ExternalPredictionsError(f"{self.path}: field 'time_s' must hold finite seconds")
        if not np.issubdtype(arr["group"].dtype, np.integer):
            raise ExternalPredictionsError(f"{self.path}: field 'group' must be integers, got {arr['group'].dtype}")
        try:
            self.traj, self.prob = fill_missing_modes(traj[:, :, :horizon_steps], prob)
        except ExternalPredictionsError as e:
            raise ExternalPredictionsError(f"{self.path}: field 'traj' {e}") from None
        if first is not None:
            self.traj, self.prob = self.traj[:, :first], self.prob[:, :first]
            total = self.prob.sum(axis=1, keepdims=True)
            self.prob = np.where(total > 0, self.prob / np.where(total > 0, total, 1.0), 1.0 / self.prob.shape[1])
        self.agent_id = arr["agent_id"].astype(str)
        self.group = arr["group"].astype(np.int64)
        self._rows: dict[tuple[str, int], list[int]] = {}
        for i, (s, t) in enumerate(zip(arr["scene_id"].astype(str), arr["time_s"], strict=True)):
            self._rows.setdefault((s, _time_key(t)), []).append(i)
        seen: set[tuple[str, int, str]] = set()
        for (s, tk), rows in self._rows.items():
            for i in rows:
                key = (s, tk, self.agent_id[i])
                if key in seen:
                    raise ExternalPredictionsError(f"{self.path}: agent {self.agent_id[i]!r} predicted twice in "
                                                   f"scene {s!r} at {tk * _TIME_TOL_S:.3f} s")
                seen.add(key)

    @property
    def num_rows(self) -> int:
        return int(self.traj.shape[0])

    def predict(self, scene: Scene, t: int) -> SamplePrediction:
        t_s = float(scene.timestamps[t])
        rows = self._rows.get((scene.scene_id, _time_key(t_s)))
        if rows is None:
            raise ExternalPredictionsError(f"{self.path}: no predictions for scene {scene.scene_id!r} at "
                                           f"{t_s:.3f} s (timestep {t})")
        index = {a: i for i, a in enumerate(scene.agent_ids.tolist())}
        unknown = [self.agent_id[i] for i in rows if self.agent_id[i] not in index]
        if unknown:
            raise ExternalPredictionsError(f"{self.path}: field 'agent_id' names agents {unknown[:5]} that scene "
                                           f"{scene.scene_id!r} does not have")
        r = np.asarray(rows, np.int64)
        idx = np.array([index[self.agent_id[i]] for i in rows], np.int64)
        traj = self.traj[r]
        heads = step_headings(scene.positions[idx, t].astype(np.float64), traj,
                              scene.headings[idx, t].astype(np.float64))
        _, group = np.unique(self.group[r], return_inverse=True)
        return SamplePrediction(idx, traj, heads, self.prob[r], group.astype(np.int64))


def parse_external(spec: str) -> tuple[str, Path]:
    """``"NAME=FILE"`` -> ``(NAME, FILE)`` (the CLI's ``--external`` option)."""
    name, sep, path = spec.partition("=")
    if not sep or not name.strip() or not path.strip():
        raise ValueError(f"--external: expected NAME=FILE (e.g. scept_original=preds.npz), got {spec!r}")
    return name.strip(), Path(path.strip())
