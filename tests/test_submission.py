"""Leaderboard outputs: the AV2 challenge parquet (loaded by av2's ChallengeSubmission), the nuScenes
prediction JSON (loaded as devkit Prediction objects), brier-minFDE against av2's function."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_data_dir
from simmf.metrics import brier_min_fde
from simmf.predictor import OnlinePrediction, Predictor
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.preprocess import preprocess
from simmf.submission import (
    av2_rows,
    future_on_grid,
    joint_worlds,
    strictly_decreasing,
    write_av2_parquet,
    write_submission,
)


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.pretrained(num_modes=6)


def test_future_on_grid_exact() -> None:
    traj = np.array([[[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]]])  # at 0.5, 1.0, 1.5 s
    out, ext = future_on_grid(traj, 0.5, np.array([0.0, 0.0]), 0.25, 8)
    want_x = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    want_y = [0, 0, 0, 0, 0.5, 1.0, 1.5, 2.0]  # constant velocity (2, 2) m/s past 1.5 s
    np.testing.assert_allclose(out[0, :, 0], want_x)
    np.testing.assert_allclose(out[0, :, 1], want_y)
    assert ext == pytest.approx(0.5)
    out, ext = future_on_grid(traj, 0.5, np.zeros(2), 0.5, 3)
    np.testing.assert_allclose(out, traj)
    assert ext == 0.0


def test_brier_min_fde_matches_av2() -> None:
    metrics = pytest.importorskip("av2.datasets.motion_forecasting.eval.metrics")
    rng = np.random.default_rng(3)
    pred = rng.normal(size=(20, 8, 60, 2)).cumsum(axis=2)
    gt = rng.normal(size=(20, 60, 2)).cumsum(axis=1)
    prob = rng.random((20, 8))
    ours = brier_min_fde(pred, gt, prob, k=6)
    for a in range(20):
        top = np.argsort(-prob[a], kind="stable")[:6]
        fde = metrics.compute_fde(pred[a, top], gt[a])
        ref = metrics.compute_brier_fde(pred[a, top], gt[a], prob[a, top], normalize=True)[np.argmin(fde)]
        assert ours[a] == pytest.approx(ref, abs=1e-9)
    # used as given: (1 - p)^2 of the best mode is added to its FDE
    p1 = np.full((1, 2), 0.5)
    two = np.stack([np.zeros((60, 2)), np.ones((60, 2))])[None]
    assert brier_min_fde(two, np.zeros((1, 60, 2)), p1, normalize=False)[0] == pytest.approx(0.25)
    with pytest.raises(ValueError, match="prob"):
        brier_min_fde(two, np.zeros((1, 60, 2)), None)  # type: ignore[arg-type]


def enumerate_worlds(probabilities: list[np.ndarray], k: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference for joint_worlds: every combination of one mode per clique, the k most probable."""
    combos = np.array(list(itertools.product(*[range(len(p)) for p in probabilities])), dtype=np.int64)
    score = np.array([np.prod([p[m] for p, m in zip(probabilities, c, strict=True)]) for c in combos])
    top = np.argsort(-score, kind="stable")[:k]
    return combos[top], score[top] / score[top].sum()


def test_joint_worlds_equal_enumeration() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        c = int(rng.integers(1, 4))
        probs = [rng.dirichlet(np.ones(int(rng.integers(1, 7)))) for _ in range(c)]
        k = int(rng.integers(1, 7))
        modes, prob = joint_worlds(probs, k)
        ref_modes, ref_prob = enumerate_worlds(probs, k)
        np.testing.assert_array_equal(modes, ref_modes)
        np.testing.assert_allclose(prob, ref_prob, rtol=1e-12)
    # one clique: its own modes, most likely first (the single-agent submission)
    modes, prob = joint_worlds([np.array([0.2, 0.5, 0.3])], 6)
    assert modes[:, 0].tolist() == [1, 2, 0] and prob.tolist() == pytest.approx([0.5, 0.3, 0.2])
    # two uniform cliques of 3 modes: 9 equal worlds, the first 6 kept, each 1/6
    modes, prob = joint_worlds([np.full(3, 1 / 3), np.full(3, 1 / 3)], 6)
    assert modes.tolist() == [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2]]
    assert prob.tolist() == pytest.approx([1 / 6] * 6)


def test_strictly_decreasing_breaks_ties_only() -> None:
    p = np.array([0.4, 0.2, 0.2, 0.1, 0.1])
    q = strictly_decreasing(p)
    assert np.all(np.diff(q) < 0) and q.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.abs(q - p).max() < 1e-8
    r = np.array([0.5, 0.3, 0.2])
    assert strictly_decreasing(r).tolist() == r.tolist()


