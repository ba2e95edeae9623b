"""Leaderboard files from a trained model: the Argoverse 2 motion-forecasting challenge parquet and the
nuScenes prediction-challenge JSON.

Both run the one inference path, :class:`simmf.predictor.Predictor` (checkpoint -> cliques -> joint
modes), on a preprocessed dataset directory, then put each required agent's modes on the challenge's
time grid with :func:`future_on_grid`:

=========== ================================= ========================= ================================
format      required agents and time           grid                      file
=========== ================================= ========================= ================================
``av2``     the focal track of each scenario   60 steps x 0.1 s (6 s)    parquet, columns of av2's
            (``av2_tracks="focal"``) or all                              ``SUBMISSION_COL_NAMES``; loads
            its SCORED/FOCAL tracks                                      with ``ChallengeSubmission.
            (``"scored"``, multi-agent), at                              from_parquet``
            its last observed step 49
            (``metadata["current_index"]``)
``nuscenes`` every ``<instance>_<sample>`` of      12 steps x 0.5 s (6 s)    JSON list of the devkit's
            ``metadata["prediction_challenge"]``                          ``Prediction.serialize()`` dicts
            (all non-ego agents at every
            keyframe when the scene has none)
=========== ================================= ========================= ================================

Probabilities: the required agent's joint-mode probabilities from its clique (modes with zero
probability, e.g. fewer distinct latent sequences than asked for, are left out), renormalised to sum to 1.
AV2 multi-agent: one probability per scenario-level joint world. The scored tracks' cliques are predicted
independently, so the worlds are the most likely combinations of one joint mode per clique
(:func:`joint_worlds`, probability = product, renormalised over the kept worlds); tied world
probabilities are separated by 1e-9 (:func:`strictly_decreasing`) so that ``from_parquet``, which sorts
rows by probability, pairs the rows of one world across tracks.

Horizon. The predicted points (model ``dt``) are interpolated linearly onto the challenge grid, with the
agent's observed position as the point at time 0. When the model's horizon is shorter than the challenge's
(the bundled presets predict 4 s), the last predicted segment is continued at constant velocity; the
number of extrapolated seconds is reported in the summary (``extrapolated_s``), since it weighs on every
score.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simmf.scene.cache import atomic_write_bytes
from simmf.scene.scene import Scene
from simmf.sources.argoverse2 import AV2_SCORED_CATEGORY

F64 = NDArray[np.float64]

AV2_STEPS, AV2_DT = 60, 0.1
NUSCENES_STEPS, NUSCENES_DT = 12, 0.5
FORMATS = ("av2", "nuscenes")
#: Track sets of ``--av2-tracks``: the single-agent (focal) and the multi-agent (scored) challenge.
AV2_TRACKS = ("focal", "scored")
#: av2's ``SUBMISSION_COL_NAMES`` (``av2.datasets.motion_forecasting.eval.submission``).
AV2_COLUMNS = ("scenario_id", "track_id", "probability", "predicted_trajectory_x", "predicted_trajectory_y")


def future_on_grid(traj: F64, model_dt: float, xy_now: F64, out_dt: float, out_steps: int) -> tuple[F64, float]:
    """Modes ``traj [K, H, 2]`` at times ``model_dt * (1..H)`` (s after now) on the grid ``out_dt * (1..out_steps)``.

    Linear interpolation through ``xy_now [2]`` (time 0) and the predicted points; beyond ``H * model_dt`` the
    last segment continues at constant velocity. Returns ``([K, out_steps, 2], seconds extrapolated)``.
    """
    tr = np.asarray(traj, dtype=np.float64)
    k, h = tr.shape[:2]
    if h < 1:
        raise ValueError("future_on_grid needs at least one predicted step")
    pts = np.concatenate([np.broadcast_to(np.asarray(xy_now, dtype=np.float64), (k, 1, 2)), tr], axis=1)  # [K,H+1,2]
    src_t = model_dt * np.arange(h + 1, dtype=np.float64)
    out_t = out_dt * np.arange(1, out_steps + 1, dtype=np.float64)
    j = np.clip(np.searchsorted(src_t, out_t, side="right") - 1, 0, h - 1)  # segment [j, j+1]
    w = (out_t - src_t[j]) / model_dt  # > 1 beyond the horizon: constant-velocity continuation
    out = pts[:, j] + w[None, :, None] * (pts[:, j + 1] - pts[:, j])
    return out, max(0.0, float(out_t[-1] - src_t[-1]))


def _modes(traj: F64, prob: F64) -> tuple[F64, F64]:
    """Modes with positive probability, most likely first, probabilities renormalised to sum to 1."""
    order = np.argsort(-prob, kind="stable")
    order = order[prob[order] > 0]
    if not order.size:
        raise ValueError("the model returned no mode with a positive probability")
    p = prob[order]
    return traj[order], p / p.sum()


def _predict_agents(predictor: Any, scene: Scene, t: int, agent_ids: list[str]) -> dict[str, tuple[F64, F64]]:
    """``{agent id: (trajectories [K, H, 2], probabilities [K])}`` for the asked agents valid at ``t``."""
    res = predictor.predict(scene, t)
    out: dict[str, tuple[F64, F64]] = {}
    for a in agent_ids:
        if a in res.agent_ids:
            tr, pr = res.for_agent(a)
            out[a] = _modes(np.asarray(tr, dtype=np.float64), np.asarray(pr, dtype=np.float64))
    return out


# ------------------------------------------------------------------------------------------- AV2
def joint_worlds(probabilities: list[F64], k: int) -> tuple[NDArray[np.int64], F64]:
    """The ``k`` most likely joint worlds of independent cliques, most likely first.

    ``probabilities[c] [M_c]``: clique ``c``'s mode probabilities. A world picks one mode per clique and has
    the product of their probabilities. Returns ``(modes [W, C], probability [W])`` with ``W = min(k, prod
    M_c)`` and the probabilities renormalised to sum to 1. Exact: a beam of the ``k`` best partial worlds
    over the cliques in turn keeps every prefix of a top-``k`` world. Ties keep the lower mode indices first.
    """
    modes = np.zeros((1, 0), dtype=np.int64)
    score = np.ones(1, dtype=np.float64)
    for p in probabilities:
        p = np.asarray(p, dtype=np.float64)
        cand = (score[:, None] * p[None, :]).ravel()  # [W * M], world-major
        order = np.argsort(-cand, kind="stable")[:k]
        w, m = np.divmod(order, p.size)
        modes = np.concatenate([modes[w], m[:, None]], axis=1)
        score = cand[order]
    if not score.size or score.sum() <= 0:
        raise ValueError("the model returned no joint world with a positive probability")
    return modes, score / score.sum()


def strictly_decreasing(prob: F64, eps: float = 1e-9) -> F64:
    """``prob [W]`` (sorted, decreasing) with ties broken by at most ``W * eps``, renormalised to sum to 1.

    av2's ``ChallengeSubmission.from_parquet`` sorts all rows of a scenario by probability and so recovers
    which rows of different tracks form one joint world only when the world probabilities differ.
    """
    p = np.asarray(prob, dtype=np.float64)
    if p.size > 1 and (np.diff(p) >= 0).any():
        p = p + eps * np.arange(p.size, 0, -1)
        p = p / p.sum()
    return p


def av2_required_tracks(scene: Scene, tracks: str) -> list[str]:
    """Track ids to submit: the focal track (``"focal"``, the single-agent challenge) or every track of
    category SCORED_TRACK or FOCAL_TRACK (``"scored"``, the multi-agent challenge; focal first)."""
    if tracks not in AV2_TRACKS:
        raise ValueError(f"unknown av2 track set {tracks!r}; expected one of {', '.join(AV2_TRACKS)}")
    focal = scene.metadata.get("focal_track_id")
    if focal is None or scene.metadata.get("current_index") is None:
        raise ValueError(f"scene {scene.scene_id!r}: the av2 format needs Argoverse 2 scenes (metadata "
                         f"'focal_track_id' and 'current_index'; preprocess with --dataset argoverse2)")
    if tracks == "focal":
        return [str(focal)]
    scored = scene.metadata.get("scored_track_ids")
    if scored is None:  # caches written before scored_track_ids: the kept agents' categories
        cats = scene.metadata.get("object_category")
        if cats is None or len(cats) != scene.num_agents:
            raise ValueError(f"scene {scene.scene_id!r}: no track categories in the metadata; preprocess again "
                             f"with --dataset argoverse2")
        scored = [str(a) for a, c in zip(scene.agent_ids, cats, strict=True) if int(c) >= AV2_SCORED_CATEGORY]
    return [str(focal), *sorted(str(a) for a in scored if str(a) != str(focal))]


def av2_scene_rows(predictor: Any, scene: Scene, tracks: str, report: dict[str, Any], max_worlds: int = 6
                   ) -> list[tuple[Any, ...]]:
    """One scene's rows: ``W`` joint worlds x the required tracks observed at ``metadata["current_index"]``.

    The tracks' cliques are independent, so a world is one joint mode per clique (:func:`joint_worlds`, at most
    ``max_worlds``) and every track has the world's probability in its row of that world. With one track
    this is the track's clique modes, most likely first. Required tracks the adapter dropped or that are not
    observed at the current step are counted in ``report["missing"]``.
    """
    want = av2_required_tracks(scene, tracks)
    t = int(scene.metadata["current_index"])
    res = predictor.predict(scene, t)
    row = {a: i for i, a in enumerate(res.agent_ids)}
    if want[0] not in row:
        raise ValueError(f"scene {scene.scene_id!r}: focal track {want[0]!r} is not observed at the current step {t}")
    have = [a for a in want if a in row]
    if len(have) < len(want):
        report["missing"] = report.get("missing", 0) + len(want) - len(have)
    cliques = sorted({int(res.clique_ids[row[a]]) for a in have})
    of_clique = {c: next(a for a in have if int(res.clique_ids[row[a]]) == c) for c in cliques}
    modes, prob = joint_worlds([np.asarray(res.probabilities[row[of_clique[c]]], dtype=np.float64) for c in cliques],
                               max_worlds)
    keep = prob > 0  # leave out zero-probability worlds (e.g. fewer distinct latent sequences than asked for)
    modes, prob = modes[keep], prob[keep] / prob[keep].sum()
    if len(have) > 1:
        prob = strictly_decreasing(prob)
    col = {c: j for j, c in enumerate(cliques)}
    rows: list[tuple[Any, ...]] = []
    for a in have:
        i = row[a]
        tr = np.asarray(res.trajectories[i], dtype=np.float64)[modes[:, col[int(res.clique_ids[i])]]]
        fut, ext = future_on_grid(tr, scene.dt, scene.positions[scene.index_of(a), t], AV2_DT, AV2_STEPS)
        report["extrapolated_s"] = max(report.get("extrapolated_s", 0.0), ext)
        rows += [(scene.scene_id, a, float(prob[w]), fut[w, :, 0].tolist(), fut[w, :, 1].tolist())
                 for w in range(len(prob))]
    report["agents"] = report.get("agents", 0) + len(have)
    return rows


def av2_rows(predictor: Any, scenes: Iterable[Scene], report: dict[str, Any], tracks: str = "focal",
             max_worlds: int = 6) -> list[tuple[Any, ...]]:
    """Parquet rows ``(scenario_id, track_id, probability, x [60], y [60])`` of every scene: its focal track
    (``tracks="focal"``) or all its scored tracks (``"scored"``), see :func:`av2_scene_rows`."""
    rows: list[tuple[Any, ...]] = []
    for sc in scenes:
        rows += av2_scene_rows(predictor, sc, tracks, report, max_worlds)
    return rows


def write_av2_parquet(rows: list[tuple[Any, ...]], out: str | os.PathLike[str]) -> Path:
    """Write the rows of :func:`av2_rows` as the challenge parquet (atomically)."""
    import pandas as pd

    df = pd.DataFrame(rows, columns=list(AV2_COLUMNS))
    p = Path(out)
    atomic_write_bytes(p, lambda f: df.to_parquet(f, index=False))
    return p


# ------------------------------------------------------------------------------------------- nuScenes
def _nuscenes_targets(sc: Scene) -> list[tuple[int, str, str]]:
    """``(timestep, instance token, sample token)`` to predict in a nuScenes scene."""
    samples = sc.metadata.get("sample_tokens")
    if not samples:
        raise ValueError(f"scene {sc.scene_id!r}: the nuscenes format needs the sample tokens of the nuScenes adapter "
                         f"(metadata 'sample_tokens'; preprocess with --dataset nuscenes)")
    step = NUSCENES_DT / sc.dt
    index = {s: round(i * step) for i, s in enumerate(samples)}
    pairs = sc.metadata.get("prediction_challenge")
    out: list[tuple[int, str, str]] = []
    if pairs:
        for token in pairs:
            inst, sep, sample = str(token).partition("_")
            if not sep or sample not in index:
                raise ValueError(f"scene {sc.scene_id!r}: prediction token {token!r} is not '<instance>_<sample>' "
                                 f"with a sample of this scene")
            out.append((index[sample], inst, sample))
    else:
        for sample, t in index.items():
            if t < sc.num_timesteps:
                out += [(t, str(a), sample) for a in sc.agent_ids[sc.valid[:, t] & ~sc.is_ego]]
    return sorted(out)


def nuscenes_entries(predictor: Any, scenes: Iterable[Scene], report: dict[str, Any]) -> list[dict[str, Any]]:
    """``Prediction.serialize()``-shaped dicts (instance, sample, prediction [K, 12, 2], probabilities [K])."""
    entries: list[dict[str, Any]] = []
    for sc in scenes:
        by_t: dict[int, list[tuple[str, str]]] = {}
        for t, inst, sample in _nuscenes_targets(sc):
            by_t.setdefault(t, []).append((inst, sample))
        for t, items in sorted(by_t.items()):
            got = _predict_agents(predictor, sc, t, [i for i, _ in items])
            for inst, sample in items:
                if inst not in got:
                    report["missing"] = report.get("missing", 0) + 1
                    continue
                tr, pr = got[inst]
                fut, ext = future_on_grid(tr, sc.dt, sc.positions[sc.index_of(inst), t], NUSCENES_DT, NUSCENES_STEPS)
                report["extrapolated_s"] = max(report.get("extrapolated_s", 0.0), ext)
                report["agents"] = report.get("agents", 0) + 1
                entries.append({"instance": inst, "sample": sample, "prediction": fut.tolist(),
                                "probabilities": pr.tolist()})
    return entries


# ------------------------------------------------------------------------------------------- entry point
def write_submission(fmt: str, checkpoint: str | os.PathLike[str] | None, data: str | os.PathLike[str], split: str,
                     out: str | os.PathLike[str], modes: int = 6, max_scenes: int | None = None,
                     predictor: Any = None, progress: Callable[[str], None] | None = None,
                     av2_tracks: str = "focal") -> dict[str, Any]:
    """Predict every scene of ``split`` in the dataset directory ``data`` and write the ``fmt`` file ``out``.

    ``checkpoint`` (or a ready ``predictor``) is loaded with :meth:`Predictor.from_checkpoint`; ``modes`` is
    the number of joint modes asked for (AV2 scores 6, nuScenes at most 25). ``av2_tracks``: ``"focal"``
    (single-agent challenge) or ``"scored"`` (multi-agent challenge: every SCORED_TRACK and FOCAL_TRACK,
    ``modes`` joint worlds per scenario). Returns a summary dict.
    """
    from simmf.sources.dataset_dir import DatasetDir

    if fmt not in FORMATS:
        raise ValueError(f"unknown submission format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if av2_tracks not in AV2_TRACKS:
        raise ValueError(f"unknown av2 track set {av2_tracks!r}; expected one of {', '.join(AV2_TRACKS)}")
    if fmt == "av2" and modes > 6:
        raise ValueError(f"the AV2 challenge scores at most 6 modes, got --modes {modes}")
    if fmt == "nuscenes" and modes > 25:
        raise ValueError(f"the nuScenes prediction challenge accepts at most 25 modes, got --modes {modes}")
    if predictor is None:
        if checkpoint is None:
            raise ValueError("give a checkpoint")
        from simmf.predictor import Predictor

        predictor = Predictor.from_checkpoint(checkpoint, modes)
    ds = DatasetDir(data)
    if split not in ds.splits:
        raise KeyError(f"{data}: no split {split!r}; available {ds.splits}")
    ids = ds.scene_ids(split)[:max_scenes] if max_scenes is not None else ds.scene_ids(split)

    def scenes() -> Iterable[Scene]:
        for i, sid in enumerate(ids):
            if progress is not None:
                progress(f"[{i + 1}/{len(ids)}] {sid}")
            yield ds.load(split, sid)

    report: dict[str, Any] = {"format": fmt, "split": split, "scenes": len(ids), "agents": 0, "extrapolated_s": 0.0,
                              "model_dt": float(predictor.model.config.time.dt),
                              "model_horizon_s": float(predictor.model.config.time.dt * predictor.horizon_steps)}
    if fmt == "av2":
        report["av2_tracks"] = av2_tracks
        path = write_av2_parquet(av2_rows(predictor, scenes(), report, av2_tracks, modes), out)
    else:
        entries = nuscenes_entries(predictor, scenes(), report)
        text = json.dumps(entries, allow_nan=False).encode()
        path = Path(out)
        atomic_write_bytes(path, lambda f: f.write(text))
    report["out"] = str(path)
    return report


__all__ = ["AV2_COLUMNS", "AV2_TRACKS", "FORMATS", "av2_required_tracks", "av2_rows", "av2_scene_rows",
           "future_on_grid", "joint_worlds", "nuscenes_entries", "strictly_decreasing", "write_av2_parquet",
           "write_submission"]
