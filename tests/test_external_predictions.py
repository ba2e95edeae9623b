"""Other code's predictions replayed through simmf's evaluator (simmf.evaluation.external)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import shared_data_dir
from simmf.cli import app
from simmf.evaluation.evaluator import evaluate
from simmf.evaluation.external import (
    ExternalForecaster,
    ExternalPredictionsError,
    fill_missing_modes,
    parse_external,
    step_headings,
)
from simmf.evaluation.forecasters import KinematicForecaster, SamplePrediction
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.synthetic import SyntheticConfig, generate_dataset

HIST, HORIZON = 4, 6


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ext_syn")
    generate_dataset(root, 6, seed=5, config=SyntheticConfig(duration_s=8.0), progress=False)
    return root


class ThreeModes:
    """Constant velocity plus two sideways-shifted copies (0.5 m, 1 m), joint over pairs of agents."""

    name = "three"

    def __init__(self) -> None:
        self.cv = KinematicForecaster("cv", HORIZON, HIST)

    def predict(self, scene: Scene, t: int) -> SamplePrediction:
        p = self.cv.predict(scene, t)
        base = p.traj[:, 0]
        traj = np.stack([base, base + np.array([0.5, 0.0]), base + np.array([0.0, 1.0])], axis=1)
        prob = np.tile([0.2, 0.5, 0.3], (len(p.agent_index), 1))
        heads = np.repeat(p.headings, 3, axis=1)
        return SamplePrediction(p.agent_index, traj, heads, prob, np.arange(len(p.agent_index)) // 2)


def _export(ds: DatasetDir, fc: ThreeModes, path: Path) -> int:
    """Write ``fc``'s predictions at every test sample in the external format; returns the row count."""
    rows: dict[str, list] = {k: [] for k in ("scene_id", "time_s", "agent_id", "group", "traj", "prob")}
    for sid in ds.scene_ids("test"):
        sc = ds.load("test", sid)
        for t in range(HIST - 1, sc.num_timesteps - 1):
            p = fc.predict(sc, t)
            for i, a in enumerate(p.agent_index):
                rows["scene_id"].append(sid)
                rows["time_s"].append(sc.timestamps[t])
                rows["agent_id"].append(sc.agent_ids[a])
                rows["group"].append(p.group[i] + 100)
                rows["traj"].append(p.traj[i])
                rows["prob"].append(p.prob[i])
    np.savez(path, **{k: np.asarray(v) for k, v in rows.items()})
    return len(rows["scene_id"])


def test_replayed_predictions_score_exactly_as_the_forecaster(dataset: Path, tmp_path: Path) -> None:
    ds = DatasetDir(dataset)
    fc = ThreeModes()
    n = _export(ds, fc, tmp_path / "p.npz")
    ext = ExternalForecaster(tmp_path / "p.npz", "replay", HORIZON)
    assert ext.num_rows == n > 0
    ev = evaluate([fc, ext], ds, "test", HIST, HORIZON, stride=2, progress=False, num_samples=(1, 2, 3))
    a, b = ev["results"]["three"], ev["results"]["replay"]
    for m in ("min_ade_1", "min_fde_1", "min_ade_2", "min_fde_3", "miss_rate_nuscenes_2"):
        assert a[m] == pytest.approx(b[m], rel=1e-9, abs=1e-12), m
    # best of 1 is the 0.5-probability mode, not the first: the file's scores rank the modes
    assert a["min_ade_1"] > a["min_ade_3"]


