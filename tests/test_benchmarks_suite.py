"""Fast checks of the benchmark suite (``benchmarks/``): slope guides, the summary builder of
``run_all.py`` and the core measurement of ``bench_training.py`` on a tiny scene."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))

import bench_training
import plots
import run_all

# ----------------------------------------------------------------------------------------------- plots


def test_slope_guide_passes_through_anchor_with_the_given_exponent() -> None:
    assert plots.slope_guide([1, 10, 100], 1.0, 2.0, 2.0) == pytest.approx([2.0, 200.0, 20000.0])
    assert plots.slope_guide([50, 100], 50.0, 0.1, 1.0) == pytest.approx([0.1, 0.2])
    with pytest.raises(ValueError, match="positive"):
        plots.slope_guide([1, 2], 0.0, 1.0, 1.0)


def test_loglog_slope_recovers_linear_and_quadratic_growth() -> None:
    x = [16, 64, 256, 1024]
    assert plots.loglog_slope(x, [3e-3 * v for v in x]) == pytest.approx(1.0)
    assert plots.loglog_slope(x, [1e-6 * v**2 for v in x]) == pytest.approx(2.0)
    assert plots.loglog_slope([16], [1.0]) is None
    assert plots.loglog_slope([16, 16], [1.0, 2.0]) is None
    assert plots.loglog_slope([0, 10, 100], [5.0, 1.0, 10.0]) == pytest.approx(1.0)  # x = 0 ignored


def test_loglog_figure_draws_series_and_guides(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = plots.Series("a", [10, 100], [1e-3, 1e-2])
    b = plots.Series("b", [10, 100], [1e-2, 1.0], "s--", "C3")
    fig, ax = plt.subplots()
    plots.draw_loglog(ax, [a, b], "t", "agents", "s", anchor=b)
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels == ["a", "b", "∝ n (linear)", "∝ n^2 (quadratic)"]
    quad = ax.get_lines()[3]
    assert np.asarray(quad.get_ydata()).tolist() == pytest.approx([1e-2, 1.0])  # through b's first point, slope 2
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    plt.close(fig)
    out = plots.loglog_figure(tmp_path / "p.png", [{"series": [a], "title": "t", "xlabel": "x", "ylabel": "y"}])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------------------------- summary
def fake_results() -> dict[str, dict[str, Any]]:
    from simmf.cliques.former import STAGES

    cl_rows = [{"map": "M", "agents": n, "candidate_pairs": 10 * n, "edges": 3 * n, "us_per_candidate_pair": 2.0,
                "time_s": {"distance": 1e-5 * n, "all": 2e-5 * n}, "peak_mib": {"all": 0.01 * n},
                "stages_all_s": {k: 1e-6 * n for k in STAGES}, "criteria_all_s": 7e-6 * n,
                "cliques": n // 2, "max_clique": 4} for n in (50, 200, 800)]
    cl_rows[1] |= {"reference_s": 8.0, "speedup_vs_reference": 2000.0, "reference_equal": True,
                   "partition_quality": {"agglomerate": {"kept_share": 0.5, "cut_strong": 9, "strong": 20},
                                         "louvain": {"kept_share": 0.4, "cut_strong": 10, "strong": 20},
                                         "louvain_partition_s": 0.05, "kept_share_ratio": 1.25,
                                         "cut_strong_ratio": 0.9}}
    real_rows = [{"dataset": "waymo", "scene": "s", "agents": 100, "time_s": {"distance": 2e-3, "all": 5e-3},
                  "stages_all_s": {k: 1e-4 for k in STAGES} | {"barrier": 2e-3}, "reference_equal": True}]
    inf_rows = [{"agents": n, "modes": m, "preset": p, "predict_ms": (2.0 if p == "simmf" else 1.0) * n * m / 16,
                 "predict_ms_per_agent": 0.1, "peak_mb": 1.0, "clique_ms": 2.0}
                for n in (16, 64) for m in (1, 10) for p in ("simmf", "scept")]
    tr_rows = [{"agents": n, "preset": p, "samples": 2, "step_ms": (30.0 if p == "simmf" else 20.0) * n / 16,
                "cliques_per_s": 100.0, "agents_per_s": 120.0, "batch_ms": 5.0, "cliques_per_s_with_batch": 90.0,
                "peak_mib": 12.5} for n in (16, 64) for p in ("simmf", "scept")]
    pp_rows = [{"dataset": "toy", "scenes": 4, "agents": 40, "load_scenes_per_s": 10.0, "preprocess_w1_s": 0.5,
                "preprocess_w1_scenes_per_s": 8.0, "cache_bytes": 2_000_000}]
    mach = {"python": "3.11.7", "platform": "Linux-test", "cpus": 2}
    return {
        "cliques": {"benchmark": "cliques", "date": "2026-12-13T12:00:00+00:00", "map": "toy map", "machine": mach,
                    "repeats": 3, "rows": cl_rows, "targets_ms": {"200": 10.0}, "strong_alpha": 2.0,
                    "exponents": {"M": {"all": 1.0, "distance": 1.0}}, "real_rows": real_rows,
                    "real_skipped": ["nuscenes: not present"]},
        "inference": {"benchmark": "inference", "date": "2026-12-13T12:05:00+00:00", "rows": inf_rows,
                      "environment": {"torch": "2.x", "device": "cpu", "threads": 1, "repeats": 5}},
        "training": {"benchmark": "training", "date": "2026-12-13T12:10:00+00:00", "quick": True, "rows": tr_rows,
                     "environment": {"torch": "2.x", "device": "cpu", "threads": 1, "repeats": 2,
                                     "samples_per_batch": 2}},
        "preprocess": {"benchmark": "preprocess", "machine": mach, "repeats": 1, "workers": [1], "rows": pp_rows,
                       "skipped": ["other: not present"]},
    }


def test_build_summary_has_one_section_per_benchmark_with_machine_and_date() -> None:
    text = run_all.build_summary(fake_results())
    for title, _ in run_all.SECTIONS.values():
        assert f"## {title}" in text
    assert text.index("Clique formation") < text.index("Inference") < text.index("Training") < text.index("Preproc")
    assert "Measured: 2026-12-13T12:00:00+00:00; machine: platform Linux-test, cpus 2, python 3.11.7" in text
    assert "Measured: 2026-12-13T12:10:00+00:00 (--quick)" in text
    assert "Measured: not recorded in the JSON" in text  # preprocess has no date
    assert "| M | 200 | 2,000 | 600 | 2.0 | 4.0 | 10 | 2.00 | 2.0 | 100 (4) | 8.00 | 2000x | yes |" in text
    assert "| M | 800 | 8,000 | 2,400 | 8.0 | 16.0 | - |" in text and "| - | - | - |" in text  # no reference
    assert "| M | 1.00 | 1.00 | - |" in text  # log-log growth exponents
    assert "| M | 200 | 0.5000 / 0.4000 | 1.250 | 9 / 10 of 20 | 0.900 | 0.2 / 50.0 |" in text  # partition quality
    assert "| waymo | 1 | 100 / 100 | 5.0 / 5.0 | 2.0 / 2.0 | barrier 2.0 ms (100 agents) | 1 / 1 |" in text
    assert "- skipped nuscenes: not present" in text
    assert "| 64 | 10 | 80.0 | 40.0 | 2.00 |" in text  # simmf / scept latency ratio
    assert "| 16 | 2 | 30.0 / 20.0 | 1.50 |" in text  # training step ratio
    assert "| toy | 4 | 40 | 10.0 | 8.0 (0.50 s) | 2.00 |" in text
    assert "- skipped other: not present" in text


def test_build_summary_reports_run_status_unknown_and_broken_results() -> None:
    res = fake_results()
    res["training"]["rows"][0].pop("step_ms")  # an older / broken JSON
    res["extra"] = {"rows": [{}, {}]}
    info = {"cliques": {"exit_code": 0, "wall_s": 3.0}, "training": {"exit_code": 1, "wall_s": 2.0},
            "newbench": {"exit_code": 2, "wall_s": 1.0}}
    text = run_all.build_summary(res, info)
    assert "This run: 3 benchmark(s) in 6 s." in text
    assert "**Failed in this run: training, newbench**" in text
    assert "This run: ok in 3.0 s." in text and "This run: FAILED (exit 1) in 2.0 s." in text
    assert "Not run now: the JSON is from an earlier run." in text  # inference
    assert "Could not summarise training.json (KeyError" in text
    assert "## extra" in text and "(2 rows; no summary table" in text
    assert "## newbench" in text and "No result file." in text


def test_write_summary_merges_json_files(tmp_path: Path) -> None:
    for name, res in fake_results().items():
        (tmp_path / f"{name}.json").write_text(json.dumps(res))
    (tmp_path / "training_time.png").write_bytes(b"png")
    assert run_all.main(["--summary-only", "--results", str(tmp_path)]) == 0
    md = (tmp_path / "summary.md").read_text()
    merged = json.loads((tmp_path / "summary.json").read_text())
    assert set(merged["results"]) == {"cliques", "inference", "training", "preprocess"}
    assert merged["results"]["training"]["rows"][0]["step_ms"] == 30.0 and merged["run"] == {}
    assert "Plot: training_time.png" in md and "Plot: cliques_time.png" not in md
    (tmp_path / "cliques.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"cliques\.json: not valid JSON"):
        run_all.load_results(tmp_path, ["cliques"])


# ----------------------------------------------------------------------------------------------- training
def test_sample_times_fit_history_and_horizon() -> None:
    assert bench_training.sample_times(18, 8, 8, 2, 2) == [7, 9]
    assert bench_training.sample_times(18, 8, 8, 2, 5) == [7, 9]  # only two fit
    with pytest.raises(ValueError, match="no timestep"):
        bench_training.sample_times(10, 8, 8, 1, 1)


def test_measure_scene_times_steps_and_counts_cliques() -> None:
    import torch

    from simmf.cliques import CliqueConfig, form_cliques
    from simmf.sources.synthetic import build_map, populate_scene
    from simmf.training.config import OptimConfig

    torch.set_num_threads(1)
    scene = populate_scene(build_map("town", nx=2, ny=2), 6, 0, num_timesteps=18)
    times = [7, 9]
    trainees = bench_training.make_trainees(("simmf", "scept"), OptimConfig(), torch.device("cpu"))
    rows = bench_training.measure_scene(scene, times, trainees, repeats=1, device=torch.device("cpu"))
    by = {r["preset"]: r for r in rows}
    assert set(by) == {"simmf", "scept"}
    for p, r in by.items():
        expected = sum(form_cliques(scene, t, CliqueConfig.preset(p)).num_cliques for t in times)
        assert r["cliques"] == r["cliques_formed"] == expected > 0
        assert r["step_ms"] > 0 and r["clique_ms"] > 0 and r["build_ms"] > 0
        assert r["batch_ms"] == pytest.approx(r["clique_ms"] + r["build_ms"])
        assert r["cliques_per_s"] == pytest.approx(r["cliques"] / (r["step_ms"] / 1e3))
        assert r["agents_per_s"] == pytest.approx(r["targets"] / (r["step_ms"] / 1e3))
        assert r["peak_mib"] is not None and r["peak_mib"] >= 0
        assert math.isfinite(r["loss_last"]) and r["samples"] == 2 and r["agents"] == scene.num_agents
    assert by["simmf"]["step_ratio_vs_scept"] == pytest.approx(by["simmf"]["step_ms"] / by["scept"]["step_ms"])
    assert by["scept"]["step_ratio_vs_scept"] == pytest.approx(1.0)
    assert by["simmf"]["batch_ratio_vs_scept"] == pytest.approx(by["simmf"]["batch_ms"] / by["scept"]["batch_ms"])
    assert trainees[0].steps == 3  # warm-up, one timed step, one memory step
    md = bench_training.markdown({"rows": rows, "notes": [], "environment": {
        "torch": "t", "device": "cpu", "threads": 1, "cpu_count": 2, "load_average_at_end": None, "repeats": 1,
        "samples_per_batch": 2, "sample_stride": 2, "train_config": "synthetic",
        "optimizer": {"lr": 3e-3, "grad_clip_norm": 1.0}, "parameters": {}}})
    assert md.count("\n| 6 | s") == 2


def test_readme_blocks_are_regenerated_from_the_results() -> None:
    res = fake_results()
    readme = "intro\n<!-- bench:cliques -->\nold table\n<!-- /bench:cliques -->\nmiddle\n<!-- bench:nothing -->x"
    new, done = run_all.readme_blocks(readme, res)
    assert done == ["cliques"]
    assert new.startswith("intro\n<!-- bench:cliques -->\nMeasured: 2026-12-13T12:00:00+00:00")
    assert "old table" not in new and "| M | 200 | 2,000 |" in new
    assert new.endswith("<!-- /bench:cliques -->\nmiddle\n<!-- bench:nothing -->x")
    assert run_all.readme_blocks(new, res)[0] == new  # idempotent


def test_clique_target_verdicts_count_the_maps_that_meet_each_target() -> None:
    import bench_cliques

    def row(m: str, n: int, cpu_ms: float, **kw: Any) -> dict[str, Any]:
        return {"map": m, "agents": n, "cpu_s": {"all": cpu_ms / 1e3}, "time_s": {"all": 1.0}, **kw}

    report = {"targets_ms": {"200": 10.0, "1000": 100.0},
              "rows": [row("A", 200, 8.0, speedup_vs_reference_cpu=60.0, reference_equal=True),
                       row("B", 200, 20.0, speedup_vs_reference_cpu=40.0, reference_equal=True),
                       row("A", 1000, 90.0), row("B", 1000, 99.0)],
              "exponents": {"A": {"all_cpu": 1.3}, "B": {"all_cpu": 1.25}}}
    v = bench_cliques.target_verdicts(report)
    assert v[0] == "200 agents, ≤ 10 ms: 8.0–20.0 ms (met on 1 of 2)."
    assert v[1] == "1,000 agents, ≤ 100 ms: 90.0–99.0 ms (met on every map)."
    assert v[2].startswith("Growth exponent from 200 agents up, ≤ 1.2: 1.25–1.30 (met on no map)")
    assert "40–60× (met on 1 of 2); results equal to the reference on every map." in v[3]
    report["rows"][1]["reference_equal"] = False
    assert "**not equal**" in bench_cliques.target_verdicts(report)[3]


def test_model_floor_and_operator_shares_of_one_predictor_call() -> None:
    import torch

    import bench_inference
    from simmf.cliques.config import CliqueConfig
    from simmf.model import SIMMF, load_model_config
    from simmf.predictor import Predictor

    torch.manual_seed(0)
    pred = Predictor(SIMMF(load_model_config("simmf")), CliqueConfig.preset("simmf"), num_modes=2)
    scene = bench_inference.make_scene(8, 0)[0]
    t = bench_inference.busiest_t(scene, pred.history_steps)
    shares = bench_inference.model_op_shares(pred, scene, t, top=3)
    assert len(shares) == 4 and list(shares)[-1] == "other"
    assert sum(shares.values()) == pytest.approx(1.0) and min(shares.values()) >= 0.0
    every = bench_inference.model_op_shares(pred, scene, t, top=1000)
    assert every["other"] == pytest.approx(0.0, abs=1e-9) and "addmm" in every  # the linear layers' products
    assert bench_inference.model_gflop(pred, scene, t) > 0.0
