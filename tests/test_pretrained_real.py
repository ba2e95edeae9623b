"""The bundled real-data models (``Predictor.pretrained``) on held-out real scenes: each records its training
dataset, fits its data's time grid, and its best of 6 joint modes ends closer to the truth than constant
velocity on scenes it never saw in training."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

from conftest import shared_data_dir
from simmf import Predictor
from simmf.compat import compatibility_warnings
from simmf.predictor import PRETRAINED
from simmf.scene import Scene

pytestmark = pytest.mark.realdata


def _interaction_test_scenes() -> Iterator[Scene]:
    from simmf.sources.interaction import InteractionSource

    src = InteractionSource(shared_data_dir("interaction"), dt=0.5, window_s=8.0, stride_s=4.0)
    for key in src.scene_keys("test")[::2]:  # the held-out location DR_DEU_Roundabout_OF
        yield src.load_scene(key)


def _nuscenes_test_scenes() -> Iterator[Scene]:
    from simmf.evaluation.benchmarks import NUSCENES_MINI_BENCH_SPLITS
    from simmf.sources.scenarionet import ScenarioNetSource

    src = ScenarioNetSource(shared_data_dir("nuscenes-mini-scenarionet"), target_dt=0.5,
                            splits=NUSCENES_MINI_BENCH_SPLITS)
    for key in src.scene_keys("test"):  # mini_val, never seen in training
        yield src.load_scene(key)


def _best_of_n_vs_cv(p: Predictor, scenes: Iterator[Scene], every: int) -> tuple[list[float], list[float]]:
    h, hist = p.horizon_steps, p.history_steps
    ours: list[float] = []
    cv: list[float] = []
    for sc in scenes:
        assert compatibility_warnings(p.model.config, p.train_config, sc, p.dataset) == []
        for t in range(hist - 1, sc.num_timesteps - h, every):
            out = p.predict(sc, t)
            if not len(out.agent_ids):
                continue
            np.testing.assert_allclose(out.probabilities.sum(1), 1.0, atol=1e-5)
            idx = out.agent_index
            ok = sc.valid[idx, t + 1:t + 1 + h].all(1) & sc.valid[idx, t - 1]
            end = sc.positions[idx[ok], t + h]
            ours.extend(np.linalg.norm(out.trajectories[ok][:, :, -1] - end[:, None], axis=-1).min(1))
            vel = (sc.positions[idx[ok], t] - sc.positions[idx[ok], t - 1]) / sc.dt
            cv.extend(np.linalg.norm(sc.positions[idx[ok], t] + vel * h * sc.dt - end, axis=-1))
    return ours, cv


@pytest.mark.parametrize(("name", "dataset", "scenes", "every"), [
    ("interaction", "interaction", _interaction_test_scenes, 2),
    ("nuscenes_mini", "scenarionet", _nuscenes_test_scenes, 1),
])
def test_bundled_real_data_model_beats_constant_velocity_on_held_out_scenes(
        name: str, dataset: str, scenes: Callable[[], Iterator[Scene]], every: int) -> None:
    assert name in PRETRAINED
    p = Predictor.pretrained(name, num_modes=6)
    assert p.dataset == dataset and p.model.config.time.dt == pytest.approx(0.5)
    ours, cv = _best_of_n_vs_cv(p, scenes(), every)
    assert len(ours) > 50
    assert np.mean(ours) < 0.85 * np.mean(cv), (np.mean(ours), np.mean(cv))