def test_missing_modes_change_no_best_of_n(dataset: Path, tmp_path: Path) -> None:
    """A third mode given as NaN for every row scores as a two-mode forecaster."""
    ds = DatasetDir(dataset)
    _export(ds, ThreeModes(), tmp_path / "p.npz")
    d = dict(np.load(tmp_path / "p.npz"))
    two = {**d, "traj": d["traj"][:, :2], "prob": d["prob"][:, :2]}
    nan = {**d, "traj": d["traj"].copy()}
    nan["traj"][:, 2] = np.nan
    np.savez(tmp_path / "two.npz", **two)
    np.savez(tmp_path / "nan.npz", **nan)
    ev = evaluate([ExternalForecaster(tmp_path / "two.npz", "two", HORIZON),
                   ExternalForecaster(tmp_path / "nan.npz", "nan", HORIZON)], ds, "test", HIST, HORIZON,
                  stride=3, progress=False, num_samples=(1, 3))
    for m in ("min_ade_1", "min_ade_3", "min_fde_3"):
        assert ev["results"]["two"][m] == pytest.approx(ev["results"]["nan"][m], rel=1e-12), m


def test_fill_missing_modes_known_answer() -> None:
    traj = np.zeros((2, 3, 1, 2))
    traj[0, 1] = 5.0
    traj[0, 2] = np.nan
    traj[1, :, 0, 0] = [1.0, 2.0, 3.0]
    prob = np.array([[0.2, 0.6, 0.9], [1.0, 1.0, 2.0]])
    t, p = fill_missing_modes(traj, prob)
    np.testing.assert_allclose(t[0, 2], 5.0)  # the best finite mode (score 0.6), not the NaN one's 0.9
    np.testing.assert_allclose(p, [[0.25, 0.75, 0.0], [0.25, 0.25, 0.5]])
    with pytest.raises(ExternalPredictionsError, match="row 0: no mode"):
        fill_missing_modes(np.full((1, 2, 1, 2), np.nan), np.ones((1, 2)))


def test_step_headings_follow_displacement_and_hold_when_still() -> None:
    xy0 = np.zeros((1, 2))
    traj = np.array([[[[1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]]])  # east, stand still, north
    h = step_headings(xy0, traj, np.array([3.0]))
    np.testing.assert_allclose(h, [[[0.0, 0.0, np.pi / 2]]])
    h2 = step_headings(xy0, np.zeros((1, 1, 2, 2)), np.array([0.7]))
    np.testing.assert_allclose(h2, 0.7)


def _write(path: Path, **over: object) -> Path:
    base = dict(scene_id=np.array(["s"]), time_s=np.array([1.0]), agent_id=np.array(["a"]),
                group=np.array([0]), traj=np.zeros((1, 2, HORIZON, 2)), prob=np.ones((1, 2)))
    base.update(over)
    np.savez(path, **{k: v for k, v in base.items() if v is not None})
    return path


@pytest.mark.parametrize(("over", "match"), [
    (dict(prob=None), r"missing field\(s\) \['prob'\]"),
    (dict(time_s=np.array([1.0, 2.0])), "field 'time_s' must have shape"),
    (dict(traj=np.zeros((1, 2, HORIZON, 3))), "field 'traj' must have shape"),
    (dict(traj=np.zeros((1, 2, HORIZON - 1, 2))), "has 5 future steps; the evaluation needs 6"),
    (dict(prob=np.ones((1, 3))), "field 'prob' must have shape"),
    (dict(group=np.array([0.5])), "field 'group' must be integers"),
    (dict(time_s=np.array([np.nan])), "field 'time_s' must hold finite seconds"),
    (dict(traj=np.full((1, 2, HORIZON, 2), np.nan)), "field 'traj' row 0: no mode"),
    (dict(scene_id=np.array(["s", "s"]), time_s=np.array([1.0, 1.0]), agent_id=np.array(["a", "a"]),
          group=np.array([0, 1]), traj=np.zeros((2, 2, HORIZON, 2)), prob=np.ones((2, 2))), "predicted twice"),
])
def test_bad_files_name_the_field(tmp_path: Path, over: dict, match: str) -> None:
    with pytest.raises(ExternalPredictionsError, match=match):
        ExternalForecaster(_write(tmp_path / "bad.npz", **over), "x", HORIZON)


def test_bad_file_and_lookup_errors(tmp_path: Path, dataset: Path) -> None:
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ExternalPredictionsError, match=r"junk\.npz: cannot read"):
        ExternalForecaster(tmp_path / "junk.npz", "x", HORIZON)
    ds = DatasetDir(dataset)
    sc = ds.load("test", ds.scene_ids("test")[0])
    ext = ExternalForecaster(_write(tmp_path / "p.npz", scene_id=np.array([sc.scene_id]),
                                    time_s=np.array([sc.timestamps[5]]), agent_id=np.array(["nobody"])), "x", HORIZON)
    with pytest.raises(ExternalPredictionsError, match=r"names agents \['nobody'\]"):
        ext.predict(sc, 5)
    with pytest.raises(ExternalPredictionsError, match="no predictions for scene"):
        ext.predict(sc, 6)
    with pytest.raises(ValueError, match="expected NAME=FILE"):
        parse_external("justafile.npz")
    assert parse_external(" orig = a/b.npz") == ("orig", Path("a/b.npz"))