class FakePredictor:
    """Two cliques {A, B} and {C} of uniform joint modes (ties everywhere); mode m of agent i is the straight
    line ``x = 100 i + 10 m + s`` at step s, so the rows read back tell which mode each track got."""

    num_modes = 3

    def predict(self, scene: Scene, t: int) -> OnlinePrediction:
        n, k, h = scene.num_agents, self.num_modes, 8
        traj = np.zeros((n, k, h, 2))
        traj[..., 0] = 100.0 * np.arange(n)[:, None, None] + 10.0 * np.arange(k)[None, :, None] + np.arange(1, h + 1)
        return OnlinePrediction(scene.scene_id, t, [str(a) for a in scene.agent_ids], np.arange(n), traj,
                                np.zeros((n, k, h)), np.full((n, k), 1 / k), np.array([0, 0, 1]), scene.dt, {})


def fake_av2_scene() -> Scene:
    n, t = 3, 4
    states = np.zeros((n, t, 5), np.float32)
    return Scene(scene_id="s0", source="argoverse2", dt=0.5, agent_ids=np.array(["A", "B", "C"]),
                 types=np.zeros(n, np.int8), states=states, valid=np.ones((n, t), bool),
                 sizes=np.ones((n, 2), np.float32), is_ego=np.zeros(n, bool), timestamps=0.5 * np.arange(t),
                 metadata={"focal_track_id": "B", "current_index": 3, "scored_track_ids": ["A", "B", "C", "gone"]})


def test_av2_multi_agent_rows_pair_joint_worlds_through_from_parquet(tmp_path: Path) -> None:
    """With tied world probabilities, av2's loader still pairs the rows of one world across tracks: A and B (one
    clique) always share a mode; the worlds are the first 3 of the 3 x 3 combinations; a dropped scored track
    is counted as missing."""
    sub = pytest.importorskip("av2.datasets.motion_forecasting.eval.submission")
    report: dict[str, object] = {}
    rows = av2_rows(FakePredictor(), [fake_av2_scene()], report, tracks="scored", max_worlds=3)
    assert report["agents"] == 3 and report["missing"] == 1
    assert [r[1] for r in rows[::3]] == ["B", "A", "C"]  # focal first
    write_av2_parquet(rows, tmp_path / "m.parquet")
    prob, tracks = sub.ChallengeSubmission.from_parquet(tmp_path / "m.parquet").predictions["s0"]
    assert sorted(tracks) == ["A", "B", "C"] and prob.sum() == pytest.approx(1.0) and np.all(np.diff(prob) < 0)
    mode = {a: np.rint((tracks[a][:, 4, 0] - 100 * i - 1) / 10).astype(int) for i, a in enumerate("ABC")}
    assert mode["A"].tolist() == mode["B"].tolist() == [0, 0, 0]  # worlds (0, 0), (0, 1), (0, 2)
    assert mode["C"].tolist() == [0, 1, 2]
    focal: dict[str, object] = {}
    one = av2_rows(FakePredictor(), [fake_av2_scene()], focal, tracks="focal", max_worlds=3)
    assert [r[1] for r in one] == ["B"] * 3 and [r[2] for r in one] == pytest.approx([1 / 3] * 3)
    assert focal == {"agents": 1, "extrapolated_s": pytest.approx(2.0)}
    with pytest.raises(ValueError, match="unknown av2 track set"):
        av2_rows(FakePredictor(), [fake_av2_scene()], {}, tracks="all")


@pytest.mark.realdata
def test_av2_parquet_loads_with_challenge_submission(tmp_path: Path, predictor: Predictor) -> None:
    sub = pytest.importorskip("av2.datasets.motion_forecasting.eval.submission")
    root = shared_data_dir("argoverse2-motion-forecasting")
    preprocess("argoverse2", root, tmp_path / "c")
    ds = DatasetDir(tmp_path / "c")
    for split in ("val", "test"):
        rep = write_submission("av2", None, tmp_path / "c", split, tmp_path / f"{split}.parquet", predictor=predictor)
        assert rep["agents"] == len(ds.scene_ids(split)) and rep["extrapolated_s"] == pytest.approx(2.0)
        cs = sub.ChallengeSubmission.from_parquet(tmp_path / f"{split}.parquet")
        assert sorted(cs.predictions) == ds.scene_ids(split)
        for sid, (prob, tracks) in cs.predictions.items():
            sc = ds.load(split, sid)
            focal = sc.metadata["focal_track_id"]
            assert list(tracks) == [focal]
            assert tracks[focal].shape[1:] == (60, 2) and len(prob) == len(tracks[focal]) <= 6
            assert prob.sum() == pytest.approx(1.0) and np.all(np.diff(prob) <= 0)
            # the model's own points sit on the 0.1 s grid: the first one, 0.5 s ahead, is step 4
            t = sc.metadata["current_index"]
            res = predictor.predict(sc, t)
            tr, pr = res.for_agent(focal)
            best = int(np.argmax(pr))
            np.testing.assert_allclose(tracks[focal][0, 4], tr[best, 0], atol=1e-4)
            np.testing.assert_allclose(tracks[focal][0, 39], tr[best, 7], atol=1e-4)


