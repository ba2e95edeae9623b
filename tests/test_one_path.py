"""One path for each thing: validation reports the evaluator's own minADE_5; the Predictor and the evaluator's
model forecaster share one inference function; the checkpoint loader is typed; one frame transform per backend."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch

from simmf.evaluation.evaluator import evaluate
from simmf.evaluation.forecasters import ModelForecaster
from simmf.metrics.suite import EvalArrays, best_of_n, score
from simmf.model import frames as tframes
from simmf.model.inference import renormalise
from simmf.predictor import Predictor
from simmf.scene import AgentType
from simmf.scene import frames as nframes
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.synthetic import SyntheticConfig, generate_dataset
from simmf.training.checkpoint import load_checkpoint
from simmf.training.config import TrainConfig
from simmf.training.data import CliqueSampleDataset, make_loader
from simmf.training.module import SIMMFModule

BUNDLED = str(files("simmf") / "resources" / "synthetic_simmf.ckpt")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("syn1path") / "data"
    generate_dataset(root, 4, seed=5, config=SyntheticConfig(duration_s=12.0), progress=False)
    return root


def test_checkpoint_loader_is_typed() -> None:
    model, tc = load_checkpoint(BUNDLED)
    assert isinstance(tc, TrainConfig) and not model.training
    assert Predictor.from_checkpoint(BUNDLED).train_config == tc


def test_validation_reports_the_evaluators_min_ade_5(dataset: Path) -> None:
    model, tc = load_checkpoint(BUNDLED)
    ds = DatasetDir(dataset)
    split = "test" if "test" in ds.splits else ds.splits[0]
    stride, h, horizon = 3, model.config.time.history_frames, model.config.time.horizon_steps
    ev = evaluate([ModelForecaster(model, tc.clique_config(), 10)], ds, split, h, horizon, stride, progress=False)
    want = ev["results"]["simmf"]["min_ade_5"]

    module = SIMMFModule(tc, model.config)
    module.model.load_state_dict(model.state_dict())
    val = CliqueSampleDataset(str(dataset), split, model.config, tc.clique_config(), stride)
    trainer = L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False,
                        enable_checkpointing=False)
    # one sample per batch, as the evaluator predicts: with a near-flat prior, batching several samples changes
    # float32 rounding enough to flip near-tied joint modes (0.61036 against 0.61051 m with 3 per batch); the
    # epoch value still aggregates many batches, weighted by their scored agents
    got = trainer.validate(module, make_loader(val, 1, False, 0), verbose=False)[0]["val/min_ade_5"]
    assert np.isfinite(want) and got == pytest.approx(want, rel=1e-5)


def test_predictor_and_forecaster_share_inference(dataset: Path) -> None:
    p = Predictor.pretrained(num_modes=6)
    f = ModelForecaster(p.model, p.former.config, num_modes=6)
    ds = DatasetDir(dataset)
    sc = ds.load(ds.splits[0], ds.scene_ids(ds.splits[0])[0])
    a, b = p.predict(sc, 10), f.predict(sc, 10)
    np.testing.assert_array_equal(a.agent_index, b.agent_index)
    np.testing.assert_array_equal(a.trajectories, b.traj)
    np.testing.assert_array_equal(a.probabilities, b.prob)
    np.testing.assert_allclose(a.probabilities.sum(1), 1.0, rtol=0, atol=1e-12)


def test_renormalise() -> None:
    prob = np.array([[0.5, 0.3, 0.2], [0.0, 0.0, 0.0]])
    out = renormalise(prob, np.array([[True, True, False], [False, False, False]]))
    np.testing.assert_allclose(out, [[0.625, 0.375, 0.0], [1 / 3, 1 / 3, 1 / 3]])


def test_eval_arrays_groups_and_subset() -> None:
    rng = np.random.default_rng(0)
    a, k, t = 7, 3, 4
    sample = np.array([0, 0, 0, 2, 2, 5, 5])
    clique = np.array([1, 1, 0, 0, 3, 0, 0])
    e = EvalArrays(pred=rng.normal(size=(a, k, t, 2)), headings=np.zeros((a, k, t)), prob=np.full((a, k), 1 / k),
                   gt=rng.normal(size=(a, t, 2)), types=np.zeros(a, np.int64), sizes=np.full((a, 2), 2.0),
                   sample=sample, clique=clique, heading0=np.zeros(a), speed0=np.ones(a), xy0=np.zeros((a, 2)),
                   map_key=np.full(a, -1, np.int64), dt=0.5, horizon_steps=t)
    # groups are (sample, clique) pairs in sorted order
    np.testing.assert_array_equal(e.groups, [1, 1, 0, 2, 3, 4, 4])
    sub = e.subset(sample == 2)
    assert sub.num_agents == 2 and sub.dt == 0.5 and sub.sample.tolist() == [2, 2]
    whole = EvalArrays.concatenate([e.subset(sample < 2), e.subset(sample >= 2)])
    assert json.dumps(score(whole)) == json.dumps(score(e))  # NaN-aware, key order included
    assert best_of_n("min_ade", e, 5) == score(e)["min_ade_5"]
    with pytest.raises(KeyError, match="unknown best-of-N metric"):
        best_of_n("bogus", e, 1)


def test_collision_rates_of_a_forecaster_that_predicts_the_ground_truth() -> None:
    """Predicting the ground truth exactly collides as often as the ground truth does (its floor,
    ``collision_rate_gt``) and never once the ground truth's own overlaps are excluded; a real prediction error
    (agent 2 driven into agent 0) shows in both rates."""
    a, k, t = 4, 2, 3
    gt = np.zeros((a, t, 2))
    gt[:, :, 0] = np.arange(t) * 1.0
    gt[1, :, 1], gt[2, :, 1], gt[3, :, 1] = 0.5, 8.0, 30.0  # 0 and 1 overlap in the ground truth
    pred = np.repeat(gt[:, None], k, axis=1)
    kw = dict(headings=np.zeros((a, k, t)), prob=np.tile([0.7, 0.3], (a, 1)),
              types=np.full(a, int(AgentType.PEDESTRIAN)), sizes=np.full((a, 2), 0.8),
              sample=np.zeros(a, np.int64), clique=np.arange(a), heading0=np.zeros(a), speed0=np.full(a, 2.0),
              xy0=gt[:, 0] - [1.0, 0.0], map_key=np.full(a, -1, np.int64), dt=0.5, horizon_steps=t)
    exact = score(EvalArrays(pred=pred, gt=gt, **kw))  # type: ignore[arg-type]
    assert exact["collision_rate_gt"] == pytest.approx(0.5)
    assert exact["collision_rate"] == pytest.approx(0.5) and exact["collision_rate_excl_gt"] == 0.0
    wrong = pred.copy()
    wrong[2, 0, -1] = gt[0, -1] - [0.0, 0.4]  # most likely world: 2 ends 0.4 m from 0 (0.9 m from 1)
    off = score(EvalArrays(pred=wrong, gt=gt, **kw))  # type: ignore[arg-type]
    assert off["collision_rate"] == pytest.approx(0.75) and off["collision_rate_excl_gt"] == pytest.approx(0.5)
    assert off["collision_rate_gt"] == exact["collision_rate_gt"]


def test_torch_frames_match_numpy_frames() -> None:
    rng = np.random.default_rng(1)
    pts, origin, heading = rng.normal(size=(5, 3, 7, 2)), rng.normal(size=(5, 2)), rng.uniform(-4, 4, 5)
    want = nframes.agent_to_world(pts.reshape(5, 21, 2), origin, heading).reshape(5, 3, 7, 2)
    got = tframes.agent_to_world(torch.from_numpy(pts), torch.from_numpy(origin), torch.from_numpy(heading))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-12)
    back = nframes.world_to_agent(want.reshape(5, 21, 2), origin, heading).reshape(5, 3, 7, 2)
    np.testing.assert_allclose(back, pts, atol=1e-12)
    np.testing.assert_allclose(tframes.to_frame(tframes.rotate(torch.from_numpy(pts), torch.from_numpy(heading)),
                                                torch.from_numpy(heading)).numpy(), pts, atol=1e-12)
    ang = rng.uniform(-20, 20, 50)
    np.testing.assert_allclose(tframes.wrap_angle(torch.from_numpy(ang)).numpy(), nframes.wrap_angle(ang), atol=1e-12)