def test_eth_ucy_frame_ids_and_ped_ids_map_to_the_scene(tmp_path: Path) -> None:
    """The raw file is the reference: a prediction keyed by frame_id / 25 s and ped_id that is the raw file's
    own next 12 rows for that pedestrian replays as exactly the scene's ground truth."""
    from simmf.sources.eth_ucy import read_tracks

    path = shared_data_dir("eth-ucy") / "all_data" / "crowds_zara01.txt"
    raw = np.loadtxt(path, delimiter="\t")
    sc = read_tracks(path)
    lookup = {(int(f), int(p)): (x, y) for f, p, x, y in raw}
    frames = sorted({int(f) for f in raw[:, 0]})
    rows: dict[str, list] = {k: [] for k in ("scene_id", "time_s", "agent_id", "group", "traj", "prob")}
    f0 = frames[200]
    for (f, p) in sorted(k for k in lookup if k[0] == f0):
        fut = [lookup.get((f + 10 * k, p)) for k in range(1, 13)]
        if any(q is None for q in fut):
            continue
        rows["scene_id"].append(sc.scene_id)
        rows["time_s"].append(f / 25.0)
        rows["agent_id"].append(str(p))
        rows["group"].append(len(rows["group"]))
        rows["traj"].append(np.array(fut)[None])
        rows["prob"].append([1.0])
    assert len(rows["agent_id"]) >= 2
    np.savez(tmp_path / "gt.npz", **{k: np.asarray(v) for k, v in rows.items()})
    ext = ExternalForecaster(tmp_path / "gt.npz", "gt", 12)
    t = int(np.flatnonzero(np.isclose(sc.timestamps, f0 / 25.0))[0])
    pred = ext.predict(sc, t)
    gt = sc.positions[pred.agent_index, t + 1:t + 13]
    np.testing.assert_allclose(pred.traj[:, 0], gt, atol=1e-5)
    assert [sc.agent_ids[i] for i in pred.agent_index] == rows["agent_id"]


def test_cli_evaluate_scores_external_predictions(dataset: Path, tmp_path: Path) -> None:
    ds = DatasetDir(dataset)
    _export(ds, ThreeModes(), tmp_path / "p.npz")
    res = CliRunner().invoke(app, ["evaluate", "--data", str(dataset), "--out", str(tmp_path / "rep"),
                                   "--external", f"orig={tmp_path / 'p.npz'}", "--history", str(HIST),
                                   "--horizon", str(HORIZON), "--best-of", "1,3", "--baselines", "cv",
                                   "--pictures", "0", "--stride", "3"])
    assert res.exit_code == 0, res.output
    import json

    m = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert {"orig", "constant_velocity"} <= set(m["results"])
    assert m["results"]["orig"]["min_ade_3"] < m["results"]["constant_velocity"]["min_ade_3"] + 1e-9
    bad = CliRunner().invoke(app, ["evaluate", "--data", str(dataset), "--out", str(tmp_path / "r2")])
    assert bad.exit_code != 0 and "--checkpoint or --external" in bad.output