@pytest.mark.realdata
def test_av2_multi_agent_parquet_on_real_scenarios(tmp_path: Path, predictor: Predictor) -> None:
    """``--av2-tracks scored`` on the 4 real scenarios: every SCORED_TRACK / FOCAL_TRACK of the raw parquet gets
    the scenario's joint worlds, equal to the enumeration of the model's clique modes (worlds = one joint mode
    per clique, product of probabilities, top 6), and av2's ChallengeSubmission loads the file."""
    import pandas as pd

    sub = pytest.importorskip("av2.datasets.motion_forecasting.eval.submission")
    root = shared_data_dir("argoverse2-motion-forecasting")
    preprocess("argoverse2", root, tmp_path / "c")
    ds = DatasetDir(tmp_path / "c")
    multi_clique = 0
    for split in ds.splits:
        rep = write_submission("av2", None, tmp_path / "c", split, tmp_path / f"{split}.parquet", predictor=predictor,
                               av2_tracks="scored")
        cs = sub.ChallengeSubmission.from_parquet(tmp_path / f"{split}.parquet")
        assert sorted(cs.predictions) == ds.scene_ids(split) and "missing" not in rep
        assert rep["av2_tracks"] == "scored"
        for sid, (prob, tracks) in cs.predictions.items():
            df = pd.read_parquet(next((root / split / sid).glob("scenario_*.parquet")))
            assert sorted(tracks) == sorted(set(df.loc[df["object_category"] >= 2, "track_id"].astype(str)))
            sc = ds.load(split, sid)
            t = sc.metadata["current_index"]
            res = predictor.predict(sc, t)
            rows = [res.agent_ids.index(a) for a in sorted(tracks)]
            cliques = sorted({int(res.clique_ids[i]) for i in rows})
            multi_clique += len(cliques) > 1
            first = [next(i for i in rows if res.clique_ids[i] == c) for c in cliques]
            ref_modes, ref_prob = enumerate_worlds([res.probabilities[i] for i in first], 6)
            ref_modes, ref_prob = ref_modes[ref_prob > 0], ref_prob[ref_prob > 0] / ref_prob[ref_prob > 0].sum()
            np.testing.assert_allclose(prob, ref_prob, atol=1e-8)
            for a, i in zip(sorted(tracks), rows, strict=True):
                m = ref_modes[:, cliques.index(int(res.clique_ids[i]))]
                assert tracks[a].shape == (len(prob), 60, 2)
                np.testing.assert_allclose(tracks[a][:, 4], res.trajectories[i, m, 0], atol=1e-4)  # 0.5 s ahead
                np.testing.assert_allclose(tracks[a][:, 39], res.trajectories[i, m, 7], atol=1e-4)  # 4 s ahead
        assert rep["agents"] == sum(len(t) for _, t in cs.predictions.values())
    assert multi_clique >= 1  # some scenario's scored tracks lie in different cliques: real joint worlds


def test_nuscenes_json_loads_as_devkit_predictions(tmp_path: Path, predictor: Predictor) -> None:
    pytest.importorskip("nuscenes")
    from nuscenes.eval.prediction.data_classes import Prediction

    from builders.nuscenes_db import build_nuscenes_db, default_scenes

    db = build_nuscenes_db(tmp_path / "db", default_scenes())
    # keep parked cars and single-annotation tracks: every challenge token then names an agent of the cache
    preprocess("nuscenes", db, tmp_path / "c", parked_vehicles="keep", min_track_points=1)
    ds = DatasetDir(tmp_path / "c")
    tokens = json.loads((db / "maps" / "prediction" / "prediction_scenes.json").read_text())
    split = next(s for s in ds.splits if ds.scene_ids(s))
    want = sorted(t for sid in ds.scene_ids(split) for t in tokens.get(sid, []))
    assert want
    rep = write_submission("nuscenes", None, tmp_path / "c", split, tmp_path / "nu.json", predictor=predictor)
    entries = json.loads((tmp_path / "nu.json").read_text())
    preds = [Prediction.deserialize(e) for e in entries]
    assert sorted(f"{p.instance}_{p.sample}" for p in preds) == want
    assert rep["agents"] == len(want) and "missing" not in rep
    for p in preds:
        assert p.prediction.shape[1:] == (12, 2) and p.number_of_modes <= 6
        assert p.probabilities.sum() == pytest.approx(1.0)
    # a token whose track the adapter dropped is reported, not invented
    preprocess("nuscenes", db, tmp_path / "c2", parked_vehicles="keep")
    rep = write_submission("nuscenes", None, tmp_path / "c2", split, tmp_path / "nu2.json", predictor=predictor)
    assert rep["missing"] == 1 and rep["agents"] == len(want) - 1  # truck-once: a single annotation


