"""Training, checkpoints, evaluation, the online Predictor and the CLI, end to end on a small synthetic world."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from simmf.cli import app
from simmf.evaluation.evaluator import evaluate
from simmf.evaluation.forecasters import KinematicForecaster, SamplePrediction
from simmf.model.config import ConfigError
from simmf.predictor import Predictor
from simmf.scene.scene import Scene
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.synthetic import SyntheticConfig, generate_dataset
from simmf.training.checkpoint import CheckpointError, load_checkpoint, read_checkpoint
from simmf.training.config import load_train_config
from simmf.training.train import train

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("syn") / "data"
    generate_dataset(root, 10, seed=3, config=SyntheticConfig(duration_s=12.0), progress=False)
    return root


@pytest.fixture(scope="module")
def trained(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    cfg = load_train_config("tiny", [f"data.root={dataset}", f"out_dir={out}", "trainer.max_epochs=1"])
    res = train(cfg)
    assert res.last_checkpoint.exists() and res.steps > 0
    return out


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match=r"trainer.*unknown key.*bogus"):
        load_train_config("tiny", ["trainer.bogus=1"])
    with pytest.raises(ConfigError, match=r"trainer.max_epochs.*integer"):
        load_train_config("tiny", ["trainer.max_epochs=many"])
    with pytest.raises(ConfigError, match=r"data\.batch_size"):
        load_train_config("tiny", ["data.batch_size=0"])
    with pytest.raises(ConfigError, match="unknown train preset"):
        load_train_config("no_such_preset")
    with pytest.raises(ConfigError, match="latent"):
        load_train_config("tiny", ["model_overrides.latent.num_categories=0"])
    cfg = load_train_config("tiny", ["optim.lr=0.01", "model_overrides.encoder.node_hidden=12"])
    assert cfg.optim.lr == 0.01 and cfg.model_config().encoder.node_hidden == 12
    # a nested override changes one key and keeps the preset's siblings
    assert cfg.model_config().encoder.edge_hidden == 8 and cfg.data.max_train_samples == 16


def test_checkpoint_contents_and_resume(trained: Path, dataset: Path) -> None:
    last = trained / "checkpoints" / "last.ckpt"
    ck = read_checkpoint(last)
    meta = ck["simmf"]
    assert meta["format"] == "simmf-checkpoint" and meta["torch_version"] == torch.__version__
    assert meta["train_config"]["data"]["root"] == str(dataset)
    steps_before = ck["global_step"]
    model, _ = load_checkpoint(last)
    assert not model.training
    # resume: a second run with more epochs continues from last.ckpt instead of starting over
    cfg = load_train_config("tiny", [f"data.root={dataset}", f"out_dir={trained}", "trainer.max_epochs=2"])
    res = train(cfg)
    assert res.epochs == 2
    assert read_checkpoint(last)["global_step"] == 2 * steps_before


def test_bad_checkpoints(tmp_path: Path, trained: Path) -> None:
    data = (trained / "checkpoints" / "last.ckpt").read_bytes()
    (tmp_path / "trunc.ckpt").write_bytes(data[: len(data) // 3])
    with pytest.raises(CheckpointError, match="truncated"):
        load_checkpoint(tmp_path / "trunc.ckpt")
    ck = torch.load(trained / "checkpoints" / "last.ckpt", weights_only=False)
    ck["simmf"]["format_version"] = 99
    torch.save(ck, tmp_path / "old.ckpt")
    with pytest.raises(CheckpointError, match="version 99"):
        load_checkpoint(tmp_path / "old.ckpt")
    torch.save({"state_dict": {}}, tmp_path / "foreign.ckpt")
    with pytest.raises(CheckpointError, match="not a simmf checkpoint"):
        load_checkpoint(tmp_path / "foreign.ckpt")


class Oracle:
    """Returns the ground truth as its only mode: every displacement metric must be exactly 0."""

    name = "oracle"

    def __init__(self, horizon: int) -> None:
        self.h = horizon

    def predict(self, scene: Scene, t: int) -> SamplePrediction:
        idx = scene.valid_at(t)
        fut = np.nan_to_num(scene.positions[idx, t + 1:t + 1 + self.h].astype(np.float64))
        hd = np.nan_to_num(scene.headings[idx, t + 1:t + 1 + self.h].astype(np.float64))
        return SamplePrediction(idx, fut[:, None], hd[:, None], np.ones((len(idx), 1)), np.arange(len(idx)))


def test_evaluator_known_answers(dataset: Path) -> None:
    ds = DatasetDir(dataset)
    ev = evaluate([Oracle(8), KinematicForecaster("cv", 8)], ds, "train", 8, 8, stride=4, max_samples=6,
                  progress=False)
    o, cv = ev["results"]["oracle"], ev["results"]["constant_velocity"]
    for k in ("min_ade_1", "min_fde_5", "fde3@4s", "joint_min_ade_5", "miss_rate_nuscenes_1", "mac_5"):
        assert o[k] == pytest.approx(0.0, abs=1e-6), k
    assert cv["min_fde_1"] > cv["min_ade_1"] > 0.0
    assert ev["protocol"]["scored_agents"] > 0
    # the ground truth of a sane synthetic world has few collisions
    assert o["collision_rate"] < 0.1


def test_predictor_snapshot_with_partial_histories(trained: Path, dataset: Path) -> None:
    p = Predictor.from_checkpoint(trained / "checkpoints" / "last.ckpt", num_modes=3)
    sc = DatasetDir(dataset).load("test", 0)
    t = 6  # shorter than the 8-frame history: every history is partial
    valid = sc.valid.copy()
    gone = sc.valid_at(t)[:2]
    valid[gone, t] = False  # two agents disappear at t
    snap = sc.replace(valid=valid).slice_time(0, t + 1)
    out = p.predict(snap)
    assert out.t == t
    assert set(out.agent_index.tolist()) == set(snap.valid_at(t).tolist())
    assert out.trajectories.shape == (len(out.agent_ids), 3, p.horizon_steps, 2)
    np.testing.assert_allclose(out.probabilities.sum(1), 1.0, atol=1e-5)
    assert np.isfinite(out.trajectories).all()
    # predictions start near the current positions (world frame)
    d0 = np.linalg.norm(out.trajectories[:, 0, 0] - snap.positions[out.agent_index, t], axis=1)
    assert np.median(d0) < 5.0
    trj, pr = out.for_agent(out.agent_ids[0])
    assert trj.shape == (3, p.horizon_steps, 2) and pr.shape == (3,)
    with pytest.raises(KeyError):
        out.for_agent(str(sc.agent_ids[gone[0]]))


def test_cli_end_to_end(tmp_path: Path, trained: Path, dataset: Path) -> None:
    r = runner.invoke(app, ["generate", "--out", str(tmp_path / "g"), "--scenes", "4", "--seed", "1"])
    assert r.exit_code == 0, r.output
    assert len(DatasetDir(tmp_path / "g").scene_ids("train")) >= 2
    r = runner.invoke(app, ["show", str(tmp_path / "g"), "--out", str(tmp_path / "s.png")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "s.png").stat().st_size > 10_000
    ck = str(trained / "checkpoints" / "last.ckpt")
    r = runner.invoke(app, ["evaluate", "--checkpoint", ck, "--data", str(dataset), "--out", str(tmp_path / "ev"),
                            "--split", "test", "--max-samples", "3", "--pictures", "1"])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert set(m["results"]) == {"simmf", "constant_velocity", "ctrv"}
    assert (tmp_path / "ev" / "report.md").read_text().count("|") > 50
    for f in ("fde_vs_horizon.png", "collision_rate.png", "per_type.png", "scene_0.png"):
        assert (tmp_path / "ev" / f).exists(), f
    scene_file = next((dataset / "scenes" / "test").glob("*.npz"))
    r = runner.invoke(app, ["predict", str(scene_file), "--checkpoint", ck, "--out", str(tmp_path / "p.png"),
                            "--json", str(tmp_path / "p.json")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "p.json").read_text())["agents"]


def test_export_is_smaller_and_predicts_the_same(trained: Path, tmp_path: Path, dataset: Path) -> None:
    from simmf.training.train import export_checkpoint

    src = trained / "checkpoints" / "last.ckpt"
    dst = export_checkpoint(src, tmp_path / "slim.ckpt")
    assert dst.stat().st_size < src.stat().st_size
    sc = DatasetDir(dataset).load("test", 0)
    a = Predictor.from_checkpoint(src, num_modes=2).predict(sc, 8)
    b = Predictor.from_checkpoint(dst, num_modes=2).predict(sc, 8)
    np.testing.assert_allclose(a.trajectories, b.trajectories)
    # the copy records its training data's adapter, so it still says so away from the data
    assert read_checkpoint(src)["simmf"]["dataset"] == "synthetic"
    assert Predictor.from_checkpoint(dst).dataset == "synthetic"
    relabelled = export_checkpoint(dst, tmp_path / "relabelled.ckpt", dataset="interaction")
    assert Predictor.from_checkpoint(relabelled).dataset == "interaction"
    cov = Predictor.from_checkpoint(export_checkpoint(dst, tmp_path / "cov.ckpt", mode_selection="coverage",
                                                      selection_pool=64), num_modes=2)
    assert (cov.model.config.latent.eval_selection, cov.model.config.latent.eval_pool) == ("coverage", 64)
    out = cov.predict(sc, 8)  # a beam over per-second latents: the selection may change even the first mode
    assert np.isfinite(out.trajectories).all() and np.allclose(out.probabilities.sum(1), 1.0, atol=1e-5)
    with pytest.raises(ConfigError, match="eval_selection"):
        export_checkpoint(dst, tmp_path / "bad.ckpt", mode_selection="nms")
    assert not (tmp_path / "bad.ckpt").exists()


def test_cli_evaluate_mode_selection_switch(trained: Path, dataset: Path, tmp_path: Path) -> None:
    """--mode-selection changes only which joint modes are decoded (a clear error for an unknown rule)."""
    ck = str(trained / "checkpoints" / "last.ckpt")
    got = {}
    for rule in ("hamming", "coverage"):
        r = runner.invoke(app, ["evaluate", "--checkpoint", ck, "--data", str(dataset), "--out", str(tmp_path / rule),
                                "--max-samples", "3", "--pictures", "0", "--baselines", "", "--modes", "4",
                                "--mode-selection", rule, "--selection-pool", "32"])
        assert r.exit_code == 0, r.output
        got[rule] = json.loads((tmp_path / rule / "metrics.json").read_text())["results"]["simmf"]
    for g in got.values():
        assert np.isfinite(g["min_ade_1"]) and g["min_ade_3"] <= g["min_ade_1"] + 1e-9
    r = runner.invoke(app, ["evaluate", "--checkpoint", ck, "--data", str(dataset), "--out", str(tmp_path / "x"),
                            "--mode-selection", "nms"])
    assert r.exit_code == 2 and "eval_selection" in r.output
    # the endpoint selection with best of 1 and 2 from their own decodes: with one pool (16) the picks are nested,
    # so the 1-, 2- and 4-mode decodes' errors can only fall; best of all 4 is the same decode with or without
    for name, extra in (("ep", ["--decode-per-n", "1,2"]), ("ep_one", [])):
        r = runner.invoke(app, ["evaluate", "--checkpoint", ck, "--data", str(dataset), "--out", str(tmp_path / name),
                                "--max-samples", "3", "--pictures", "1", "--baselines", "cv", "--modes", "4",
                                "--mode-selection", "endpoints", "--selection-pool", "16", *extra])
        assert r.exit_code == 0, r.output
        got[name] = json.loads((tmp_path / name / "metrics.json").read_text())["results"]
    assert set(got["ep"]) == {"simmf", "constant_velocity"}  # the N-mode decodes are folded into their model
    ep = got["ep"]["simmf"]
    assert ep["min_ade_1"] >= ep["min_ade_2"] - 1e-9 >= ep["min_ade_5"] - 2e-9  # best of 5 = of all 4 modes
    assert ep["min_ade_5"] == pytest.approx(got["ep_one"]["simmf"]["min_ade_5"])  # all 4: the same decode
    r = runner.invoke(app, ["evaluate", "--checkpoint", ck, "--data", str(dataset), "--out", str(tmp_path / "x"),
                            "--modes", "4", "--decode-per-n", "1,4"])
    assert r.exit_code == 2 and "--decode-per-n" in r.output and "1..3" in r.output


def test_compatibility_warnings_name_the_recorded_dataset_dt_and_types() -> None:
    from simmf.compat import compatibility_warnings
    from simmf.sources.synthetic import generate_scene

    p = Predictor.pretrained(num_modes=2)
    sc = generate_scene(3, SyntheticConfig(layout="intersection"))
    assert p.dataset == "synthetic"
    assert compatibility_warnings(p.model.config, p.train_config, sc, p.dataset) == []
    other = dataclasses.replace(sc, source="interaction")
    (w,) = compatibility_warnings(p.model.config, p.train_config, other, p.dataset)
    assert "'synthetic'" in w and "'interaction'" in w
    ped = Predictor.pretrained("eth_ucy", num_modes=2)  # pedestrians only, 0.4 s
    ws = compatibility_warnings(ped.model.config, ped.train_config, sc, ped.dataset)
    assert len(ws) == 3 and "dt 0.5 s differs" in ws[1] and "VEHICLE" in ws[2], ws


def test_cli_user_errors_are_one_line(tmp_path: Path) -> None:
    r = runner.invoke(app, ["show", str(tmp_path / "missing")])
    assert r.exit_code == 2 and "error" in r.output and "Traceback" not in r.output
    (tmp_path / "bad.ckpt").write_bytes(b"garbage")
    r = runner.invoke(app, ["evaluate", "--checkpoint", str(tmp_path / "bad.ckpt"), "--data", str(tmp_path),
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "error" in r.output
    r = runner.invoke(app, ["train", "--config", "tiny", "--data", str(tmp_path / "empty")])
    assert r.exit_code == 2 and "manifest" in r.output
    r = runner.invoke(app, ["train", "--config", "tiny", "trainer.nope=1"])
    assert r.exit_code == 2 and "nope" in r.output


@pytest.mark.slow
def test_ddp_two_process_cpu_gloo(dataset: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PL_DISABLE_FORK": "1"}
    cmd = [sys.executable, "-m", "simmf.cli", "train", "--config", "tiny", "--data", str(dataset), "--out",
           str(tmp_path / "ddp"), "--devices", "2", "--strategy", "ddp", "trainer.max_epochs=1"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=420, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    ck = read_checkpoint(tmp_path / "ddp" / "checkpoints" / "last.ckpt")
    assert ck["simmf"]["train_config"]["trainer"]["devices"] == 2
    # 16 samples / (2 processes x 4 per batch) = 2 steps per epoch on each rank
    assert ck["global_step"] == 2


def test_bundled_pretrained_model_predicts() -> None:
    from simmf.sources.synthetic import generate_scene

    p = Predictor.pretrained(num_modes=3)
    sc = generate_scene(11, SyntheticConfig(layout="arterial"))
    out = p.predict(sc, 10)
    assert len(out.agent_ids) == len(sc.valid_at(10)) > 0
    np.testing.assert_allclose(out.probabilities.sum(1), 1.0, atol=1e-5)
    # a trained model's most likely mode is far better than standing still for moving vehicles
    fut = sc.positions[out.agent_index, 11:11 + p.horizon_steps]
    ok = sc.valid[out.agent_index, 11:11 + p.horizon_steps].all(1) & (sc.speeds[out.agent_index, 10] > 3)
    err = np.linalg.norm(out.most_likely()[ok] - fut[ok], axis=-1).mean()
    still = np.linalg.norm(sc.positions[out.agent_index, 10][ok, None] - fut[ok], axis=-1).mean()
    assert err < 0.5 * still


def test_presets_ship_inside_the_package() -> None:
    """Train and model presets live under simmf/ (package data), so a non-editable install has them."""
    import simmf
    from simmf.model.config import preset_dir
    from simmf.training.config import train_preset_dir

    pkg = Path(simmf.__file__).resolve().parent
    for d, names in ((train_preset_dir(), {"synthetic", "demo", "eth_ucy", "interaction", "nuscenes_mini"}),
                     (preset_dir(), {"simmf", "scept", "wo_T", "wo_A"})):
        assert d.resolve().is_relative_to(pkg)
        assert names <= {p.stem for p in d.glob("*.yaml")}
    text = (pkg.parents[1] / "pyproject.toml").read_text()
    assert '"configs/*/*.yaml"' in text


def test_shipped_train_presets_budget_steps_not_wall_clock() -> None:
    """Variants compared in one table must get the same number of optimisation steps whatever the load:
    no shipped preset stops on wall-clock time; the comparison presets fix max_steps."""
    from simmf.training.config import load_train_config, train_preset_dir

    for p in sorted(train_preset_dir().glob("*.yaml")):
        cfg = load_train_config(p.stem)
        assert cfg.trainer.max_time_s is None, p.name
        if p.stem in ("demo", "eth_ucy", "interaction", "nuscenes_mini"):
            assert cfg.trainer.max_steps > 0, p.name


def test_diagnose_latents_cli_on_a_small_trained_model(trained: Path, dataset: Path, tmp_path: Path) -> None:
    import math

    r = runner.invoke(app, ["diagnose-latents", "--checkpoint", str(trained / "checkpoints" / "last.ckpt"),
                            "--data", str(dataset), "--split", "train", "--samples", "3", "--modes", "3",
                            "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "prior entropy" in r.output and "endpoint spread" in r.output
    d = json.loads((tmp_path / "latents.json").read_text())
    s_len, ln_k = d["latent_steps"], d["ln_k"]
    assert ln_k == pytest.approx(math.log(d["num_categories"]))
    assert len(d["prior_entropy_per_step"]) == len(d["kl_per_step"]) == s_len
    assert all(0.0 <= v <= ln_k + 1e-5 for v in d["prior_entropy_per_step"])
    assert all(v >= 0.0 for v in d["kl_per_step"])
    assert d["all"]["agents"] == d["agents"] == sum(t["agents"] for t in d["by_type"].values())
    assert d["all"]["endpoint_spread_median_m"] >= 0 and len(d["all"]["flip_shift_median_m_per_step"]) == s_len
    fde = d["all"]["best_of_n_fde_m"]
    assert set(fde) == {"prior", "random", "posterior"} and d["all"]["best_of_n_fde_agents"] > 0
    assert all(v is not None and v >= 0 for v in fde.values())
    assert 1.0 <= d["all"]["distinct_own_latents_top_n_mean"] <= 3.0  # --modes 3
    assert "taken by: prior" in r.output
    assert d["encoding_std_across_agents"] > 0 and d["encoding_abs_mean"] > 0
    assert len(d["category_win_share"]) == len(d["category_mean_endpoint_m"]) == d["num_categories"]
    assert sum(d["category_win_share"]) == pytest.approx(1.0) and min(d["category_win_share"]) >= 0
    assert "serves best" in r.output
    assert (tmp_path / "modes.png").stat().st_size > 0


def test_category_usage_matches_a_per_agent_loop(trained: Path, dataset: Path) -> None:
    """The winner category (own first latent of the best of the top-N joint modes by final displacement) and
    the per-category mean endpoint, against explicit loops over agents and modes."""
    import numpy as np
    import torch

    from simmf.cliques.former import CliqueFormer
    from simmf.evaluation.latents import _batch_numbers
    from simmf.model import build_clique_batch
    from simmf.sources.dataset_dir import DatasetDir
    from simmf.training.checkpoint import load_checkpoint

    model, tc = load_checkpoint(str(trained / "checkpoints" / "last.ckpt"))
    model.eval()
    ds = DatasetDir(dataset)
    sid = ds.scene_ids("train")[0]
    sc = ds.load("train", sid)
    t = model.config.time.history_frames
    batch = build_clique_batch(sc, t, CliqueFormer(tc.clique_config()).form(sc, t).clique_ids, model.config)
    n, k = 3, model.config.latent.num_categories
    torch.manual_seed(0)
    with torch.no_grad():
        got = _batch_numbers(model, batch, n)
        torch.manual_seed(0)
        x, e = model.encode(batch)
        dec = model._decode(batch, x, e, n, 0, train=False)
    order = torch.argsort(dec.score_p, dim=1, descending=True, stable=True)[:, :n]
    end_sum, count = np.zeros((k, 2)), np.zeros(k)
    for a in range(dec.targets.numel()):
        c, slot = int(dec.clique_of[a]), int(dec.slot_of[a])
        best, best_cat = float("inf"), -1
        for j in order[c].tolist():
            if not bool(torch.isfinite(dec.score_p[c, j])):
                continue
            cat = int(dec.zseq[c, j, 0, slot])
            p = dec.traj[a, j, -1, :2]
            end_sum[cat] += p.numpy()
            count[cat] += 1
            err = float(torch.linalg.vector_norm(p - batch.fut[dec.targets[a], -1, :2]))
            if err < best:
                best, best_cat = err, cat
        want = best_cat if bool(batch.fut_mask[dec.targets[a], -1]) else -1
        assert int(got["winner_category"][a]) == want
    np.testing.assert_allclose(got["category_count"][0], count)
    np.testing.assert_allclose(got["category_end_sum"][0], end_sum, rtol=1e-5, atol=1e-5)


def test_shipped_demo_checkpoint_carries_modes(dataset: Path) -> None:
    """The issue's done-when on the bundled synthetic model: its top-5 modes end apart (median endpoint
    spread of vehicles >= 0.5 m) and flipping the first latent step moves the endpoint; its prior ranks
    modes better than random ones (best of 5 by prior below best of 5 random)."""
    from simmf.evaluation.latents import diagnose_latents
    from simmf.sources.dataset_dir import DatasetDir
    from simmf.training.checkpoint import load_checkpoint

    model, tc = load_checkpoint(str(files("simmf") / "resources" / "synthetic_simmf.ckpt"))
    d = diagnose_latents(model, DatasetDir(dataset), "train", tc.clique_config(), 12, 5, 0)
    veh = d["by_type"]["VEHICLE"]
    assert veh["agents"] >= 20
    assert veh["endpoint_spread_median_m"] >= 0.5, veh
    assert veh["flip_shift_median_m_per_step"][0] >= 0.5, veh
    fde = d["all"]["best_of_n_fde_m"]
    assert fde["prior"] < fde["random"], fde


def test_flip_hypotheses_change_one_slot_at_one_step() -> None:
    import torch

    from simmf.evaluation.latents import _flip_hypotheses

    top = torch.tensor([[[0, 1], [2, 0]]])  # one clique, 2 latent steps, 2 slots, K = 3
    h = _flip_hypotheses(top, 3)
    assert h.shape == (1, 2 * 2 * 2, 2, 2)
    diff = (h != top[:, None]).sum((-1, -2))
    assert (diff == 1).all()  # every hypothesis differs from the top sequence in exactly one place
    assert h[0, 0].tolist() == [[1, 1], [2, 0]] and h[0, 3].tolist() == [[0, 1], [1, 0]]


def test_records_cli_collects_seeds_and_refuses_mismatches(tmp_path: Path) -> None:
    from simmf.evaluation.results import read_records

    proto = {"split": "test", "scored_agents": 7}
    files = []
    for k, v in enumerate((1.0, 2.0, 4.5)):
        f = tmp_path / f"m{k}.json"
        f.write_text(json.dumps({"protocol": proto, "results": {
            "simmf": {"num_modes": 10, "min_ade_1": v, "fde3@4s": 2 * v}, "constant_velocity": {"min_ade_1": 3.0}}}))
        files.append(str(f))
    out = tmp_path / "r.json"
    r = runner.invoke(app, ["records", *files, "--results", str(out), "--benchmark", "demo", "--suffix", "+prefix"])
    assert r.exit_code == 0, r.output
    recs = {(x.method, x.metric): x for x in read_records(out)}
    a = recs[("simmf+prefix", "min_ade_1")]
    assert a.value == pytest.approx(2.5) and a.std == pytest.approx(np.std([1.0, 2.0, 4.5], ddof=1))
    assert a.seeds == (1.0, 2.0, 4.5) and a.modes == "joint" and a.scored_agents == 7 and a.split == "test"
    assert recs[("constant_velocity+prefix", "min_ade_1")].modes == "single"
    assert recs[("simmf+prefix", "fde3@4s")].value == pytest.approx(5.0)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"results": {}}))
    r = runner.invoke(app, ["records", files[0], str(bad), "--results", str(out), "--benchmark", "demo"])
    assert r.exit_code != 0 and "bad.json" in r.output and "protocol" in r.output
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"protocol": {**proto, "scored_agents": 8}, "results": {"simmf": {}}}))
    r = runner.invoke(app, ["records", files[0], str(other), "--results", str(out), "--benchmark", "demo"])
    assert r.exit_code != 0 and "other.json" in r.output and "differ" in r.output


def test_cliques_per_batch_probes_every_sample_whatever_the_training_seed(dataset: Path) -> None:
    """``data.cliques_per_batch``: the batch size is round(cliques / mean cliques per sample) over every training
    sample (a brute-force count here), the same for every training seed; a seeded probe of fewer samples is
    reproducible per probe seed."""
    import numpy as np

    from simmf.training.data import CliqueSampleDataset, samples_per_batch

    tc = load_train_config("tiny", [f"data.root={dataset}", "data.cliques_per_batch=64"])
    ds = CliqueSampleDataset(str(dataset), "train", tc.model_config(), tc.clique_config(), 2)
    counts = []
    for s in ds.index.samples:
        ids = ds.cliques(ds.scene(s.scene_id), s.t)
        counts.append(len(np.unique(ids[ids >= 0])))
    want = max(1, round(64 / float(np.mean(counts))))
    assert samples_per_batch(ds, 64) == want
    assert samples_per_batch(ds, 64, probe=0, seed=5) == want  # probing everything ignores the seed
    assert samples_per_batch(ds, 64, probe=len(ds) + 10) == want
    assert samples_per_batch(ds, 64, probe=5, seed=1) == samples_per_batch(ds, 64, probe=5, seed=1)
    cfgs = [load_train_config("tiny", [f"data.root={dataset}", "data.cliques_per_batch=64", f"trainer.seed={k}"])
            for k in (0, 2)]
    assert all(c.data.cliques_probe_samples == 0 and c.data.cliques_probe_seed == 0 for c in cfgs)
    with pytest.raises(Exception, match="cliques_probe_samples"):
        load_train_config("tiny", ["data.cliques_probe_samples=-1"])