class FirstMode(ThreeModes):
    """Mode 0 of :class:`ThreeModes` alone (its first mode in list order, not its most probable)."""

    name = "first"

    def predict(self, scene: Scene, t: int) -> SamplePrediction:
        p = super().predict(scene, t)
        return SamplePrediction(p.agent_index, p.traj[:, :1], p.headings[:, :1], np.ones((len(p.agent_index), 1)),
                                p.group)


def test_first_n_takes_the_files_order_not_the_scores(dataset: Path, tmp_path: Path) -> None:
    from simmf.evaluation.evaluator import merge_per_n, per_n_name

    ds = DatasetDir(dataset)
    _export(ds, ThreeModes(), tmp_path / "p.npz")
    fcs = [ExternalForecaster(tmp_path / "p.npz", "ext", HORIZON),
           ExternalForecaster(tmp_path / "p.npz", per_n_name("ext", 1), HORIZON, first=1), FirstMode(), ThreeModes()]
    ev = evaluate(fcs, ds, "test", HIST, HORIZON, stride=3, progress=False, num_samples=(1, 3))
    by_prob = ev["results"]["ext"]["min_ade_1"]
    merge_per_n(ev["results"])
    r = ev["results"]
    assert r["ext"]["min_ade_1"] == pytest.approx(r["first"]["min_ade_1"], rel=1e-12)  # file order
    assert by_prob == pytest.approx(r["three"]["min_ade_1"], rel=1e-12) != r["ext"]["min_ade_1"]  # by score
    assert r["ext"]["min_ade_3"] == pytest.approx(r["three"]["min_ade_3"], rel=1e-12)  # untouched by N = 1
    with pytest.raises(ValueError, match="first must be >= 1"):
        ExternalForecaster(tmp_path / "p.npz", "x", HORIZON, first=0)


def test_eth_ucy_benchmark_scores_external_seeds_as_one_method(tmp_path: Path) -> None:
    """``run_eth_ucy(variants=(), external=[name#s0, name#s1])`` on the real zara1 file (cut short): one record
    per number whose seeds are the two files' scores, here constant velocity written out and replayed."""
    from simmf.evaluation.benchmarks import run_eth_ucy
    from simmf.evaluation.results import read_records
    from simmf.sources.preprocess import preprocess

    src = shared_data_dir("eth-ucy")
    root = tmp_path / "raw"
    for f in sorted(src.glob("*/*.txt")):
        dst = root / f.parent.name / f.name
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_text("".join(f.read_text().splitlines(keepends=True)[:400]))
    out = tmp_path / "bench"
    preprocess("eth_ucy", root, out / "cache" / "zara1", progress=False, test_scene="zara1")
    ds = DatasetDir(out / "cache" / "zara1")
    cv = KinematicForecaster("cv", 12, 8)
    rows: dict[str, list] = {k: [] for k in ("scene_id", "time_s", "agent_id", "group", "traj", "prob")}
    for sid in ds.scene_ids("test"):
        sc = ds.load("test", sid)
        for t in range(sc.num_timesteps):
            p = cv.predict(sc, t)
            for i, a in enumerate(p.agent_index):
                rows["scene_id"].append(sid)
                rows["time_s"].append(sc.timestamps[t])
                rows["agent_id"].append(sc.agent_ids[a])
                rows["group"].append(i)
                rows["traj"].append(p.traj[i])
                rows["prob"].append(p.prob[i])
    np.savez(tmp_path / "cv.npz", **{k: np.asarray(v) for k, v in rows.items()})
    res = run_eth_ucy(root, out, ["zara1"], variants=(), progress=False, results=tmp_path / "r.json",
                      external=[("cvx#s0", tmp_path / "cv.npz"), ("cvx#s1", tmp_path / "cv.npz")], decode_per_n=True)
    recs = {(r.method, r.metric): r for r in read_records(tmp_path / "r.json")}
    for metric in ("min_ade_1", "min_fde_20"):
        ext, ref = recs[("cvx", metric)], recs[("constant_velocity", metric)]
        assert ext.modes == "joint" and ext.seeds == pytest.approx([ref.value, ref.value], rel=1e-12)
        assert ext.train_steps is None
    assert "cvx" in res["markdown"]