def test_submit_errors(tmp_path: Path, predictor: Predictor) -> None:
    from simmf.sources.synthetic import SyntheticConfig, generate_dataset

    generate_dataset(tmp_path / "syn", 3, seed=0, config=SyntheticConfig(duration_s=6.0))
    ds = DatasetDir(tmp_path / "syn")
    split = next(s for s in ds.splits if ds.scene_ids(s))
    with pytest.raises(ValueError, match="needs Argoverse 2 scenes"):
        write_submission("av2", None, tmp_path / "syn", split, tmp_path / "x.parquet", predictor=predictor)
    with pytest.raises(ValueError, match="sample tokens"):
        write_submission("nuscenes", None, tmp_path / "syn", split, tmp_path / "x.json", predictor=predictor)
    with pytest.raises(ValueError, match="unknown submission format"):
        write_submission("waymo", None, tmp_path / "syn", split, tmp_path / "x", predictor=predictor)
    with pytest.raises(ValueError, match="at most 6 modes"):
        write_submission("av2", None, tmp_path / "syn", split, tmp_path / "x", modes=10, predictor=predictor)
    assert not (tmp_path / "x.parquet").exists() and not (tmp_path / "x.json").exists()


@pytest.mark.realdata
def test_cli_submit_and_predict_on_waymo(tmp_path: Path) -> None:
    """`simmf submit` and `simmf predict DIR --split S --index I` as a user types them."""
    from importlib.resources import files

    from typer.testing import CliRunner

    from simmf.cli import app

    runner = CliRunner()
    ck = str(files("simmf") / "resources" / "synthetic_simmf.ckpt")
    av2 = shared_data_dir("argoverse2-motion-forecasting")
    preprocess("argoverse2", av2, tmp_path / "av2", split="test")
    r = runner.invoke(app, ["submit", "--format", "av2", "--checkpoint", ck, "--data", str(tmp_path / "av2"),
                            "--split", "test", "--out", str(tmp_path / "s.parquet")])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout.strip().splitlines()[-1])["agents"] == 1
    assert "constant velocity" in r.stderr
    preprocess("argoverse2", av2, tmp_path / "av2train", split="train")
    common = ["submit", "--format", "av2", "--checkpoint", ck, "--data", str(tmp_path / "av2train"), "--split", "train",
              "--out", str(tmp_path / "m.parquet")]
    r = runner.invoke(app, [*common, "--av2-tracks", "scored"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout.strip().splitlines()[-1])["agents"] == 3  # 2 SCORED_TRACKs + the FOCAL_TRACK
    r = runner.invoke(app, [*common, "--av2-tracks", "all"])
    assert r.exit_code != 0 and "unknown av2 track set 'all'" in r.output
    preprocess("waymo", shared_data_dir("waymo-open-motion"), tmp_path / "w")
    r = runner.invoke(app, ["predict", str(tmp_path / "w"), "--split", "all", "--index", "1", "--t", "2",
                            "--out", str(tmp_path / "p.png"), "--json", str(tmp_path / "p.json")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "p.json").read_text())["scene_id"] == "ee519cf571686d19"
    assert "a model trained on 'synthetic' is predicting a 'waymo' scene" in r.stderr
    r = runner.invoke(app, ["predict", str(tmp_path / "w"), "--split", "nope", "--out", str(tmp_path / "p.png")])
    assert r.exit_code == 2 and "nope" in r.stderr


@pytest.mark.realdata
def test_predict_resamples_eth_ucy(tmp_path: Path) -> None:
    """An ETH/UCY scene (0.4 s) with the 0.5 s model: resampled with a warning, not refused."""
    from typer.testing import CliRunner

    from simmf.cli import app

    preprocess("eth_ucy", shared_data_dir("eth-ucy"), tmp_path / "e", split="test")
    r = CliRunner().invoke(app, ["predict", str(tmp_path / "e"), "--split", "test", "--index", "0", "--t", "100",
                                 "--out", str(tmp_path / "p.png"), "--json", str(tmp_path / "p.json")])
    assert r.exit_code == 0, r.output
    assert "resampled" in r.stderr
    out = json.loads((tmp_path / "p.json").read_text())
    assert out["dt"] == 0.5 and out["t"] == 80  # t = 100 x 0.4 s = 40 s after the first frame = step 80 at 0.5 s


def test_top_level_api() -> None:
    import simmf

    assert set(simmf.__all__) == {"AgentType", "__version__", *simmf._LAZY}
    for name in simmf.__all__:
        assert getattr(simmf, name) is not None, name
    from simmf import Predictor as P
    from simmf.predictor import Predictor as Q

    assert P is Q
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        simmf.nope  # noqa: B018
