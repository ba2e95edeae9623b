"""Real-data benchmarks (simmf.evaluation.benchmarks): tables from known inputs, and one tiny end-to-end
run per command on the real samples in ../shared/data (skipped when absent)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from conftest import shared_data_dir
from simmf.cli import app
from simmf.evaluation.benchmarks import (
    DATASET_BENCHMARKS,
    ETH_UCY_PUBLISHED,
    HEADLINE_K,
    NUSCENES_MINI_BENCH_SPLITS,
    PAPER_NUSCENES_TABLE2,
    eth_ucy_table,
    headline_table,
    run_dataset_benchmark,
    run_eth_ucy,
)


def _cells(md: str, first: str) -> list[str]:
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == first:
            return cells
    raise AssertionError(f"no row {first!r} in\n{md}")


def test_eth_ucy_table_averages_and_published_rows() -> None:
    per_scene = {s: {"results": {"m": {"min_ade_20": a, "min_fde_20": f}}}
                 for s, a, f in (("eth", 0.5, 1.0), ("zara1", 0.3, 0.6))}
    md = eth_ucy_table(per_scene, ["eth", "zara1"])
    assert _cells(md, "**m** (this repo)") == ["**m** (this repo)", "0.50/1.00", "0.30/0.60", "0.40/0.80"]
    fixed = "Trajectron++ after the velocity-leak fix (its issue #53)"
    e, z = ETH_UCY_PUBLISHED[fixed]["eth"], ETH_UCY_PUBLISHED[fixed]["zara1"]
    assert _cells(md, fixed)[-1] == f"{(e[0] + z[0]) / 2:.2f}/{(e[1] + z[1]) / 2:.2f}"


def test_eth_ucy_table_labels_external_predictions() -> None:
    per_scene = {"zara1": {"results": {"scept#s0": {"min_ade_20": 0.3, "min_fde_20": 0.6},
                                       "scept_original#s0": {"min_ade_20": 0.25, "min_fde_20": 0.5},
                                       "scept_original#s1": {"min_ade_20": 0.27, "min_fde_20": 0.52}}}}
    md = eth_ucy_table(per_scene, ["zara1"], external={"scept_original"})
    assert _cells(md, "**scept** (this repo)")[1] == "0.30/0.60"
    assert _cells(md, "**scept_original** (external predictions, mean of 2 seeds)")[1] == "0.26/0.51"


def _fake_eval(names: list[str]) -> dict[str, Any]:
    res = {}
    for i, n in enumerate(names):
        r: dict[str, Any] = {f"fde3@{h}s": 0.1 * (i + 1) * h for h in (1, 2, 3, 4)}
        r |= {f"min_ade_{HEADLINE_K}": 0.5 + i, f"min_fde_{HEADLINE_K}": 1.0 + i, f"mac_{HEADLINE_K}": 10.0 * i,
              "collision_rate": 0.01 * i}
        res[n] = r
    return {"results": res}


def test_headline_table_known_values_and_reference() -> None:
    md = headline_table(_fake_eval(["a", "b"]), DATASET_BENCHMARKS["nuscenes-mini"])
    assert _cells(md, "b") == ["b", "0.20", "0.40", "0.60", "0.80", "1.50", "2.00", "10.00", "1.00"]
    simmf_ref = "SIMMF, best of 3 (SIMMF paper)"
    assert _cells(md, simmf_ref)[1:] == [f"{PAPER_NUSCENES_TABLE2[simmf_ref][h]:.2f}" for h in ("1s", "2s", "3s", "4s")]
    md3 = headline_table(_fake_eval(["a"]), DATASET_BENCHMARKS["interaction"])  # 3 s horizon, no reference rows
    assert "FDE@4s" not in md3 and "FDE@3s" in md3 and "SIMMF paper" not in md3


def test_nuscenes_mini_splits_are_the_official_mini_scenes() -> None:
    from simmf.sources.scenarionet import NUSCENES_MINI_SPLITS

    assert set(NUSCENES_MINI_BENCH_SPLITS["test"]) == set(NUSCENES_MINI_SPLITS["mini_val"])
    assert set(NUSCENES_MINI_BENCH_SPLITS["train"]) | set(NUSCENES_MINI_BENCH_SPLITS["val"]) == set(
        NUSCENES_MINI_SPLITS["mini_train"])
    assert not set(NUSCENES_MINI_BENCH_SPLITS["train"]) & set(NUSCENES_MINI_BENCH_SPLITS["val"])


def test_per_n_decodes_replace_the_best_of_n_of_their_forecaster() -> None:
    from simmf.evaluation.benchmarks import _Inference, _merge_per_n

    res = {"a": {"min_ade_5": 1.0, "min_fde_5": 2.0, "min_ade_20": 0.5, "collision_rate": 0.2},
           "a/5": {"min_ade_5": 0.8, "min_fde_5": 1.5, "min_ade_20": 9.0, "collision_rate": 9.0},
           "a/1": {"min_ade_1": 0.9, "collision_rate": 0.1, "collision_rate_weighted": 9.0, "fde1@1s": 0.3},
           "cv": {"min_ade_5": 3.0}}
    _merge_per_n(res, _Inference())
    assert "a/5" in res  # off: untouched
    _merge_per_n(res, _Inference(decode_per_n=True))
    # only what the N best modes define comes from the N-mode decode: best of N (N = 5), the top-1 world (N = 1)
    assert res == {"a": {"min_ade_5": 0.8, "min_fde_5": 1.5, "min_ade_20": 0.5, "collision_rate": 0.1,
                         "min_ade_1": 0.9, "fde1@1s": 0.3}, "cv": {"min_ade_5": 3.0}}


def test_metric_at_n_names_the_metrics_of_the_best_n_modes() -> None:
    from simmf.evaluation.evaluator import merge_per_n, metric_at_n

    assert metric_at_n("min_ade_5", 5) and metric_at_n("miss_rate_av2_10", 10) and metric_at_n("mac_3", 3)
    assert not metric_at_n("min_ade_5", 1) and not metric_at_n("min_ade_10", 1) and not metric_at_n("_5", 5)
    assert metric_at_n("fde3@4s", 3) and not metric_at_n("fde3@4s", 1) and metric_at_n("fde1@2s", 1)
    assert metric_at_n("collision_rate_excl_gt", 1) and not metric_at_n("collision_rate_weighted", 1)
    assert not metric_at_n("num_modes", 1) and not metric_at_n("seconds_per_sample", 1)
    res = {"m": {"min_ade_3": 2.0, "by_type": {"vehicle": {"min_ade_3": 2.0, "agents": 4}}},
           "m/3": {"min_ade_3": 1.0, "by_type": {"vehicle": {"min_ade_3": 1.0, "agents": 4}}}}
    merge_per_n(res)
    assert res == {"m": {"min_ade_3": 1.0, "by_type": {"vehicle": {"min_ade_3": 1.0, "agents": 4}}}}
    with pytest.raises(ValueError, match="no base forecaster"):
        merge_per_n({"x/5": {}})


def test_unknown_benchmark_is_a_clear_error(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["benchmark", "waymo", "--root", str(tmp_path)])
    assert r.exit_code == 2
    assert "unknown benchmark 'waymo'" in r.output and "nuscenes-mini" in r.output


def test_nuscenes_mini_benchmark_end_to_end(tmp_path: Path) -> None:
    root = shared_data_dir("nuscenes-mini-scenarionet")
    res = run_dataset_benchmark("nuscenes-mini", root, tmp_path, ["scept"], ["trainer.max_steps=2"], eval_stride=8,
                                progress=False)
    ev = res["evaluation"]
    assert set(ev["results"]) == {"scept", "constant_velocity", "ctrv"}
    man = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    test_ids = " ".join(man["splits"]["test"])
    assert "scene-0103" in test_ids and "scene-0916" in test_ids and "scene-0061" not in test_ids
    assert ev["training"]["scept"]["steps"] == 2
    row = _cells(res["markdown"], "constant_velocity")
    cv = ev["results"]["constant_velocity"]
    assert row[4] == f"{cv['fde3@4s']:.2f}" and row[6] == f"{cv['min_fde_6']:.2f}"
    assert cv["min_fde_6"] == pytest.approx(cv["min_fde_1"])  # one mode: best of 6 is the single mode
    saved = json.loads((tmp_path / "nuscenes-mini.json").read_text())
    assert saved["meta"]["preprocess_summary"]["scenes"] == 10
    assert (tmp_path / "report.md").read_text().count("nuscenes-mini headline") == 1
    assert (tmp_path / "fde_vs_horizon.png").stat().st_size > 0


def test_nuscenes_mini_seeds_run_apart_then_collected(tmp_path: Path) -> None:
    """``only_seed=k`` trains seed k alone (parallel processes); the call without it reuses both seeds."""
    from simmf.evaluation.results import read_records, select

    root = shared_data_dir("nuscenes-mini-scenarionet")
    kw: dict = {"eval_stride": 16, "max_eval_samples": 6, "progress": False, "seeds": 2}
    one = run_dataset_benchmark("nuscenes-mini", root, tmp_path, ["scept"], ["trainer.max_steps=2"], only_seed=1,
                                **kw)
    assert "training seed 1" in one["markdown"]
    assert not (tmp_path / "seed0").exists() and (tmp_path / "seed1" / "metrics.json").is_file()
    assert not (tmp_path / "nuscenes-mini.json").exists()  # the tables wait for every seed
    run_dataset_benchmark("nuscenes-mini", root, tmp_path, ["scept"], ["trainer.max_steps=2"], only_seed=0, **kw)
    seed_fde = [json.loads((tmp_path / f"seed{k}" / "metrics.json").read_text())["results"]["scept"]["fde3@4s"]
                for k in (0, 1)]
    stamp = (tmp_path / "seed1" / "metrics.json").stat().st_mtime_ns
    results = tmp_path / "nuscenes_mini.json"
    # the collecting call reuses both seeds: a training override that would change them is not applied
    run_dataset_benchmark("nuscenes-mini", root, tmp_path, ["scept"], ["trainer.max_steps=3"], results=results,
                          command="test", **kw)
    assert (tmp_path / "seed1" / "metrics.json").stat().st_mtime_ns == stamp
    (rec,) = select(read_records(results), method="scept", modes="joint", metric="fde3@4s")
    assert rec.seeds == pytest.approx(tuple(seed_fde)) and rec.train_steps == 2
    with pytest.raises(ValueError, match=r"only_seed must be in 0\.\.1"):
        run_dataset_benchmark("nuscenes-mini", root, tmp_path, ["scept"], only_seed=2, **kw)


def test_eth_ucy_only_seed_trains_that_seed_and_reuse_scores_all(tmp_path: Path) -> None:
    root = shared_data_dir("eth-ucy")
    kw: dict = {"progress": False, "max_eval_samples": 10, "per_agent_modes": False, "seeds": 2}
    one = run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=2"], only_seed=1, **kw)
    assert one["per_scene"] == {} and "training seed 1 only" in one["markdown"]
    runs = tmp_path / "train" / "hotel" / "scept"
    assert (runs / "seed1" / "train_result.json").is_file() and not (runs / "seed0").exists()
    both = run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=2"], reuse_checkpoints=True, **kw)
    tr = both["per_scene"]["hotel"]["training"]
    assert tr["scept#s1"]["reused"] and not tr["scept#s0"].get("reused")
    assert {"scept#s0", "scept#s1"} <= set(both["per_scene"]["hotel"]["results"])


def test_eth_ucy_benchmark_end_to_end_seeds_records_and_reuse(tmp_path: Path) -> None:
    from simmf.evaluation.results import read_records, select

    root = shared_data_dir("eth-ucy")
    results = tmp_path / "results" / "eth_ucy.json"
    res = run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=2"], progress=False,
                      max_eval_samples=20, seeds=2, results=results, command="test")
    r = res["per_scene"]["hotel"]["results"]
    assert set(r) == {"scept#s0", "scept#s1", "scept_per_agent#s0", "scept_per_agent#s1", "constant_velocity"}
    assert r["constant_velocity"]["min_ade_20"] == pytest.approx(r["constant_velocity"]["min_ade_1"])
    assert r["scept#s0"]["min_ade_20"] <= r["scept#s0"]["min_ade_5"] + 1e-9 <= r["scept#s0"]["min_ade_1"] + 2e-9
    assert not math.isnan(r["scept#s0"]["min_fde_20"])
    assert "**scept** (this repo, mean of 2 seeds)" in res["markdown"]
    assert (tmp_path / "eth_ucy_fde.png").stat().st_size > 0
    rec = json.loads((tmp_path / "train" / "hotel" / "scept" / "seed1" / "train_result.json").read_text())
    assert rec["steps"] == 2 and rec["threads"] >= 1
    # one record per number: mean and sample std of the per-seed values
    recs = read_records(results)
    joint = select(recs, split="hotel", method="scept", modes="joint", metric="min_fde_20")
    assert len(joint) == 1
    seeds = [r["scept#s0"]["min_fde_20"], r["scept#s1"]["min_fde_20"]]
    assert joint[0].seeds == pytest.approx(tuple(seeds)) and joint[0].value == pytest.approx(sum(seeds) / 2)
    assert joint[0].std == pytest.approx(abs(seeds[0] - seeds[1]) / math.sqrt(2))
    assert joint[0].train_steps == 2 and joint[0].scored_agents == res["per_scene"]["hotel"]["protocol"][
        "scored_agents"]
    assert select(recs, method="constant_velocity", modes="single", metric="min_ade_1")
    assert {x.metric for x in recs} == {f"min_{m}_{n}" for m in ("ade", "fde") for n in (1, 5, 20)}
    again = run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=50"], progress=False,
                        max_eval_samples=20, per_agent_modes=False, reuse_checkpoints=True)
    r2 = again["per_scene"]["hotel"]
    assert r2["training"]["scept#s0"]["reused"] and r2["training"]["scept#s0"]["steps"] == 2  # not retrained
    assert set(r2["results"]) == {"scept#s0", "constant_velocity"}
    assert r2["results"]["scept#s0"]["min_ade_20"] == pytest.approx(r["scept#s0"]["min_ade_20"])
    # inference switches on the same checkpoint: N = 1 and 5 decoded on their own, coverage selection; the
    # records take best of 1 and 5 from those decodes and best of 20 from the 20-mode one
    per_n = tmp_path / "per_n.json"
    cov = run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=50"], progress=False,
                      max_eval_samples=20, per_agent_modes=False, reuse_checkpoints=True, mode_selection="coverage",
                      selection_pool=64, decode_per_n=True, results=per_n)["per_scene"]["hotel"]["results"]
    assert set(cov) == {"scept#s0", "constant_velocity"}
    assert cov["scept#s0"]["min_ade_1"] == pytest.approx(r["scept#s0"]["min_ade_1"])  # the first pick is the same
    recs5 = read_records(per_n)
    for metric, src in (("min_ade_5", "scept#s0"), ("min_fde_20", "scept#s0"), ("min_ade_1", "scept#s0")):
        (rec5,) = select(recs5, method="scept", modes="joint", metric=metric)
        assert rec5.value == pytest.approx(cov[src][metric])


def test_reuse_resumes_a_run_killed_part_way_and_keeps_a_finished_one(tmp_path: Path) -> None:
    """A checkpoint without train_result.json short of the step budget is resumed, not scored as it stands."""
    from simmf.training.checkpoint import read_checkpoint

    root = shared_data_dir("eth-ucy")
    kw: dict = {"progress": False, "per_agent_modes": False, "seeds": 2, "only_seed": 0, "reuse_checkpoints": True}
    run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=2"], **kw)
    run = tmp_path / "train" / "hotel" / "scept" / "seed0"
    (run / "train_result.json").unlink()  # as if killed after its last checkpoint
    stamp = (run / "checkpoints" / "last.ckpt").stat().st_mtime_ns
    run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=2"], **kw)
    # budget spent: reused as it stands, neither retrained nor resumed
    assert not (run / "train_result.json").exists()
    assert (run / "checkpoints" / "last.ckpt").stat().st_mtime_ns == stamp
    run_eth_ucy(root, tmp_path, ["hotel"], ["scept"], ["trainer.max_steps=3"], **kw)
    assert json.loads((run / "train_result.json").read_text())["steps"] == 3
    assert int(read_checkpoint(run / "checkpoints" / "last.ckpt")["global_step"]) == 3
