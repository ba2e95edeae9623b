"""Machine-written results records: mean ± std over seeds, merge by key, strict JSON, table rendering."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from simmf.evaluation.results import Record, from_seeds, merge_records, read_records, render_table

FIELDS = dict(benchmark="eth_ucy", scored_agents=10, train_steps=100, train_wall_s=1.0, threads=1, date="d",
              command="c")


def _rec(split: str, method: str, metric: str, seeds: list[float], modes: str = "joint") -> Record:
    return from_seeds(seeds, split=split, method=method, modes=modes, metric=metric, **FIELDS)  # type: ignore[arg-type]


def test_from_seeds_mean_and_sample_std() -> None:
    r = _rec("zara1", "scept", "min_fde_20", [1.0, 2.0, 3.0])
    assert r.value == pytest.approx(2.0) and r.std == pytest.approx(1.0) and r.seeds == (1.0, 2.0, 3.0)
    assert _rec("zara1", "scept", "min_fde_20", [0.5]).std == 0.0
    with pytest.raises(ValueError, match="modes"):
        _rec("zara1", "scept", "min_fde_20", [0.5], modes="marginal")


def test_merge_replaces_same_key_keeps_others_and_writes_strict_json(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    merge_records(path, [_rec("zara1", "scept", "min_fde_20", [1.0]), _rec("eth", "scept", "min_fde_20", [2.0])])
    merge_records(path, [_rec("zara1", "scept", "min_fde_20", [0.9, 1.1]), _rec("zara1", "cv", "min_fde_20",
                                                                                 [float("nan")], "single")])
    recs = read_records(path)
    assert len(recs) == 3
    z = [r for r in recs if r.split == "zara1" and r.method == "scept"]
    assert len(z) == 1 and z[0].value == pytest.approx(1.0) and len(z[0].seeds) == 2
    text = path.read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))  # no NaN / Infinity
    assert math.isnan(next(r for r in recs if r.method == "cv").value)


def test_render_table_cells_come_from_records() -> None:
    recs = [_rec("zara1", "scept", "min_fde_20", [0.5, 0.7]), _rec("zara1", "scept", "min_ade_20", [0.25])]
    md = render_table(recs, [("scept", {"method": "scept"}), ("simmf", {"method": "simmf"})],
                      [("minADE_20", {"metric": "min_ade_20"}), ("minFDE_20", {"metric": "min_fde_20"})])
    lines = md.splitlines()
    assert lines[2] == "| scept | 0.250 | 0.600 ± 0.141 |"
    assert lines[3] == "| simmf | – | – |"


def test_malformed_results_file_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.json"
    p.write_text('{"records": [{"benchmark": "x"}]}')
    with pytest.raises(ValueError, match="record 0 is malformed"):
        read_records(p)


def test_readme_results_blocks_are_rendered_from_the_results_files() -> None:
    """Every results block of the rendered documents equals what scripts/render_results.py makes of results/*.json."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("render_results", root / "scripts" / "render_results.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert "README.md" in mod.DOCUMENTS
    for doc in mod.DOCUMENTS:
        text = (root / doc).read_text()
        assert text.count("<!-- results:") >= 1, doc
        assert mod.render(text, root / "results") == text, f"{doc} is out of date: run python scripts/render_results.py"


def _renderer():  # type: ignore[no-untyped-def]
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("render_results_targets", root / "scripts" / "render_results.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_targets_scorecard_verdicts_follow_the_seed_spread(tmp_path: Path) -> None:
    """A gap counts only beyond the combined std: the same means give "met" with tight seeds and "not met"
    with wide ones; the collapse ratio and the ablation rule read the records they name."""
    mod = _renderer()

    def demo(spread: float) -> list[Record]:
        def r(method: str, metric: str, mean: float) -> Record:
            return from_seeds([mean - spread, mean, mean + spread], benchmark="demo", split="test", method=method,
                              modes="joint", metric=metric, scored_agents=5, train_steps=250, train_wall_s=1.0,
                              threads=1, date="d", command="c")
        return [r("simmf", "fde3@4s", 1.0), r("scept", "fde3@4s", 1.5), r("simmf", "min_fde_1", 2.0),
                r("scept", "min_fde_1", 2.5), r("simmf", "min_ade_10", 0.7), r("simmf", "min_ade_1", 1.0),
                r("wo_T", "fde3@4s", 0.8)]

    for spread, verdict in ((0.05, "| met |"), (0.5, "| not met |")):
        res = tmp_path / f"s{spread}"
        (res / "diagnostics").mkdir(parents=True)
        merge_records(res / "demo.json", demo(spread))
        merge_records(res / "ablation_synthetic.json", demo(spread))
        rows = mod.issue_targets(res).splitlines()
        beats = [x for x in rows if x.startswith("| Demo: simmf beats scept")]
        assert len(beats) == 1 and beats[0].endswith(verdict), beats
        ratio = next(x for x in rows if x.startswith("| Demo: simmf minADE_10"))
        assert "0.70 (3 seeds)" in ratio and ratio.endswith("| met |")
        abl = next(x for x in rows if x.startswith("| Ablations, synthetic"))
        # wo_T at 0.8 against simmf at 1.0: better beyond a spread of 0.05 m, within noise at 0.5 m
        assert ("not met: wo_T better" in abl) == (spread < 0.1), abl
    empty = mod.issue_targets(tmp_path / "none")  # no records: no row claims anything about them
    assert "Demo:" not in empty and "Ablations" not in empty and "ETH/UCY" not in empty
