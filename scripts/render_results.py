"""Render the results tables of README.md and docs/ETH_UCY.md from the committed, machine-written ``results/*.json``.

Each table sits between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in one of :data:`DOCUMENTS` and is
rewritten from the records (``simmf.evaluation.results``); no number in those blocks is typed by hand.
The speed/memory blocks ``<!-- bench:NAME -->`` are rewritten too, by ``benchmarks/run_all.py``'s renderer
from ``benchmarks/results/*.json``.

    python scripts/render_results.py          # rewrite the blocks in README.md and docs/ETH_UCY.md
    python scripts/render_results.py --check  # exit 1 if a document is not what the results files give
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

from simmf.evaluation.benchmarks import SCEPT_ORIGINAL_ETH_UCY, SCEPT_ORIGINAL_SCORED_AGENTS
from simmf.evaluation.results import Record, fmt_mean_std, read_records, render_table, select

ROOT = Path(__file__).resolve().parents[1]
#: The markdown files (relative to the repository root) whose results blocks this script renders.
DOCUMENTS = ("README.md", "docs/ETH_UCY.md")


#: The ETH/UCY runs made with the agglomerated cliques, before the ``eth_ucy`` preset took ScePT's clique split
#: (``split_method: scept``); the analyses made on them (CVaR scope, ranking loss, mode selection, the first
#: simmf-vs-scept runs) read them from here.
AGGLOMERATE = Path("diagnostics") / "eth_ucy_agglomerate.json"

#: The row label of the current calibration run (``results/eth_ucy.json``).
NOW_LABEL = ("`scept` preset (this repo): ScePT's clique split, policy wiring, pedestrian schedules, tracking term "
             "and pedestrian frame")
#: The calibration run before ScePT's pedestrian schedules joined the ``eth_ucy`` train preset (γ centre 3000, width
#: 1000; collision weight 1 -> 2; batch size from the 64-sample probe): ``results/eth_ucy.json`` until then.
CAL_WIRING = Path("diagnostics") / "eth_ucy_cal_wiring.json"
#: That run's row label where it is the reference (the simmf comparisons made with the same preset).
WIRING_LABEL = "`scept` preset (this repo), ScePT's clique split and policy wiring"

#: The calibration run of the scept preset before ScePT's policy wiring (``policy.static_context``,
#: ``policy.guide_h0_latent``) joined the ``eth_ucy`` train preset.
BEFORE_WIRING = Path("diagnostics") / "eth_ucy_cal_before_wiring.json"

#: Other full-budget calibration runs of the scept preset (probes of one switch, then earlier runs, newest
#: first), each (results file, row label): drawn under the current one (``results/eth_ucy.json``) in
#: :func:`eth_ucy_calibration`; a missing file or split is skipped.
#: The calibration command with ``model_overrides.policy.guide_output=velocity_residual`` (3 seeds, batch sizes from
#: every training sample).
GUIDE_VELOCITY_RESIDUAL = Path("diagnostics") / "eth_ucy_cal_guide_velocity_residual.json"

#: The calibration run before ScePT's tracking term joined the ``eth_ucy`` train preset (``results/eth_ucy.json``
#: until then, without its learning curve): the preset the probes of ScePT's "as it runs" behaviours were added to.
BEFORE_TRACKING = "eth_ucy_cal_scept_no_collision.json"

#: The preset now, ScePT's pedestrian frame (``encoder.pedestrian_world_axes``) included: the same runs as
#: ``results/eth_ucy.json`` (without the learning curve), as they were probed before the frame joined the preset.
NOW_WORLD_AXES = "eth_ucy_now_world_axes.json"
#: The calibration run before ScePT's pedestrian frame joined the preset (ScePT's tracking term in; learning curve
#: included): ``results/eth_ucy.json`` until then.
BEFORE_FRAME = "eth_ucy_now_tracking_scept.json"

CALIBRATION_OTHERS: tuple[tuple[Path, str], ...] = (
    (Path("diagnostics") / BEFORE_FRAME,
     "`scept` preset before ScePT's pedestrian frame (heading-aligned frames; ScePT's tracking term in)"),
    (Path("diagnostics") / BEFORE_TRACKING,
     "`scept` preset before ScePT's tracking term (its schedules, no collision term; tracking averaged over every "
     "decoded mode)"),
    (CAL_WIRING, "`scept` preset before ScePT's pedestrian schedules (γ centre 3000, collision 1 → 2; batch size "
                 "from a 64-sample probe; N-mode decodes only at N = 20)"),
    (GUIDE_VELOCITY_RESIDUAL,
     "the preset with `policy.guide_output=velocity_residual` (the guide integrates velocity offsets; probe)"),
    (Path("diagnostics") / "eth_ucy_cal_batch_rule.json",
     "the preset with the batch size from every training sample (the rule now; probe)"),
    (Path("diagnostics") / "eth_ucy_cal_ped_world_axes.json",
     "the preset before the schedules with `encoder.pedestrian_world_axes=true` (probe)"),
    (BEFORE_WIRING, "`scept` preset before the policy wiring (its policy reads the history encoding)"),
    (Path("diagnostics") / "eth_ucy_cal_init10.json",
     "the preset before the policy wiring, with `latent.potential_init_scale=10` (probe)"),
    (AGGLOMERATE, "`scept` preset, agglomerated cliques (before)"),
)


def _one(recs: list[Record], **where: object) -> Record | None:
    hit = select(recs, **where)
    return hit[0] if hit else None


def _pair(recs: list[Record], n: int, where: dict[str, object], digits: int = 3) -> str:
    a = _one(recs, metric=f"min_ade_{n}", **where)
    f = _one(recs, metric=f"min_fde_{n}", **where)
    return f"{fmt_mean_std(a, digits)} / {fmt_mean_std(f, digits)}"


def _calibration_row(recs: list[Record], split: str, label: str, orig: dict[int, tuple[float, float]],
                     method: str = "scept") -> str | None:
    """One row of :func:`eth_ucy_calibration`: the ``method`` preset's joint-mode records of ``split`` in ``recs``
    against the original ScePT's ``orig`` (None without records)."""
    where: dict[str, object] = {"split": split, "method": method, "modes": "joint"}
    r20 = _one(recs, metric="min_fde_20", **where)
    if r20 is None:
        return None
    ratios = []
    for n in (5, 20):
        a, f = (_one(recs, metric=f"min_{m}_{n}", **where) for m in ("ade", "fde"))
        ratios.append(f"{a.value / orig[n][0]:.2f}, {f.value / orig[n][1]:.2f}" if a and f else "–")
    wall = f"{r20.train_wall_s / 60:.0f}" if r20.train_wall_s else "–"
    return "| " + " | ".join([split, label, *[_pair(recs, n, where) for n in (1, 5, 20)], f"{r20.scored_agents:,}",
                              str(r20.train_steps), wall, str(r20.threads or "–"), *ratios]) + " |"


def eth_ucy_calibration(results: Path) -> str:
    """The scept preset (ours, joint modes, end of the step budget; with ScePT's clique split and, before, with
    agglomerated cliques) next to the original ScePT."""
    now = [r for r in read_records(results / "eth_ucy.json") if not r.curve]
    others = [([r for r in read_records(results / path) if not r.curve], label)
              for path, label in CALIBRATION_OTHERS if (results / path).is_file()]
    head = ["split", "model", "N = 1 minADE / minFDE", "N = 5", "N = 20", "scored agents", "steps",
            "train wall (min)", "threads", "ours / original at N = 5 (ADE, FDE)", "at N = 20"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for split, orig in SCEPT_ORIGINAL_ETH_UCY.items():
        rows = [_calibration_row(now, split, NOW_LABEL, orig),
                *[_calibration_row(recs, split, label, orig) for recs, label in others]]
        if rows[0] is None:
            continue
        lines.extend(r for r in rows if r is not None)
        lines.append("| " + " | ".join([
            split, "original ScePT (NVlabs code, this machine type)",
            *[f"{orig[n][0]:.3f} / {orig[n][1]:.3f}" for n in (1, 5, 20)],
            f"{SCEPT_ORIGINAL_SCORED_AGENTS[split]:,}", "1274", "39", "~1.6 cores", "1.00, 1.00", "1.00, 1.00"]) + " |")
    return "\n".join(lines)


#: simmf at the calibration's full budget with the presets of now (ScePT's clique split and policy wiring).
SIMMF_FULL_WIRING = Path("diagnostics") / "eth_ucy_simmf_full_wiring.json"


def eth_ucy_simmf_full_wiring(results: Path) -> str:
    """simmf at the full budget with the current ``eth_ucy`` preset (:data:`SIMMF_FULL_WIRING`), the scept preset's
    calibration run before the pedestrian schedules (:data:`CAL_WIRING`) and the original ScePT, in the
    calibration table's columns."""
    path = results / SIMMF_FULL_WIRING
    if not path.is_file():
        return "- Not run yet."
    simmf = [r for r in read_records(path) if not r.curve]
    now = [r for r in read_records(results / CAL_WIRING) if not r.curve]
    head = ["split", "model", "N = 1 minADE / minFDE", "N = 5", "N = 20", "scored agents", "steps",
            "train wall (min)", "threads", "model / original at N = 5 (ADE, FDE)", "at N = 20"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    verdicts: list[str] = []
    for split, orig in SCEPT_ORIGINAL_ETH_UCY.items():
        one = _one(simmf, split=split, method="simmf", modes="joint", metric="min_fde_20")
        if one is None:
            continue
        n = len(one.seeds)
        label = f"`simmf` (ScePT's clique split and policy wiring), {n} seed{'s' * (n > 1)}"
        row = _calibration_row(simmf, split, label, orig, method="simmf")
        assert row is not None
        lines.append(row)
        ref_one = _one(now, split=split, method="scept", modes="joint", metric="min_fde_20")
        ref = _calibration_row(now, split, f"{WIRING_LABEL}, {len(ref_one.seeds) if ref_one else 0} seeds", orig)
        if ref is not None:
            lines.append(ref)
        lines.append("| " + " | ".join([
            split, "original ScePT (NVlabs code, this machine type)",
            *[f"{orig[n][0]:.3f} / {orig[n][1]:.3f}" for n in (1, 5, 20)],
            f"{SCEPT_ORIGINAL_SCORED_AGENTS[split]:,}", "1274", "39", "~1.6 cores", "1.00, 1.00", "1.00, 1.00"]) + " |")
        if n > 1:  # a verdict per number against the scept preset's seeds: only where the gap exceeds the spread
            words = []
            for k in (1, 5, 20):
                for metric in (f"min_ade_{k}", f"min_fde_{k}"):
                    a = _one(simmf, split=split, method="simmf", modes="joint", metric=metric)
                    b = _one(now, split=split, method="scept", modes="joint", metric=metric)
                    if a is not None and b is not None:
                        words.append(f"{metric} {_gap(a, b)}")
            verdicts.append(f"- **{split}, simmf against the scept preset**: " + "; ".join(words) + ".")
    return "\n".join(lines) + ("\n\n" + "\n".join(verdicts) if verdicts else "")


def eth_ucy_variants(results: Path) -> str:
    """Every model variant on every split run with the agglomerated cliques (:data:`AGGLOMERATE`), joint and
    per-agent modes, best of 20 (mean ± std)."""
    recs = [r for r in read_records(results / AGGLOMERATE) if not r.curve]
    splits = sorted({r.split for r in recs}, key=lambda s: (s == "average", s))
    rows = []
    for method, modes in sorted({(r.method, r.modes) for r in recs}):
        steps = sorted({r.train_steps for r in select(recs, method=method, modes=modes) if r.train_steps})
        trained = f", {'/'.join(str(x) for x in steps)} steps" if steps else ""
        label = f"{method} ({modes.replace('_', '-')} modes{trained})" if modes != "single" else method
        rows.append((label, {"method": method, "modes": modes}))
    cols = [(f"{s} minADE_20", {"split": s, "metric": "min_ade_20"}) for s in splits]
    cols += [(f"{s} minFDE_20", {"split": s, "metric": "min_fde_20"}) for s in splits]
    return render_table(recs, rows, cols)


def _before_after(recs: list[Record], column: str, rows: tuple[tuple[str, str], ...]) -> str:
    """One row per split and ``(label, method)`` of ``rows``: best of 1 / 5 / 20 (joint modes) and steps."""
    lines = [f"| split | {column} | N = 1 minADE / minFDE | N = 5 | N = 20 | steps |", "|---|---|---|---|---|---|"]
    for split in SCEPT_ORIGINAL_ETH_UCY:
        for label, method in rows:
            where: dict[str, object] = {"split": split, "method": method, "modes": "joint"}
            one = _one(recs, metric="min_ade_1", **where)
            if one is None:
                continue
            lines.append(f"| {split} | {label} | " + " | ".join(_pair(recs, n, where) for n in (1, 5, 20))
                         + f" | {one.train_steps} |")
    return "\n".join(lines)


def eth_ucy_cvar_scope(results: Path) -> str:
    """The scept preset with the CVaR re-weighting taken per clique (the run before ``loss.cvar_scope``,
    ``results/diagnostics/eth_ucy_scept_clique_cvar.json``) and per agent (ScePT's, the current preset)."""
    recs = [*read_records(results / "diagnostics" / "eth_ucy_scept_clique_cvar.json"),
            *[r for r in read_records(results / AGGLOMERATE) if not r.curve]]
    return _before_after(recs, "CVaR taken per", (("clique (before)", "scept_clique_cvar"),
                                                  ("agent (ScePT's)", "scept")))


def eth_ucy_ranking(results: Path) -> str:
    """The scept preset (ScePT's loss, ``results/eth_ucy.json``) and the same with the mode-ranking
    cross-entropy (``loss.ranking_weight: 1``, ``results/diagnostics/eth_ucy_scept_ranking.json``)."""
    now = [r for r in read_records(results / AGGLOMERATE) if not r.curve]
    ranked = [r for r in read_records(results / "diagnostics" / "eth_ucy_scept_ranking.json") if not r.curve]
    recs = [*now, *[dataclasses.replace(r, method="scept_ranking") for r in ranked if r.method == "scept"]]
    return _before_after(recs, "loss", (("ScePT's (the preset)", "scept"),
                                        ("+ mode ranking, `loss.ranking_weight=1`", "scept_ranking")))


def eth_ucy_selection(results: Path) -> str:
    """The calibrated scept checkpoints (no retraining) under three inference-time mode selections: the
    benchmark's default (``results/eth_ucy.json``), ScePT's evaluation protocol (N decoded for each N,
    Hamming rule over a 256-candidate pool) and the same with coverage selection
    (``results/diagnostics/eth_ucy_selection_{hamming,coverage}.json``), next to the original ScePT."""
    now = [r for r in read_records(results / AGGLOMERATE) if not r.curve]
    recs = list(now)
    rows = [("top N of 20 by probability, Hamming ≥ 2, pool 3N (the default)", "scept")]
    for rule, label in (("hamming", "N decoded per N, Hamming ≥ 2, pool 256 (ScePT's protocol)"),
                        ("coverage", "N decoded per N, coverage, pool 256")):
        path = results / "diagnostics" / f"eth_ucy_selection_{rule}.json"
        if path.is_file():
            recs += [dataclasses.replace(r, method=f"scept_{rule}") for r in read_records(path) if r.method == "scept"]
            rows.append((label, f"scept_{rule}"))
    table = _before_after(recs, "mode selection at inference", tuple(rows))
    orig = "; ".join(f"{sp}: " + ", ".join(f"N = {n} {v[0]:.3f} / {v[1]:.3f}" for n, v in o.items())
                     for sp, o in SCEPT_ORIGINAL_ETH_UCY.items())
    return f"{table}\n\nOriginal ScePT (same criterion-1 agents): {orig}."


def _compare_seeded(arms: tuple[tuple[str, list[Record]], tuple[str, list[Record]]]) -> str:
    """Two arms (label, joint-mode records of one method trained with several seeds) side by side: mean ± std
    of best of 1 / 5 / 20, then a verdict per metric: an arm is better only when the gap exceeds the
    combined std (:func:`_combined_std`), else "within noise"."""
    (la, ra), (lb, rb) = arms
    lines = ["| split | arm | steps | seeds | N = 1 minADE / minFDE | N = 5 | N = 20 |",
             "|---|---|---|---|---|---|---|"]
    splits = sorted({r.split for r in [*ra, *rb]}, key=lambda sp: (sp != "zara1", sp))
    verdicts = []
    for split in splits:
        for label, recs in arms:
            one = _one(recs, split=split, metric="min_fde_20")
            if one is not None:
                lines.append(f"| {split} | {label} | {one.train_steps} | {len(one.seeds)} | "
                             + " | ".join(_pair(recs, n, {"split": split}) for n in (1, 5, 20)) + " |")
        verdicts += _verdicts(split, (la, ra), (lb, rb))
    return "\n".join(lines) + "\n\n" + "; ".join(verdicts) + "."


def _verdicts(split: str, a_arm: tuple[str, list[Record]], b_arm: tuple[str, list[Record]]) -> list[str]:
    """Per best-of-N metric of ``split``: which of two seeded arms is better, only where the gap exceeds the
    combined std (:func:`_combined_std`), else "within noise"."""
    (la, ra), (lb, rb) = a_arm, b_arm
    out = []
    for n in (1, 5, 20):
        for metric in (f"min_ade_{n}", f"min_fde_{n}"):
            a, b = _one(ra, split=split, metric=metric), _one(rb, split=split, metric=metric)
            if a is None or b is None:
                continue
            gap, spread = a.value - b.value, _combined_std(a, b)
            word = (f"{la} better" if gap < 0 else f"{lb} better") if abs(gap) > spread else "within noise"
            out.append(f"{split} {metric}: {word} ({gap:+.3f} m; combined std {spread:.3f})")
    return out


def _compare_files(results: Path, a: tuple[str, ...], b: tuple[str, ...], splits: tuple[str, ...] = ("zara1",),
                   method: str = "scept") -> str:
    """The ``method`` preset's joint-mode records of ``splits`` in two files of ``results/diagnostics``, each
    ``(row label, file name)``, ``(row label, file name, method)`` or ``(row label, file name, method, modes)``,
    side by side with a verdict per metric (:func:`_compare_seeded`)."""
    arms = []
    for label, name, *own in (a, b):
        path = results / "diagnostics" / name
        want = own[0] if own else method
        modes = own[1] if len(own) > 1 else "joint"
        recs = [r for r in read_records(path) if r.method == want and r.modes == modes and not r.curve
                and r.split in splits] if path.is_file() else []
        if not recs:
            return "- Not run yet."
        arms.append((label, recs))
    return _compare_seeded((arms[0], arms[1]))


def eth_ucy_potential_init(results: Path) -> str:
    """The scept preset with ScePT's clique split, 250 steps on zara1, 3 seeds: default potential
    initialisation (the scept arm of ``results/diagnostics/eth_ucy_seeds.json``) against output layers x 10
    (``latent.potential_init_scale=10``, ``results/diagnostics/eth_ucy_potential_init.json``)."""
    return _compare_files(results, ("default initialisation", "eth_ucy_seeds.json"),
                          ("`potential_init_scale=10`", "eth_ucy_potential_init.json"))


def eth_ucy_frozen_middle(results: Path) -> str:
    """The scept preset at ``potential_init_scale=10``, 250 steps on zara1, 3 seeds, with all layers trained
    (``results/diagnostics/eth_ucy_potential_init.json``) against ScePT's untrained middle layers
    (``latent.potential_frozen_middle``, ``policy.head_frozen_middle``;
    ``results/diagnostics/eth_ucy_frozen_middle.json``)."""
    return _compare_files(results, ("all layers trained", "eth_ucy_potential_init.json"),
                          ("middle layers frozen (ScePT's)", "eth_ucy_frozen_middle.json"))


def eth_ucy_simmf_kl_weight(results: Path) -> str:
    """simmf at ``potential_init_scale=10``, 250 steps on zara1, 3 seeds, with the preset's KL weight schedule
    (0 -> 100; the simmf arm of ``results/diagnostics/eth_ucy_seeds_init10.json``) against the schedule's end
    divided by its 3 latent steps (``loss.kl.end=33.333``; ``results/diagnostics/eth_ucy_simmf_kl33.json``)."""
    return _compare_files(results, ("KL weight 0 → 100", "eth_ucy_seeds_init10.json"),
                          ("KL weight 0 → 33.3", "eth_ucy_simmf_kl33.json"), method="simmf")


def eth_ucy_simmf_kl_step_mean(results: Path) -> str:
    """simmf at the preset's initialisation, 250 steps on zara1 and eth, 3 seeds, with the KL of its 3 latent
    steps summed (the simmf arm of ``results/diagnostics/eth_ucy_seeds.json``) against averaged
    (``latent.kl_step_reduction=mean``; ``results/diagnostics/eth_ucy_simmf_klmean.json``)."""
    return _compare_files(results, ("KL summed over latent steps", "eth_ucy_seeds.json"),
                          ("KL averaged over latent steps", "eth_ucy_simmf_klmean.json"), splits=("zara1", "eth"),
                          method="simmf")


def eth_ucy_policy_wiring(results: Path) -> str:
    """The scept preset, 250 steps on zara1 and eth, 3 seeds: our policy wiring (the scept arm of
    ``results/diagnostics/eth_ucy_seeds.json``) against ScePT's (``policy.static_context=false``,
    ``policy.guide_h0_latent=true``; the scept arm of ``results/diagnostics/eth_ucy_seeds_wiring.json``)."""
    return _compare_files(results, ("policy sees the history encoding (ours)", "eth_ucy_seeds.json"),
                          ("ScePT's wiring: history only through the guide", "eth_ucy_seeds_wiring.json"),
                          splits=("zara1", "eth"))


def eth_ucy_ped_world_axes(results: Path) -> str:
    """The scept preset (with ScePT's policy wiring), 250 steps on zara1 and eth, 3 seeds: heading-aligned
    pedestrian frames (the scept arm of ``results/diagnostics/eth_ucy_seeds_wiring.json``) against ScePT's
    world-axis ones (``encoder.pedestrian_world_axes``; ``results/diagnostics/eth_ucy_ped_world_axes.json``)."""
    return _compare_files(results, ("heading-aligned pedestrian frames (ours)", "eth_ucy_seeds_wiring.json"),
                          ("world axes, translation only (ScePT's)", "eth_ucy_ped_world_axes.json"),
                          splits=("zara1", "eth"))


def eth_ucy_tracking_form(results: Path) -> str:
    """The scept preset (with ScePT's policy wiring), 250 steps on zara1 and eth, 3 seeds: our tracking term (mean
    over all decoded modes; the scept arm of ``results/diagnostics/eth_ucy_seeds_wiring.json``) against ScePT's
    (the last decoded column, per-type norm over agents: ``loss.tracking_form=scept``;
    ``results/diagnostics/eth_ucy_tracking_form.json``)."""
    return _compare_files(results, ("tracking averaged over all decoded modes (ours)", "eth_ucy_seeds_wiring.json"),
                          ("tracking from the last decoded mode (ScePT's)", "eth_ucy_tracking_form.json"),
                          splits=("zara1", "eth"))


def eth_ucy_batch_rule(results: Path) -> str:
    """The scept preset at the full budget, 3 seeds: the calibration run before the schedules (:data:`CAL_WIRING`,
    batch sizes from the 64-sample probe seeded by the training seed) against the same with every sample probed (the
    rule now; ``results/diagnostics/eth_ucy_cal_batch_rule.json``)."""
    path = results / "diagnostics" / "eth_ucy_cal_batch_rule.json"
    if not path.is_file():
        return "- Not run yet."
    arms = []
    for label, recs in (("batch size from a 64-sample probe seeded by the training seed (before)",
                         read_records(results / CAL_WIRING)),
                        ("batch size from every training sample (now)", read_records(path))):
        arms.append((label, [r for r in recs if r.method == "scept" and r.modes == "joint" and not r.curve]))
    splits = {r.split for r in arms[1][1]}
    return _compare_seeded(((arms[0][0], [r for r in arms[0][1] if r.split in splits]), arms[1]))


def eth_ucy_guide_output(results: Path) -> str:
    """The scept preset at the full budget, 3 seeds, batch sizes from every training sample: the guide's outputs
    are its waypoints (ScePT's; ``results/diagnostics/eth_ucy_cal_batch_rule.json``) against velocity offsets from
    the current velocity, integrated (``policy.guide_output=velocity_residual``; :data:`GUIDE_VELOCITY_RESIDUAL`)."""
    return _compare_files(results, ("guide outputs the waypoints (ScePT's)", "eth_ucy_cal_batch_rule.json"),
                          ("guide outputs velocity offsets from v0, integrated", GUIDE_VELOCITY_RESIDUAL.name),
                          splits=("zara1", "eth"))


def eth_ucy_simmf_guide_output(results: Path) -> str:
    """simmf, 250 steps on zara1 and eth, 3 seeds (the 250-step runs' batch rule): ScePT's waypoint guide (the simmf
    arm of ``results/diagnostics/eth_ucy_seeds_wiring.json``) against ``policy.guide_output=velocity_residual``
    (``results/diagnostics/eth_ucy_simmf_guide_velocity_residual.json``)."""
    return _compare_files(results, ("guide outputs the waypoints (ScePT's)", "eth_ucy_seeds_wiring.json"),
                          ("guide outputs velocity offsets from v0, integrated",
                           "eth_ucy_simmf_guide_velocity_residual.json"), splits=("zara1", "eth"), method="simmf")


#: The full-budget checkpoints (1,274 steps, 3 seeds) under both inference selections: (label, short label, file
#: in ``results/diagnostics``, method). The endpoint-selection file is written by ``--mode-selection endpoints
#: --selection-pool 64 --decode-per-n --reuse-checkpoints`` on the same checkpoints.
ENDPOINT_ARMS = (
    ("scept preset, ScePT's selection (most likely, Hamming-diverse)", "scept, ScePT's selection",
     "eth_ucy_cal_batch_rule.json", "scept"),
    ("scept preset, endpoint selection", "scept, endpoints", "eth_ucy_endpoints.json", "scept"),
    ("simmf, ScePT's selection", "simmf, ScePT's selection", "eth_ucy_simmf_full_wiring.json", "simmf"),
    ("simmf, endpoint selection", "simmf, endpoints", "eth_ucy_endpoints.json", "simmf"),
)
#: Pairs of :data:`ENDPOINT_ARMS` (indices) with a verdict per metric; the arms compared with the original ScePT.
ENDPOINT_PAIRS = ((3, 1), (1, 0), (3, 2))
ENDPOINT_VS_ORIGINAL = (1, 3)
#: The same with the guide outputting velocity offsets (``policy.guide_output=velocity_residual``): scept at the full
#: budget, and simmf and scept at 250 steps (the 250-step runs' batch rule).
ENDPOINT_ARMS_VRES = (
    ("scept, velocity offsets, 1,274 steps, ScePT's selection", "scept full, ScePT's selection",
     "eth_ucy_cal_guide_velocity_residual.json", "scept"),
    ("scept, velocity offsets, 1,274 steps, endpoint selection", "scept full, endpoints",
     "eth_ucy_endpoints_vres.json", "scept"),
    ("simmf, velocity offsets, 250 steps, ScePT's selection", "simmf 250, ScePT's selection",
     "eth_ucy_simmf_guide_velocity_residual.json", "simmf"),
    ("simmf, velocity offsets, 250 steps, endpoint selection", "simmf 250, endpoints",
     "eth_ucy_endpoints_vres_250.json", "simmf"),
    ("scept, velocity offsets, 250 steps, ScePT's selection", "scept 250, ScePT's selection",
     "eth_ucy_scept_guide_velocity_residual_250.json", "scept"),
    ("scept, velocity offsets, 250 steps, endpoint selection", "scept 250, endpoints",
     "eth_ucy_endpoints_vres_250.json", "scept"),
)
ENDPOINT_PAIRS_VRES = ((1, 0), (3, 5), (3, 2))


#: The same full-budget checkpoints under the two trajectory-space rules: farthest points (``endpoints``) and greedy
#: k-medoids (``medoids``), both after the endpoint medoid, both from a 64-hypothesis beam.
MEDOID_ARMS = (
    ("scept preset, endpoint selection (farthest points)", "scept, farthest points", "eth_ucy_endpoints.json", "scept"),
    ("scept preset, k-medoid selection", "scept, k-medoids", "eth_ucy_medoids.json", "scept"),
    ("simmf, endpoint selection (farthest points)", "simmf, farthest points", "eth_ucy_endpoints.json", "simmf"),
    ("simmf, k-medoid selection", "simmf, k-medoids", "eth_ucy_medoids.json", "simmf"),
)
MEDOID_PAIRS = ((1, 0), (3, 2), (3, 1))


def eth_ucy_endpoint_selection(results: Path, arms_def: tuple[tuple[str, str, str, str], ...] = ENDPOINT_ARMS,
                               pairs: tuple[tuple[int, int], ...] = ENDPOINT_PAIRS,
                               vs_original: tuple[int, ...] = ENDPOINT_VS_ORIGINAL) -> str:
    """Best of 1 / 5 / 20 of checkpoints under ScePT's joint-mode selection and under the endpoint selection
    (``arms_def``: label, short label, file in ``results/diagnostics``, method; default :data:`ENDPOINT_ARMS`),
    with the original ScePT's numbers, verdicts for ``pairs`` and the ``vs_original`` arms against the original."""
    arms: list[tuple[str, str, list[Record]]] = []
    for label, short, name, method in arms_def:
        path = results / "diagnostics" / name
        recs = [r for r in read_records(path) if r.method == method and r.modes == "joint" and not r.curve
                and r.split in SCEPT_ORIGINAL_ETH_UCY] if path.is_file() else []
        if not recs:
            return "- Not run yet."
        arms.append((label, short, recs))
    lines = ["| split | arm | steps | seeds | N = 1 minADE / minFDE | N = 5 | N = 20 |",
             "|---|---|---|---|---|---|---|"]
    notes = []
    for split in sorted({r.split for _, _, recs in arms for r in recs}, key=lambda sp: (sp != "zara1", sp)):
        for label, _, recs in arms:
            one = _one(recs, split=split, metric="min_fde_20")
            if one is not None:
                lines.append(f"| {split} | {label} | {one.train_steps} | {len(one.seeds)} | "
                             + " | ".join(_pair(recs, n, {"split": split}) for n in (1, 5, 20)) + " |")
        orig = SCEPT_ORIGINAL_ETH_UCY[split]
        lines.append(f"| {split} | original ScePT (its code, one run) | 1274 | 1 | "
                     + " | ".join(f"{orig[n][0]:.3f} / {orig[n][1]:.3f}" for n in (1, 5, 20)) + " |")
        for i, j in pairs:
            notes.append(f"**{split}, {arms[i][1]} against {arms[j][1]}**: "
                         + "; ".join(_verdicts(split, (arms[i][1], arms[i][2]), (arms[j][1], arms[j][2]))))
        for _, short, recs in (arms[i] for i in vs_original):
            rel = []
            for n in (1, 5, 20):
                a, f = _one(recs, split=split, metric=f"min_ade_{n}"), _one(recs, split=split, metric=f"min_fde_{n}")
                if a is not None and f is not None:
                    da, df = 100 * (a.value / orig[n][0] - 1), 100 * (f.value / orig[n][1] - 1)
                    rel.append(f"N = {n} {da:+.0f} % / {df:+.0f} %")
            notes.append(f"**{split}, {short} against the original ScePT** (minADE / minFDE): " + ", ".join(rel))
    return "\n".join(lines) + "\n\n" + "\n".join(f"- {n}." for n in notes)


def eth_ucy_guide_output_250(results: Path) -> str:
    """simmf against the scept preset, both with ``policy.guide_output=velocity_residual``, 250 steps on zara1 and
    eth, 3 seeds, the 250-step runs' batch rule (``eth_ucy_simmf_guide_velocity_residual.json`` and
    ``eth_ucy_scept_guide_velocity_residual_250.json`` in ``results/diagnostics``)."""
    return _compare_files(results, ("simmf, velocity offsets", "eth_ucy_simmf_guide_velocity_residual.json", "simmf"),
                          ("scept, velocity offsets", "eth_ucy_scept_guide_velocity_residual_250.json", "scept"),
                          splits=("zara1", "eth"))


#: The 250-step velocity-offset-guide checkpoints of simmf and scept scored with the endpoint selection, joint and per
#: agent (one-agent cliques at inference, up to 20 own modes): zara1 and eth 3 seeds, hotel, univ and zara2 seed 0.
PER_AGENT_VRES = "eth_ucy_five_splits_vres_per_agent.json"


#: The five splits at 250 steps with the velocity-offset guide, one seed (seed 0): hotel, univ and zara2 from their
#: own runs, zara1 and eth as seed 0 of the 3-seed runs. (rule, method, modes) -> file per split group (the
#: per-agent records hold all five splits: the same checkpoints scored with one-agent cliques at inference).
FIVE_SPLITS_BOTH = {
    ("hamming", "scept", "joint"): ("eth_ucy_five_splits_vres.json", "eth_ucy_scept_guide_velocity_residual_250.json"),
    ("hamming", "simmf", "joint"): ("eth_ucy_five_splits_vres.json", "eth_ucy_simmf_guide_velocity_residual.json"),
    ("endpoints", "scept", "joint"): ("eth_ucy_five_splits_vres_endpoints.json", "eth_ucy_endpoints_vres_250.json"),
    ("endpoints", "simmf", "joint"): ("eth_ucy_five_splits_vres_endpoints.json", "eth_ucy_endpoints_vres_250.json"),
    ("endpoints", "scept", "per_agent"): (PER_AGENT_VRES, PER_AGENT_VRES),
    ("endpoints", "simmf", "per_agent"): (PER_AGENT_VRES, PER_AGENT_VRES),
}
FIVE_SPLITS = ("eth", "hotel", "univ", "zara1", "zara2")


def eth_ucy_per_agent(results: Path) -> str:
    """simmf's joint against its per-agent modes on zara1 and eth, 3 seeds (:data:`PER_AGENT_VRES`)."""
    return _compare_files(results, ("simmf, joint modes", PER_AGENT_VRES, "simmf", "joint"),
                          ("simmf, per-agent modes", PER_AGENT_VRES, "simmf", "per_agent"), splits=("zara1", "eth"))


def _rule_label(rule: str) -> str:
    return {"hamming": "ScePT's", "endpoints": "endpoint", "medoids": "k-medoid"}.get(rule, rule)


def _five_split_values(results: Path) -> dict[tuple[str, str, str], dict[str, tuple[float, float]]]:
    """Seed 0's best-of-20 minADE / minFDE per split of each :data:`FIVE_SPLITS_BOTH` arm that has all five."""
    table: dict[tuple[str, str, str], dict[str, tuple[float, float]]] = {}
    for (rule, method, modes), (five, two) in FIVE_SPLITS_BOTH.items():
        vals: dict[str, tuple[float, float]] = {}
        for name, splits in ((five, ("hotel", "univ", "zara2")), (two, ("zara1", "eth"))):
            recs = _records(results / "diagnostics", name)
            for sp in splits:
                a = _one(recs, split=sp, method=method, modes=modes, metric="min_ade_20")
                f = _one(recs, split=sp, method=method, modes=modes, metric="min_fde_20")
                if a is not None and f is not None:
                    vals[sp] = (a.seeds[0], f.seeds[0])
        if set(vals) == set(FIVE_SPLITS):
            table[(rule, method, modes)] = vals
    return table


def eth_ucy_five_splits_both(results: Path) -> str:
    """Best of 20 on the five splits, one seed, 250 steps, the guide outputting velocity offsets, under ScePT's
    selection and the endpoint selection (joint modes; per agent too), with the five-split averages against
    the issue's targets (joint 0.30 / 0.52, per agent 0.27 / 0.46) and leak-fixed Trajectron++ (0.32 / 0.55).
    Seed 0's value of the 3-seed zara1 / eth runs."""
    table = _five_split_values(results)
    if not table:
        return "- Not run yet."
    lines = ["| model, selection, modes | " + " | ".join(FIVE_SPLITS) + " | average |", "|---|" + "---|" * 6]
    for (rule, method, modes), vals in table.items():
        ade = sum(v[0] for v in vals.values()) / 5
        fde = sum(v[1] for v in vals.values()) / 5
        label = f"`{method}`, {_rule_label(rule)} selection, {modes.replace('_', '-')}"
        lines.append(f"| {label} | " + " | ".join(f"{vals[sp][0]:.3f} / {vals[sp][1]:.3f}" for sp in FIVE_SPLITS)
                     + f" | {ade:.3f} / {fde:.3f} |")
    lines.append("| *targets (the SIMMF issue): joint; per agent* | | | | | | 0.30 / 0.52; 0.27 / 0.46 |")
    lines.append("| *leak-fixed Trajectron++ (20 samples)* | | | | | | 0.32 / 0.55 |")
    return "\n".join(lines)


#: ``scripts/eth_ucy_decoder_lab.py``: K-mode winner-takes-all decoders on one agent's history, no full model.
DECODER_LAB = Path("diagnostics") / "eth_ucy_decoder_lab.json"

#: The lab's decoders, in table order, with their row labels (``@world``: windows in world axes, ScePT's frame).
DECODER_LAB_ROWS = (
    ("mlp", "MLP, the waypoints directly"),
    ("guide_position", "the model's guide GRU, outputs the waypoints (ScePT's `guide_output: position`)"),
    ("guide_velocity_residual", "the model's guide GRU, outputs velocity offsets from v0 (`velocity_residual`)"),
    ("scept_single", "ScePT's single-agent path (its encoder, guide, obs-LSTM controller, double integrator, loss)"),
    ("scept_guide", "ScePT's guide alone (the same model's waypoints, no controller)"),
    ("mlp@world", "MLP, **world axes** (ScePT's pedestrian frame)"),
    ("guide_position@world", "the model's guide GRU (waypoints), **world axes**"),
    ("scept_single@world", "ScePT's single-agent path, **world axes**"),
)


def _group_errors_alone(results: Path, split: str, method: str, n: int) -> tuple[str, int] | None:
    """``method``'s best of ``n`` over the agents of ``split`` alone in their clique, from
    ``results/diagnostics/eth_ucy_group_errors.json``: ("ADE ± std / FDE ± std", agents), or None."""
    path = results / "diagnostics" / "eth_ucy_group_errors.json"
    if not path.is_file():
        return None
    body = json.loads(path.read_text())
    if body["split"] != split:
        return None
    g = body["methods"].get(method, {}).get("groups", {}).get("alone")
    if not g or f"min_ade_{n}" not in g:
        return None
    a, f = g[f"min_ade_{n}"], g[f"min_fde_{n}"]
    return f"{a['mean']:.3f} ± {a['std']:.3f} / {f['mean']:.3f} ± {f['std']:.3f}", round(g["agents"]["mean"])


def eth_ucy_decoder_lab(results: Path) -> str:
    """The decoder lab (:data:`DECODER_LAB`): best of K per decoder and split (mean ± std over seeds; ``<split>/alone``
    the agents alone in their clique), with, for scale, the original ScePT's best of 5 and 20 and the scept preset's
    best of 20 (``results/eth_ucy.json``), and for the lone agents both models' best of K from the group errors."""
    recs = read_records(results / DECODER_LAB)
    if not recs:
        return "- Not run yet."
    k = int(recs[0].metric.rsplit("_", 1)[1])
    lines = [f"| split | decoder (K = {k} modes, winner-takes-all) | steps | seeds | minADE_{k} / minFDE_{k} | "
             "test windows | train s per seed |", "|---|---|---|---|---|---|---|"]
    now = [r for r in read_records(results / "eth_ucy.json") if not r.curve and r.method == "scept"
           and r.modes == "joint"]
    for split in sorted({r.split for r in recs}, key=lambda sp: (not sp.startswith("zara1"), sp)):
        for method, label in DECODER_LAB_ROWS:
            a = _one(recs, split=split, method=method, metric=f"min_ade_{k}")
            f = _one(recs, split=split, method=method, metric=f"min_fde_{k}")
            if a is None or f is None:
                continue
            lines.append(f"| {split} | {label} | {a.train_steps} | {len(a.seeds)} | {fmt_mean_std(a)} / "
                         f"{fmt_mean_std(f)} | {a.scored_agents:,} | {a.train_wall_s or 0:.0f} |")
        base = split.removesuffix("/alone")
        if split.endswith("/alone"):
            for method, label in GROUP_ERROR_LABELS.items():
                got = _group_errors_alone(results, base, method, k)
                if got is not None:
                    lines.append(f"| {split} | *for scale:* {label}, best of {k} (all its categories; group errors) | "
                                 f"1274 | 3 | {got[0]} | {got[1]:,} | – |")
            continue
        orig = SCEPT_ORIGINAL_ETH_UCY.get(split)
        if orig is not None:
            lines.append(f"| {split} | *for scale:* original ScePT, best of 5 / best of 20 (joint modes) | 1274 | 1 | "
                         f"{orig[5][0]:.3f} / {orig[5][1]:.3f}; {orig[20][0]:.3f} / {orig[20][1]:.3f} | "
                         f"{SCEPT_ORIGINAL_SCORED_AGENTS[split]:,} | – |")
        cal = [r for r in now if r.split == split]
        if cal:
            lines.append(f"| {split} | *for scale:* the `scept` preset now, best of 20 (joint modes) | "
                         f"{cal[0].train_steps} | {len(cal[0].seeds)} | {_pair(cal, 20, {})} | "
                         f"{cal[0].scored_agents:,} | – |")
    commands = sorted({r.command for r in recs})
    return "\n".join(lines) + "\n\n*" + ("Commands" if len(commands) > 1 else "Command") + ": " + "; ".join(
        f"`{c}`" for c in commands) + ".*"


def eth_ucy_potential_clamp(results: Path) -> str:
    """The scept preset (with ScePT's policy wiring), 250 steps on zara1 and eth, 3 seeds: normalised tables (the
    scept arm of ``results/diagnostics/eth_ucy_seeds_wiring.json``) against ScePT's clamp of the unnormalised
    tables at -9 (``latent.log_potential_clamp=-9``; ``results/diagnostics/eth_ucy_potential_clamp.json``)."""
    return _compare_files(results, ("tables normalised as they are (ours)", "eth_ucy_seeds_wiring.json"),
                          ("unnormalised tables clamped at -9 first (ScePT's)", "eth_ucy_potential_clamp.json"),
                          splits=("zara1", "eth"))


def eth_ucy_ablation(results: Path, seeds_name: str = "eth_ucy_seeds.json",
                     ablation_name: str = "eth_ucy_ablation.json") -> str:
    """simmf, w/o A, w/o T and scept on zara1 and eth, the same data, 250 steps and seeds 0-2 (joint modes): simmf
    and scept from ``results/diagnostics/<seeds_name>``, the ablations from ``<ablation_name>`` (may be the same
    file); each other variant compared with simmf (better only beyond the combined std)."""
    def joint(name: str) -> list[Record]:
        path = results / "diagnostics" / name
        return [r for r in read_records(path) if r.modes == "joint" and not r.curve] if path.is_file() else []

    seeds, abl = joint(seeds_name), joint(ablation_name)
    if not abl:
        return "- Not run yet."
    feats = {"simmf": ("yes", "per 1.6 s"), "wo_A": ("no", "per 1.6 s"), "wo_T": ("yes", "one per horizon"),
             "scept": ("no", "one per horizon")}
    lines = ["| split | variant | attention (A) | latents (T) | steps | seeds | N = 1 minADE / minFDE | N = 5 | "
             "N = 20 | train s per seed |", "|---|---|---|---|---|---|---|---|---|---|"]
    verdicts = []
    for split in ("zara1", "eth"):
        arms = [(m, [r for r in (abl if m.startswith("wo_") else seeds) if r.method == m and r.split == split])
                for m in feats]
        arms = [(m, recs) for m, recs in arms if recs]
        if len(arms) < 2 or arms[0][0] != "simmf":
            continue
        for m, recs in arms:
            one = _one(recs, metric="min_fde_20")
            assert one is not None
            wall = f"{one.train_wall_s:,.0f}" if one.train_wall_s else "–"
            lines.append(f"| {split} | `{m}` | {feats[m][0]} | {feats[m][1]} | {one.train_steps} | {len(one.seeds)} | "
                         + " | ".join(_pair(recs, n, {}) for n in (1, 5, 20)) + f" | {wall} |")
        base = arms[0][1]
        for m, recs in arms[1:]:
            parts = []
            for n in (1, 5, 20):
                for metric in (f"min_ade_{n}", f"min_fde_{n}"):
                    a, b = _one(base, metric=metric), _one(recs, metric=metric)
                    if a is None or b is None:
                        continue
                    gap, spread = b.value - a.value, _combined_std(a, b)
                    word = (f"`{m}` better" if gap < 0 else "`simmf` better") if abs(gap) > spread else "within noise"
                    parts.append(f"{metric} {word} ({gap:+.3f} m; combined std {spread:.3f})")
            verdicts.append(f"{split}, `{m}` vs `simmf`: " + ", ".join(parts))
    return "\n".join(lines) + "\n\n" + "; ".join(verdicts) + "."


SIMMF_FULL = Path("diagnostics") / "eth_ucy_simmf_full.json"


def eth_ucy_simmf_full(results: Path) -> str:
    """simmf (and w/o T) trained with the calibration's full budget (the ``eth_ucy`` train preset, one seed per
    split; ``results/diagnostics/eth_ucy_simmf_full.json``, before the policy wiring) next to our scept preset's
    calibration run of the same wiring (:data:`BEFORE_WIRING`) and the original ScePT; then both learning curves at
    the steps both kept."""
    path = results / SIMMF_FULL
    recs = read_records(path) if path.is_file() else []
    if not [r for r in recs if r.method == "simmf"]:
        return "- Not run yet."
    scept = read_records(results / BEFORE_WIRING)
    head = ["split", "model", "modes", "steps", "N = 1 minADE / minFDE", "N = 5", "N = 20", "train wall (min)",
            "threads"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    curve = ["| split | step | `simmf` N = 20 minADE / minFDE | `scept` N = 20 |", "|---|---|---|---|"]
    for split, orig in SCEPT_ORIGINAL_ETH_UCY.items():
        arms = [(f"`{m}`", [r for r in recs if not r.curve and r.method == m]) for m in ("simmf", "wo_T")]
        arms.append(("`scept` preset before the policy wiring (calibration run)",
                     [r for r in scept if not r.curve and r.method == "scept"]))
        for label, arm in arms:
            for modes in ("joint", "per_agent"):
                where: dict[str, object] = {"split": split, "modes": modes}
                r20 = _one(arm, metric="min_fde_20", **where)
                if r20 is None:
                    continue
                wall = f"{r20.train_wall_s / 60:.0f}" if r20.train_wall_s else "–"
                lines.append("| " + " | ".join([split, label, modes.replace("_", "-"), str(r20.train_steps),
                                                *[_pair(arm, n, where) for n in (1, 5, 20)], wall,
                                                str(r20.threads or "–")]) + " |")
        lines.append("| " + " | ".join([split, "original ScePT", "joint", "1274",
                                        *[f"{orig[n][0]:.3f} / {orig[n][1]:.3f}" for n in (1, 5, 20)], "39",
                                        "~1.6 cores"]) + " |")
        steps = sorted({int(r.train_steps) for r in recs if r.split == split and r.method == "simmf"
                        and r.modes == "joint" and r.train_steps})
        for st in steps:
            where = {"split": split, "modes": "joint", "train_steps": st}
            a = [r for r in recs if r.method == "simmf"]
            b = [r for r in scept if r.method == "scept"]
            if _one(b, metric="min_fde_20", **where) is None:
                continue
            curve.append(f"| {split} | {st} | {_pair(a, 20, where)} | {_pair(b, 20, where)} |")
    return "\n".join(lines) + ("\n\n" + "\n".join(curve) if len(curve) > 2 else "")


def eth_ucy_dropout(results: Path) -> str:
    """The scept preset with the ranking loss, 200 steps on zara1, 3 seeds, with its encoding dropout (0.25,
    ScePT's) and without (``results/diagnostics/eth_ucy_scept_dropout_{0.25,0}.json``)."""
    arms: list[tuple[str, list[Record]]] = []
    for label, name in (("dropout 0.25", "0.25"), ("dropout 0", "0")):
        path = results / "diagnostics" / f"eth_ucy_scept_dropout_{name}.json"
        recs = [r for r in read_records(path) if r.modes == "joint" and not r.curve and r.method == "scept"] \
            if path.is_file() else []
        arms.append((label, recs))
    if not all(r for _, r in arms):
        return "- Not run yet."
    return _compare_seeded((arms[0], arms[1]))


def eth_ucy_seeds(results: Path, name: str = "eth_ucy_seeds.json") -> str:
    """simmf against the scept preset, the same data, steps and seeds (joint modes, 3 seeds;
    ``results/diagnostics/<name>``), with a verdict per metric and each arm's training cost."""
    path = results / "diagnostics" / name
    recs = [r for r in read_records(path) if r.modes == "joint" and not r.curve] if path.is_file() else []
    arms = tuple((f"`{m}`", [r for r in recs if r.method == m]) for m in ("simmf", "scept"))
    if not all(r for _, r in arms):
        return "- Not run yet."
    splits = sorted({r.split for r in recs}, key=lambda sp: (sp != "zara1", sp))
    cost = "; ".join(f"{split} {label} {one.train_steps} steps, {one.train_wall_s:,.0f} s per seed on average "
                     f"({one.threads} thread)" for split in splits for label, arm in arms
                     if (one := _one(arm, split=split, metric="min_fde_20")) is not None
                     and one.train_wall_s is not None)
    return _compare_seeded((arms[0], arms[1])) + f"\n\nTraining: {cost}."


def eth_ucy_clique_counts(results: Path) -> str:
    """Training cliques per epoch on zara1's training files per clique split method
    (``scripts/eth_ucy_clique_counts.py`` -> ``results/diagnostics/eth_ucy_clique_counts.json``), next to
    what the original ScePT ran (182 iterations of 256 cliques per epoch)."""
    data = json.loads((results / "diagnostics" / "eth_ucy_clique_counts.json").read_text())
    lines = ["| clique split | training timesteps | cliques per epoch (ScePT's timesteps) | mean clique size | "
             "iterations of 256 |", "|---|---|---|---|---|"]
    label = {("scept", "scept"): "`split_method: scept` (ScePT's recursive Louvain, now in the `eth_ucy` preset)",
             ("scept", "agglomerate"): "`split_method: agglomerate` (before)",
             ("simmf", "scept"): "`split_method: scept` with the `simmf` clique preset (distance and direction: what "
                                 "`simmf`, `wo_A` and `wo_T` train on)"}
    for r in data["counts"]:
        key = (r.get("clique_preset", "scept"), r["split_method"])
        lines.append(f"| {label.get(key, ' / '.join(key))} | {r['samples']:,} | "
                     f"{r['cliques_scept_range']:,} | {r['mean_size_scept_range']:.2f} | "
                     f"{r['iterations_of_256_scept_range']:.1f} |")
    lines.append(f"| original ScePT ({data['scene']}, its run log: 1,274 iterations in 7 epochs) | | | | 182 |")
    return "\n".join(lines)


def eth_ucy_batch_sizes(results: Path) -> str:
    """Samples per batch that ``data.cliques_per_batch: 256`` gives per split and variant, with every training sample
    probed (now) and with the 64-sample probe seeded by the training seed (before; ``scripts/eth_ucy_batch_sizes.py``
    -> ``results/diagnostics/eth_ucy_batch_sizes.json``)."""
    path = results / "diagnostics" / "eth_ucy_batch_sizes.json"
    if not path.is_file():
        return "- Not run yet."
    data = json.loads(path.read_text())
    lines = ["| split | variant's cliques | training samples | mean cliques per sample | samples per batch now "
             "(cliques) | before, training seeds 0 / 1 / 2 (cliques) |", "|---|---|---|---|---|---|"]
    for r in data["rows"]:
        m = r["mean_cliques_per_sample"]
        before = " / ".join(f"{b} ({b * m:.0f})" for b in r["batch_samples_before_by_seed"])
        lines.append(f"| {r['split']} | `{r['variant']}` | {r['samples']:,} | {m:.2f} | {r['batch_samples']} "
                     f"({r['batch_samples'] * m:.0f}) | {before} |")
    return "\n".join(lines)


def eth_ucy_same_steps(results: Path) -> str:
    """Every model variant's kept checkpoints at the steps that more than one variant reached (joint modes,
    seed 0): a same-data, same-steps comparison (one seed, so a difference is not yet a claim)."""
    recs = [r for r in read_records(results / AGGLOMERATE) if r.modes == "joint" and r.train_steps]
    by_step: dict[tuple[str, int], set[str]] = {}
    for r in recs:
        by_step.setdefault((r.split, int(r.train_steps or 0)), set()).add(r.method)
    shared = sorted(((sp, st) for (sp, st), ms in by_step.items() if len(ms) > 1), key=lambda k: (k[0] != "zara1", k))
    if not shared:
        return "- No two variants share a kept checkpoint step yet."
    lines = ["| split | step | model | N = 1 minADE / minFDE | N = 5 | N = 20 |", "|---|---|---|---|---|---|"]
    for split, step in shared:
        for m in sorted(by_step[(split, step)], key=lambda m: (m != "scept", m)):
            where = {"split": split, "method": m, "modes": "joint", "train_steps": step}
            cells = " | ".join(_pair(recs, n, where) for n in (1, 5, 20))
            lines.append(f"| {split} | {step} | `{m}` | {cells} |")
    return "\n".join(lines)


def demo(results: Path) -> str:
    """The demo's headline metrics per forecaster (mean ± std over the training seeds)."""
    recs = read_records(results / "demo.json")
    methods = sorted({r.method for r in recs}, key=lambda m: (m not in ("simmf", "scept"), m))
    rows = [(f"**{m}**" if m in ("simmf", "scept") else m, {"method": m}) for m in methods]
    cols = [(c, {"metric": m}) for c, m in (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"),
                                            ("minADE_5", "min_ade_5"), ("minFDE_5", "min_fde_5"),
                                            ("minADE_10", "min_ade_10"), ("FDE@4s (best of 3)", "fde3@4s"),
                                            ("collision rate", "collision_rate"))]
    table = render_table(recs, rows, cols)
    some = next(iter(recs), None)
    if some is None:
        return table
    seeds = max(len(r.seeds) for r in recs)
    trained = sorted({(r.method, r.train_steps, round(r.train_wall_s or 0)) for r in recs if r.train_steps})
    steps = "; ".join(f"{m}: {s} steps, {w} s" for m, s, w in trained) + " (wall times under varying load)"
    return (f"{table}\n\n*{seeds} training seeds (mean ± sample std); {some.scored_agents:,} scored agents; "
            f"training per seed (mean wall time): {steps}; command: `{some.command}`; {some.date}.*")


def demo_before(results: Path) -> str:
    """The demo's simmf and scept before ScePT's per-agent CVaR entered both presets
    (``results/diagnostics/demo_before_per_agent_cvar.json``, the 2026-12-15 run) and now (``results/demo.json``)."""
    path = results / "diagnostics" / "demo_before_per_agent_cvar.json"
    if not path.is_file():
        return "- No earlier demo run recorded."
    recs = [dataclasses.replace(r, method=f"{r.method} (before)") for r in read_records(path)]
    recs += read_records(results / "demo.json")
    rows = [(f"`{m}`{' ' + era if era else ''}", {"method": f"{m}{' ' + era if era else ''}"})
            for m in ("simmf", "scept") for era in ("(before)", "")]
    rows = [(label.replace(" (before)", ", presets before the per-agent CVaR"), f) for label, f in rows]
    cols = [(c, {"metric": m}) for c, m in (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"),
                                            ("minADE_10", "min_ade_10"), ("FDE@4s (best of 3)", "fde3@4s"),
                                            ("collision rate", "collision_rate"))]
    return render_table(recs, rows, cols)


SELECTION_COLUMNS: dict[str, tuple[tuple[str, str], ...]] = {
    "demo": (("minADE_5", "min_ade_5"), ("minFDE_5", "min_fde_5"), ("minADE_10", "min_ade_10"),
             ("FDE@4s (best of 3)", "fde3@4s")),
    "interaction": (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"), ("FDE@3s (best of 3)", "fde3@3s")),
    "demo_endpoints": (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"), ("minADE_5", "min_ade_5"),
                       ("minFDE_5", "min_fde_5"), ("minADE_10", "min_ade_10"), ("FDE@4s (best of 3)", "fde3@4s")),
    "interaction_endpoints": (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"), ("minADE_5", "min_ade_5"),
                              ("minFDE_5", "min_fde_5"), ("collision rate", "collision_rate"),
                              ("FDE@3s (best of 3)", "fde3@3s")),
}


SELECTION_PROTOCOL: dict[str, str] = {
    "demo": "10 modes decoded; Hamming is the demo's own evaluation (pool 3N), prefix scans the 256 best-ranked "
            "candidates",
    "interaction": "3 modes decoded, every rule scanning the 256 best-ranked candidates",
    "demo_endpoints": "10 modes decoded; Hamming is the demo's own evaluation (pool 3N); endpoints (farthest points) "
                      "and medoids (greedy k-medoids) each decode a beam of 64 and take best of 1, 2, 3 and 5 from "
                      "their own decodes (`--decode-per-n 1,2,3,5`)",
    "interaction_endpoints": "10 modes decoded; Hamming is the benchmark's own evaluation (pool 3N); endpoints "
                             "(farthest points) and medoids (greedy k-medoids) each decode a beam of 64 and take best "
                             "of 1, 3 and 5 (and the top-1 world's collision rate) from their own decodes "
                             "(`--decode-per-n 1,3,5`)",
}
#: Cross-preset verdicts of a selection table: (method a, method b, column label, metric).
#: The rules of the endpoint-selection tables (``*_endpoints_selection.json``): ScePT's and the two trajectory-space
#: ones (farthest points, k-medoids), each after the endpoint medoid.
ENDPOINT_TABLE_RULES = ("hamming", "endpoints", "medoids")
SELECTION_VERSUS: dict[str, tuple[tuple[str, str, str, str], ...]] = {
    "demo_endpoints": tuple((f"simmf+{rule}", f"scept+{rule}", label, metric) for rule in ENDPOINT_TABLE_RULES
                            for label, metric in (("FDE@4s (best of 3)", "fde3@4s"), ("minFDE_1", "min_fde_1"))),
    "interaction_endpoints": tuple((f"simmf+{rule}", f"scept+{rule}", label, metric)
                                   for rule in ENDPOINT_TABLE_RULES
                                   for label, metric in (("FDE@3s (best of 3)", "fde3@3s"),
                                                         ("collision rate", "collision_rate"))),
}
#: Target ratios simmf / scept of a selection table: (metric, label, at most), per rule.
SELECTION_RATIOS: dict[str, tuple[tuple[str, str, float], ...]] = {
    "interaction_endpoints": (("fde3@3s", "FDE@3s (best of 3)", 0.9),),
}
#: Whose runs each selection file scores (default: ``results/<name>.json``'s).
SELECTION_RUNS: dict[str, str] = {
    "demo_endpoints": "a rerun of the demo (`runs/demo_ep`: the same data and presets, seeds 0-2)",
    "interaction_endpoints": "a rerun of the INTERACTION benchmark for simmf and scept (`runs/i_ep`, seeds 0-2)",
}


def selection(results: Path, name: str) -> str:
    """The same trained checkpoints (3 seeds) under the inference-time joint-mode selections
    (``results/diagnostics/<name>_selection.json``, methods ``<preset>+<rule>``, written by ``simmf records``
    from per-seed ``simmf evaluate --mode-selection RULE`` runs), one row per preset and rule, with the verdict
    of each rule against Hamming where the gap exceeds the combined std."""
    path = results / "diagnostics" / f"{name}_selection.json"
    if not path.is_file():
        return f"- No {name} selection records."
    recs = [r for r in read_records(path) if "+" in r.method and r.modes == "joint"]
    order = {"hamming": 0, "coverage": 1, "prefix": 2, "endpoints": 3, "medoids": 4}
    methods = sorted({r.method for r in recs}, key=lambda m: (m.split("+")[0] != "simmf", m.split("+")[0],
                                                              order.get(m.split("+")[1], 9)))
    rows = [(f"`{m.split('+')[0]}`, {m.split('+')[1]}", {"method": m}) for m in methods]
    cols = [(c, {"metric": mt}) for c, mt in SELECTION_COLUMNS[name]]
    table = render_table(recs, rows, cols)
    metric = SELECTION_COLUMNS[name][-1][1]
    notes = []
    for m in methods:
        preset, rule = m.split("+")
        base = _one(recs, method=f"{preset}+hamming", metric=metric)
        if rule != "hamming" and base is not None:
            notes.append(f"`{preset}` {rule} against Hamming, {SELECTION_COLUMNS[name][-1][0]}: "
                         f"{_gap(_one(recs, method=m, metric=metric), base)}")
    for a, b, label, mt in SELECTION_VERSUS.get(name, ()):
        verdict = _gap(_one(recs, method=a, metric=mt), _one(recs, method=b, metric=mt))
        notes.append(f"`{a}` against `{b}`, {label}: {verdict}")
    if name.startswith("demo"):
        for m in methods:
            ten, one = _one(recs, method=m, metric="min_ade_10"), _one(recs, method=m, metric="min_ade_1")
            if ten is not None and one is not None and one.value > 0:
                notes.append(f"`{m}` minADE_10 / minADE_1 = {ten.value / one.value:.2f} (target for simmf: ≤ 0.75)")
    seeds = max((len(r.seeds) for r in recs), default=0)
    for mt, label, most in SELECTION_RATIOS.get(name, ()):
        for rule in ENDPOINT_TABLE_RULES:
            ra, rb = _one(recs, method=f"simmf+{rule}", metric=mt), _one(recs, method=f"scept+{rule}", metric=mt)
            if ra is not None and rb is not None and rb.value > 0:
                r = ra.value / rb.value
                notes.append(f"{rule}: simmf / scept {label} = {r:.2f} (target ≤ {most:g}: "
                             f"{'met' if r <= most else 'not met'})")
    runs = SELECTION_RUNS.get(name, f"`results/{name}.json`'s runs")
    same = ("; a model with one latent step (`scept`, `wo_T`) has the same modes under prefix and coverage"
            if any(m.endswith(("+prefix", "+coverage")) for m in methods) else "")
    return (f"{table}\n\n*{seeds} training seeds (mean ± sample std) of {runs}, each "
            f"checkpoint evaluated once per rule; {SELECTION_PROTOCOL[name]}{same}; command: `"
            + "`, `".join(sorted({r.command for r in recs})) + "`.*\n\n" + "\n".join(f"- {n}." for n in notes))


def _verdict(ours: Record, ref: float, tol: float = 0.05) -> str:
    r = ours.value / ref
    return f"within {100 * tol:.0f} % ({r:.2f}×)" if abs(r - 1) <= tol else (
        f"{100 * (r - 1):.0f} % higher ({r:.2f}×)" if r > 1 else f"{100 * (1 - r):.0f} % lower ({r:.2f}×)")


def eth_ucy_calibration_notes(results: Path) -> str:
    """One line per split and N: our scept preset against the original ScePT (target: within 5 % at N = 5, 20)."""
    recs = [r for r in read_records(results / "eth_ucy.json") if not r.curve]
    lines = []
    for split, orig in SCEPT_ORIGINAL_ETH_UCY.items():
        parts = []
        for n in (1, 5, 20):
            a = _one(recs, split=split, method="scept", modes="joint", metric=f"min_ade_{n}")
            f = _one(recs, split=split, method="scept", modes="joint", metric=f"min_fde_{n}")
            if a and f:
                parts.append(f"N = {n}: minADE {_verdict(a, orig[n][0])}, minFDE {_verdict(f, orig[n][1])}")
        if parts:
            lines.append(f"- **{split}** against the original: " + "; ".join(parts) + ".")
    return "\n".join(lines) if lines else "- No calibration run recorded yet."


def _combined_std(a: Record, b: Record) -> float:
    """The spread a gap between two seeded means must exceed to count: ``sqrt(std_a² + std_b²)``."""
    return math.hypot(a.std, b.std)


def _gap(a: Record | None, b: Record | None, unit: str = " m") -> str:
    """"A beats B" only when the gap exceeds the combined std of the two (:func:`_combined_std`); ``unit``
    follows the gap ("" for rates)."""
    if a is None or b is None:
        return "not measured"
    gap, spread = b.value - a.value, _combined_std(a, b)
    if len(a.seeds) < 2 or len(b.seeds) < 2:
        return f"{a.value:.3f} vs {b.value:.3f} (one seed: no spread, no claim)"
    if abs(gap) <= spread:
        return f"within noise ({a.value:.3f} ± {a.std:.3f} vs {b.value:.3f} ± {b.std:.3f})"
    who = "lower" if gap > 0 else "higher"
    return f"{who} by {abs(gap):.3f}{unit}, more than the combined std {spread:.3f} ({a.value:.3f} vs {b.value:.3f})"


def demo_notes(results: Path) -> str:
    """simmf against scept on the demo's headline metrics, and the mode-collapse ratio (issue targets)."""
    recs = read_records(results / "demo.json")
    if not recs:
        return "- No demo run recorded yet."
    lines = []
    for metric, label in (("fde3@4s", "FDE@4s (best of 3)"), ("min_fde_1", "minFDE_1"), ("min_ade_5", "minADE_5")):
        lines.append(f"- **{label}**, simmf against scept: " + _gap(_one(recs, method="simmf", metric=metric),
                                                                     _one(recs, method="scept", metric=metric)) + ".")
    for m in ("simmf", "scept"):
        a1, a10 = _one(recs, method=m, metric="min_ade_1"), _one(recs, method=m, metric="min_ade_10")
        if a1 and a10:
            lines.append(f"- **{m}'s modes**: minADE_10 / minADE_1 = {a10.value / a1.value:.2f} (target for simmf: "
                         "≤ 0.75; near 1 means the modes collapsed onto one).")
    return "\n".join(lines)


#: the ablation benchmarks (real data, and the synthetic world): results file -> the last horizon of their FDE@T
DATASET_TABLES: dict[str, str] = {"interaction": "3s", "nuscenes_mini": "4s", "ablation_synthetic": "4s"}
_VARIANT_ORDER = ("simmf", "scept", "wo_S", "wo_A", "wo_T", "wo_B", "wo_O", "wo_D", "cv", "ctrv",
                  "constant_velocity")


def _driving_columns(recs: list[Record]) -> list[tuple[str, dict[str, object]]]:
    """The driving benchmarks' table columns: best of 1 / 5 / 10, FDE (best of 3) at each whole second present in
    ``recs``, collision rate."""
    horizons = [h for h in ("1s", "2s", "3s", "4s") if select(recs, metric=f"fde3@{h}")]
    cols: list[tuple[str, dict[str, object]]] = [
        (c, {"metric": m}) for c, m in (("minADE_1", "min_ade_1"), ("minFDE_1", "min_fde_1"), ("minADE_5", "min_ade_5"),
                                        ("minFDE_5", "min_fde_5"), ("minFDE_10", "min_fde_10"))]
    cols += [(f"FDE@{h} (best of 3)", {"metric": f"fde3@{h}"}) for h in horizons]
    cols += [("collision rate", {"metric": "collision_rate"})]
    return cols


def dataset_table(results: Path, name: str, rel: Path | None = None) -> str:
    """A real-data benchmark's headline metrics per variant and baseline (mean ± std over the seeds), from
    ``results/<name>.json`` or ``results/<rel>``."""
    rel = rel or Path(f"{name}.json")
    path = results / rel
    recs = read_records(path) if path.is_file() else []
    if not recs:
        return f"- Not run yet (no `results/{rel}`)."
    last = DATASET_TABLES[name]
    methods = sorted({r.method for r in recs},
                     key=lambda m: _VARIANT_ORDER.index(m) if m in _VARIANT_ORDER else len(_VARIANT_ORDER))
    rows = [(f"**{m}**" if m in ("simmf", "scept") else m, {"method": m}) for m in methods]
    cols = _driving_columns(recs)
    table = render_table(recs, rows, cols)
    trained = [r for r in recs if r.train_steps and r.metric == f"fde3@{last}"]
    seeds = max(len(r.seeds) for r in trained) if trained else 1
    walls = "; ".join(f"{r.method} {r.train_wall_s / 60:.0f} min" for r in trained if r.train_wall_s)
    some = trained[0] if trained else recs[0]
    commands = list(dict.fromkeys(r.command for r in (trained or recs)))
    return (f"{table}\n\n*Split `{some.split}`; {some.scored_agents:,} scored agents; {seeds} training seed"
            f"{'s (mean ± sample std)' if seeds > 1 else ' (no spread: no claim)'}; "
            f"{some.train_steps} optimisation steps per variant and seed, {some.threads} CPU thread(s); mean "
            f"training wall time per seed (under the load of parallel runs): {walls}; "
            f"command{'s' * (len(commands) > 1)}: " + "; ".join(f"`{c}`" for c in commands) + f"; {some.date}.*")


def dataset_notes(results: Path, name: str, rel: Path | None = None) -> str:
    """simmf against each other variant at the last horizon, the collision rate against scept's and, for
    INTERACTION, the SIMMF-claims issue's target (FDE at the last horizon ≤ 0.9 × scept's); from
    ``results/<name>.json`` or ``results/<rel>``."""
    rel = rel or Path(f"{name}.json")
    path = results / rel
    recs = read_records(path) if path.is_file() else []
    if not recs:
        return f"- Not run yet (no `results/{rel}`)."
    last = DATASET_TABLES[name]
    metric = f"fde3@{last}"
    ours = _one(recs, method="simmf", metric=metric)
    lines = []
    for other in ("scept", "wo_S", "wo_A", "wo_T"):
        theirs = _one(recs, method=other, metric=metric)
        if ours is not None and theirs is not None:
            lines.append(f"- **FDE@{last} (best of 3), simmf against {other}**: {_gap(ours, theirs)}.")
    sc = _one(recs, method="scept", metric=metric)
    if name == "interaction" and ours is not None and sc is not None:
        ok = "met" if ours.value <= 0.9 * sc.value else "not met"
        lines.append(f"- **Target simmf ≤ 0.9 × scept at FDE@{last}**: {ok} (ratio {ours.value / sc.value:.2f}).")
    c_o, c_s = _one(recs, method="simmf", metric="collision_rate"), _one(recs, method="scept", metric="collision_rate")
    if c_o is not None and c_s is not None:
        lines.append(f"- **Collision rate, simmf against scept**: {_gap(c_o, c_s, unit='')}.")
    return "\n".join(lines)


#: The ETH/UCY splits other than zara1 and eth at 250 steps, simmf and scept, seed 0 (the batch-size rule of the
#: 250-step 3-seed runs in ``eth_ucy_seeds_wiring.json``, whose seed 0 gives zara1 and eth).
FIVE_SPLITS_250 = Path("diagnostics") / "eth_ucy_five_splits_250.json"


def eth_ucy_five_splits(results: Path) -> str:
    """Best of 20 (joint modes) on the five leave-one-out splits at 250 steps, seed 0: zara1 and eth from the
    3-seed wiring runs (their seed-0 values), hotel, univ and zara2 from :data:`FIVE_SPLITS_250`; the average over
    the five splits ("–" while one is missing), next to the published rows (which train far longer)."""
    from simmf.evaluation.benchmarks import ETH_UCY_PUBLISHED, ETH_UCY_SCENES

    path = results / FIVE_SPLITS_250
    if not path.is_file():
        return "- Not run yet."
    recs = [r for r in [*read_records(results / "diagnostics" / "eth_ucy_seeds_wiring.json"), *read_records(path)]
            if r.modes == "joint" and not r.curve and r.method in ("simmf", "scept")]
    head = ["method", *ETH_UCY_SCENES, "average"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for method in ("simmf", "scept"):
        cells, ade, fde = [], [], []
        for split in ETH_UCY_SCENES:
            a = _one(recs, split=split, method=method, metric="min_ade_20")
            f = _one(recs, split=split, method=method, metric="min_fde_20")
            if a is None or f is None:
                cells.append("–")
                continue
            ade.append(a.seeds[0])
            fde.append(f.seeds[0])
            cells.append(f"{a.seeds[0]:.3f} / {f.seeds[0]:.3f}")
        avg = f"{sum(ade) / len(ade):.3f} / {sum(fde) / len(fde):.3f}" if len(ade) == len(ETH_UCY_SCENES) else "–"
        lines.append(f"| `{method}` (this repo, 250 steps, seed 0) | " + " | ".join(cells) + f" | {avg} |")
    for name, vals in ETH_UCY_PUBLISHED.items():
        a5 = [vals[s][0] for s in ETH_UCY_SCENES]
        f5 = [vals[s][1] for s in ETH_UCY_SCENES]
        lines.append(f"| {name} | " + " | ".join(f"{x:.2f} / {y:.2f}" for x, y in zip(a5, f5, strict=True))
                     + f" | {sum(a5) / 5:.2f} / {sum(f5) / 5:.2f} |")
    return "\n".join(lines)


def driving_arms(results: Path, method: str, arms: tuple[tuple[str, Path], ...]) -> str:
    """One ``method`` of a driving benchmark trained under several configurations: each arm ``(label, file under
    results/)`` in a row with the dataset table's columns, then each later arm against the first on every column
    (beyond the combined std or "within noise")."""
    merged: list[Record] = []
    rows: list[tuple[str, dict[str, object]]] = []
    for i, (label, rel) in enumerate(arms):
        path = results / rel
        recs = [r for r in read_records(path) if r.method == method] if path.is_file() else []
        if not recs:
            return f"- Not run yet (no `{method}` records in `results/{rel}`)."
        merged += [dataclasses.replace(r, method=f"arm{i}") for r in recs]
        rows.append((label, {"method": f"arm{i}"}))
    cols = _driving_columns(merged)
    lines = [render_table(merged, rows, cols), ""]
    for i in range(1, len(arms)):
        words = []
        for metric in [c["metric"] for _, c in cols]:
            a, b = _one(merged, method=f"arm{i}", metric=metric), _one(merged, method="arm0", metric=metric)
            words.append(f"{metric} {_gap(a, b, unit='' if metric == 'collision_rate' else ' m')}")
        lines.append(f"- **{arms[i][0]} against {arms[0][0]}**: " + "; ".join(words) + ".")
    steps = {r.train_steps for r in merged if r.train_steps}
    some = next(r for r in merged if r.train_steps)
    lines.append(f"\n*{method}, {', '.join(str(s) for s in sorted(steps))} optimisation steps per seed, seeds "
                 f"{len(some.seeds)}; arm commands: " + "; ".join(
                     f"`{next(r.command for r in merged if r.method == f'arm{i}')}`" for i in range(len(arms))) + ".*")
    return "\n".join(lines)


#: INTERACTION's scept trained under ScePT's nuScenes training configuration (loss, KL and optimiser schedule,
#: policy wiring, clique split), the benchmark's batches of 8 samples kept.
INTERACTION_SCEPT_NUSC = Path("diagnostics") / "interaction_scept_nusc_config.json"


#: INTERACTION's simmf and scept with the mode-ranking loss (``loss.ranking_weight=1``) on top of the interaction
#: preset, everything else as in ``results/interaction.json``.
INTERACTION_RANKING = Path("diagnostics") / "interaction_ranking.json"


RENDERERS: dict[str, Callable[[Path], str]] = {
    "interaction_ranking_notes": lambda r: dataset_notes(r, "interaction", INTERACTION_RANKING),
    "interaction_ranking_simmf": lambda r: driving_arms(r, "simmf", (
        ("the interaction preset", Path("interaction.json")), ("+ mode ranking", INTERACTION_RANKING))),
    "interaction_ranking_scept": lambda r: driving_arms(r, "scept", (
        ("the interaction preset", Path("interaction.json")), ("+ mode ranking", INTERACTION_RANKING))),
    "eth_ucy_five_splits": eth_ucy_five_splits,
    "interaction_nusc_config": lambda r: dataset_table(r, "interaction", INTERACTION_SCEPT_NUSC),
    "interaction_nusc_config_notes": lambda r: dataset_notes(r, "interaction", INTERACTION_SCEPT_NUSC),
    "interaction_scept_nusc_config": lambda r: driving_arms(r, "scept", (
        ("the interaction preset (our loss and optimiser for every variant)", Path("interaction.json")),
        ("ScePT's nuScenes training configuration", INTERACTION_SCEPT_NUSC))),
    "interaction": lambda r: dataset_table(r, "interaction"),
    "interaction_notes": lambda r: dataset_notes(r, "interaction"),
    "nuscenes_mini": lambda r: dataset_table(r, "nuscenes_mini"),
    "nuscenes_mini_notes": lambda r: dataset_notes(r, "nuscenes_mini"),
    "ablation_synthetic": lambda r: dataset_table(r, "ablation_synthetic"),
    "ablation_synthetic_notes": lambda r: dataset_notes(r, "ablation_synthetic"),
    "eth_ucy_calibration_notes": eth_ucy_calibration_notes,
    "eth_ucy_same_steps": eth_ucy_same_steps,
    "eth_ucy_batch_sizes": eth_ucy_batch_sizes,
    "eth_ucy_clique_counts": eth_ucy_clique_counts,
    "eth_ucy_cvar_scope": eth_ucy_cvar_scope,
    "eth_ucy_ranking": eth_ucy_ranking,
    "eth_ucy_selection": eth_ucy_selection,
    "eth_ucy_dropout": eth_ucy_dropout,
    "eth_ucy_potential_init": eth_ucy_potential_init,
    "eth_ucy_frozen_middle": eth_ucy_frozen_middle,
    "eth_ucy_simmf_kl_weight": eth_ucy_simmf_kl_weight,
    "eth_ucy_simmf_kl_step_mean": eth_ucy_simmf_kl_step_mean,
    "eth_ucy_simmf_full": eth_ucy_simmf_full,
    "eth_ucy_ablation": eth_ucy_ablation,
    "eth_ucy_policy_wiring": eth_ucy_policy_wiring,
    "eth_ucy_ped_world_axes": eth_ucy_ped_world_axes,
    "eth_ucy_tracking_form": eth_ucy_tracking_form,
    "eth_ucy_simmf_full_wiring": eth_ucy_simmf_full_wiring,
    "eth_ucy_potential_clamp": eth_ucy_potential_clamp,
    "eth_ucy_batch_rule": eth_ucy_batch_rule,
    "eth_ucy_guide_output": eth_ucy_guide_output,
    "eth_ucy_simmf_guide_output": eth_ucy_simmf_guide_output,
    "eth_ucy_decoder_lab": eth_ucy_decoder_lab,
    "eth_ucy_endpoint_selection": eth_ucy_endpoint_selection,
    "eth_ucy_guide_output_250": eth_ucy_guide_output_250,
    "eth_ucy_five_splits_both": eth_ucy_five_splits_both,
    "eth_ucy_endpoint_selection_vres": lambda r: eth_ucy_endpoint_selection(r, ENDPOINT_ARMS_VRES, ENDPOINT_PAIRS_VRES,
                                                                            (1,)),
    "eth_ucy_ablation_wiring": lambda r: eth_ucy_ablation(r, "eth_ucy_seeds_wiring.json", "eth_ucy_seeds_wiring.json"),
    "eth_ucy_seeds_init10": lambda r: eth_ucy_seeds(r, "eth_ucy_seeds_init10.json"),
    "eth_ucy_seeds": eth_ucy_seeds,
    "eth_ucy_seeds_agglomerate": lambda r: eth_ucy_seeds(r, "eth_ucy_seeds_agglomerate.json"),
    "demo_notes": demo_notes,
    "demo_before": demo_before,
    "eth_ucy_calibration": eth_ucy_calibration,
    "eth_ucy_variants": eth_ucy_variants,
    "demo": demo,
    "demo_selection": lambda r: selection(r, "demo"),
    "interaction_selection": lambda r: selection(r, "interaction"),
    "demo_endpoints": lambda r: selection(r, "demo_endpoints"),
    "interaction_endpoints": lambda r: selection(r, "interaction_endpoints"),
}


def _beats(a: Record | None, b: Record | None) -> bool:
    """``a`` lower than ``b`` by more than their combined std, both over at least 2 seeds (the README's rule)."""
    return (a is not None and b is not None and len(a.seeds) > 1 and len(b.seeds) > 1
            and b.value - a.value > _combined_std(a, b))


def _records(results: Path, name: str) -> list[Record]:
    path = results / name
    return read_records(path) if path.is_file() else []


def _target_calibration(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    for name, label in (("eth_ucy.json", "the `scept` preset"),
                        ("diagnostics/eth_ucy_endpoints_vres.json",
                         "closest probe: velocity-offset guide + endpoint selection")):
        recs = [r for r in _records(results, name) if not r.curve]
        for split in ("zara1", "eth"):
            parts, ok, seeds = [], True, 0
            for n in (5, 20):
                for m, i in (("ADE", 0), ("FDE", 1)):
                    r = _one(recs, split=split, method="scept", modes="joint", metric=f"min_{m.lower()}_{n}")
                    if r is None:
                        ok = False
                        continue
                    ratio, seeds = r.value / SCEPT_ORIGINAL_ETH_UCY[split][n][i], len(r.seeds)
                    parts.append(f"min{m}_{n} {ratio:.2f}×")
                    ok = ok and abs(ratio - 1) <= 0.05
            if parts:
                rows.append((f"ETH/UCY {split}: `scept` within 5 % of the original ScePT at N = 5 and 20 (joint)",
                             f"{label}, 1,274 steps: " + ", ".join(parts) + f" of the original ({seeds} seeds)",
                             "met" if ok else "not met"))
    rerun = [r for r in _records(results, str(ORIGINAL_RERUN)) if not r.curve]
    # the preset as it is now (its arm in ORIGINAL_RERUN_ARMS), else the one in the re-run's call
    preset, preset_label = rerun, "the `scept` preset"
    if (results / "diagnostics" / PRESET_NOW_ARM).is_file():
        preset = [r for r in _records(results, f"diagnostics/{PRESET_NOW_ARM}") if not r.curve]
        preset_label = "the `scept` preset now (ScePT's pedestrian schedules, tracking term and frame)"
    for split in ("zara1", "eth"):
        parts, ok, n_seeds = [], True, (0, 0)
        for n in (5, 20):
            for m in ("ADE", "FDE"):
                a = _one(preset, split=split, method="scept", modes="joint", metric=f"min_{m.lower()}_{n}")
                b = _one(rerun, split=split, method="scept_original", metric=f"min_{m.lower()}_{n}")
                if a is None or b is None:
                    ok = False
                    continue
                ratio, n_seeds = a.value / b.value, (len(a.seeds), len(b.seeds))
                parts.append(f"min{m}_{n} {ratio:.2f}×")
                ok = ok and abs(ratio - 1) <= 0.05
        if parts:
            verdict = "met" if ok else "not met"
            if min(n_seeds) < 3:
                verdict += f" (the re-run has {n_seeds[1]} seed{'s' * (n_seeds[1] > 1)}: no claim before 3)"
            rows.append((f"ETH/UCY {split}: `scept` within 5 % of the original ScePT re-run here (same evaluator, "
                         "same agents)", f"{preset_label}, 1,274 steps, own N-mode decodes: " + ", ".join(parts)
                         + f" of the re-run ({n_seeds[0]} / {n_seeds[1]} seeds)", verdict))
    return rows


def _selection_arms(results: Path, bench: str, label: str, metric: str) -> list[tuple[str, list[Record], str, str]]:
    """(label, records, simmf method, scept method): ``results/<bench>.json``'s runs, then each rule of the rerun in
    ``diagnostics/<bench>_endpoints_selection.json`` that has ``metric``."""
    sel = _records(results, f"diagnostics/{bench}_endpoints_selection.json")
    return [(label, _records(results, f"{bench}.json"), "simmf", "scept")] + [
        (f"rerun, {rule} selection", sel, f"simmf+{rule}", f"scept+{rule}") for rule in ENDPOINT_TABLE_RULES
        if _one(sel, method=f"simmf+{rule}", metric=metric) is not None]


def _target_demo(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    arms = _selection_arms(results, "demo", "the demo's runs, its selection", "min_ade_1")
    for label, recs, sim, _ in arms:
        ten, one = _one(recs, method=sim, metric="min_ade_10"), _one(recs, method=sim, metric="min_ade_1")
        if ten is not None and one is not None:
            r = ten.value / one.value
            rows.append(("Demo: simmf minADE_10 ≤ 0.75 × minADE_1", f"{label}: {r:.2f} ({len(one.seeds)} seeds)",
                         "met" if r <= 0.75 else "not met"))
    for label, recs, sim, sce in arms:
        parts, won = [], True
        for metric, name in (("fde3@4s", "FDE@4s best of 3"), ("min_fde_1", "minFDE_1")):
            a, b = _one(recs, method=sim, metric=metric), _one(recs, method=sce, metric=metric)
            if a is None or b is None:
                won = False
                continue
            parts.append(f"{name} {a.value:.2f} ± {a.std:.2f} vs {b.value:.2f} ± {b.std:.2f}")
            won = won and _beats(a, b)
        if parts:
            rows.append(("Demo: simmf beats scept at FDE@4s (best of 3) and minFDE_1", f"{label}: " + "; ".join(parts),
                         "met" if won else "not met"))
    return rows


#: The ablation benchmarks of the SIMMF issue: (results file, label, last-horizon metric).
ABLATION_TARGETS = (("ablation_synthetic.json", "synthetic", "fde3@4s"), ("interaction.json", "INTERACTION", "fde3@3s"),
                    ("nuscenes_mini.json", "nuScenes-mini", "fde3@4s"))


def _target_ablations(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    for name, label, metric in ABLATION_TARGETS:
        recs = _records(results, name)
        full = _one(recs, method="simmf", modes="joint", metric=metric)
        if full is None:
            continue
        parts, worse = [], []
        for v in ("wo_T", "wo_A", "wo_S"):
            other = _one(recs, method=v, modes="joint", metric=metric)
            if other is None:
                parts.append(f"{v} not run")
                continue
            parts.append(f"{v} {other.value:.2f} ± {other.std:.2f}")
            if _beats(other, full):
                worse.append(v)
        verdict = (f"not met: {', '.join(worse)} better beyond the spread" if worse
                   else "met within noise (no ablation better beyond the spread)")
        rows.append((f"Ablations, {label}: simmf at least as good as w/o T, A, S ({metric})",
                     f"simmf {full.value:.2f} ± {full.std:.2f}; " + ", ".join(parts)
                     + f" ({len(full.seeds)} seeds)", verdict))
    return rows


def _target_interaction(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    arms = _selection_arms(results, "interaction", "benchmark runs", "fde3@3s")
    for label, recs, sim, sce in arms:
        a, b = _one(recs, method=sim, metric="fde3@3s"), _one(recs, method=sce, metric="fde3@3s")
        ca, cb = _one(recs, method=sim, metric="collision_rate"), _one(recs, method=sce, metric="collision_rate")
        if a is None or b is None or ca is None or cb is None:
            continue
        r = a.value / b.value
        rows.append(("INTERACTION: simmf FDE@3s ≤ 0.9 × scept, collision rate ≤ scept",
                     f"{label}: FDE@3s ratio {r:.2f}, collision {ca.value:.3f} vs {cb.value:.3f} "
                     f"({len(a.seeds)} seeds)",
                     "met" if r <= 0.9 and ca.value <= cb.value else
                     ("collision met, FDE not met" if ca.value <= cb.value else "not met")))
    return rows


#: The original ScePT's ETH/UCY training time on this machine type (the ScePT-baseline issue: 1,274 iterations in
#: 39 minutes), the budget of the SIMMF issue's "better than the original" target.
ORIGINAL_BUDGET_MIN = 40


def _target_eth_ucy(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    five = _five_split_values(results)
    for (rule, method, modes), vals in five.items():
        if method != "simmf":
            continue
        ade, fde = (sum(v[i] for v in vals.values()) / len(FIVE_SPLITS) for i in (0, 1))
        goal = (0.27, 0.46) if modes == "per_agent" else (0.30, 0.52)
        what = "per-agent" if modes == "per_agent" else "joint"
        rows.append((f"ETH/UCY five-split average, best of 20, {what}: ≤ {goal[0]:.2f} / {goal[1]:.2f}",
                     f"{_rule_label(rule)} selection, 250 steps, velocity-offset guide, one seed: "
                     f"{ade:.3f} / {fde:.3f}", "met" if ade <= goal[0] and fde <= goal[1] else "not met"))
    for name, label in (("diagnostics/eth_ucy_endpoints.json", "1,274 steps, endpoint selection"),
                        ("diagnostics/eth_ucy_endpoints_vres_250.json",
                         "250 steps, velocity-offset guide, endpoint selection"),
                        ("diagnostics/eth_ucy_simmf_full_vres_endpoints.json",
                         "1,274 steps, velocity-offset guide, endpoint selection")):
        recs = _records(results, name)
        for split in ("zara1", "eth"):
            a = _one(recs, split=split, method="simmf", modes="joint", metric="min_ade_20")
            f = _one(recs, split=split, method="simmf", modes="joint", metric="min_fde_20")
            if a is None or f is None:
                continue
            oa, of = SCEPT_ORIGINAL_ETH_UCY[split][20]
            # the original is one run: "below" means by more than our seed spread (the README's rule)
            pairs = (("minADE_20", a, oa), ("minFDE_20", f, of))
            got = [m for m, r, o in pairs if o - r.value > (r.std or 0.0)]
            level = [m for m, r, o in pairs if abs(o - r.value) <= (r.std or 0.0)]
            minutes = (a.train_wall_s or 0.0) / 60
            verdict = "met" if len(got) == 2 else (f"only {got[0]} below beyond the spread" if got else "not met")
            if level and verdict != "met":
                verdict += f"; {' and '.join(level)} within noise"
            if len(a.seeds) < 3 and verdict == "met":  # a claim needs 3 seeds (the README's rule)
                verdict = f"below on both with {len(a.seeds)} seeds: no claim before 3"
            if minutes > ORIGINAL_BUDGET_MIN * 1.1:  # the target's budget is the original's ~40 minutes
                verdict = (f"met in steps, not in time (over the ~{ORIGINAL_BUDGET_MIN} min budget)" if verdict == "met"
                           else f"{verdict} (and over the ~{ORIGINAL_BUDGET_MIN} min budget)")
            rows.append((f"ETH/UCY {split}: simmf better than the original ScePT ({oa:.3f} / {of:.3f}, best of 20) "
                         f"within its ~{ORIGINAL_BUDGET_MIN}-minute budget",
                         f"{label}: {a.value:.3f} ± {a.std:.3f} / {f.value:.3f} ± {f.std:.3f} ({len(a.seeds)} seeds, "
                         f"{minutes:.0f} min of training per seed)", verdict))
    return rows


def _target_cost_and_modes(results: Path) -> list[tuple[str, str, str]]:
    rows = []
    bench = ROOT / "benchmarks" / "results" / "training.json"
    if bench.is_file():
        d = json.loads(bench.read_text())
        for r in d.get("rows", []):
            if r.get("agents") == 64 and r.get("preset") == "simmf":
                ratio = float(r["step_ratio_vs_scept"])
                rows.append(("Cost: simmf training step ≤ 1.5 × scept's at 64 agents",
                             f"{ratio:.2f} × (`benchmarks/results/training.json`, {str(d.get('date', ''))[:10]})",
                             "met" if ratio <= 1.5 else "not met"))
    lat = results / "diagnostics" / "synthetic_bundled_latents.json"
    if lat.is_file():
        veh = json.loads(lat.read_text()).get("by_type", {}).get("VEHICLE", {})
        if "endpoint_spread_median_m" in veh:
            v = float(veh["endpoint_spread_median_m"])
            rows.append(("Shipped demo model: median top-5 vehicle endpoint spread ≥ 0.5 m",
                         f"{v:.2f} m (`diagnose-latents` on `synthetic_simmf.ckpt`)", "met" if v >= 0.5 else "not met"))
    return rows


def issue_targets(results: Path) -> str:
    """The ScePT-baseline and SIMMF issues' targets, each against what the committed records measure: one row per
    target and setting (the preset's evaluation and each inference selection measured), with met / not met."""
    rows = (_target_calibration(results) + _target_demo(results) + _target_ablations(results)
            + _target_interaction(results) + _target_eth_ucy(results) + _target_cost_and_modes(results))
    if not rows:
        return "- No records."
    return "\n".join(["| target | measured | verdict |", "|---|---|---|"]
                     + [f"| {t} | {m} | {v} |" for t, m, v in rows])


#: the original ScePT re-run on this machine type, its test predictions exported and scored by simmf's evaluator
#: in the same evaluation call as the scept preset (``simmf benchmark eth-ucy ... --external``)
ORIGINAL_RERUN = Path("diagnostics") / "eth_ucy_scept_original_rerun.json"
#: the budget of the original's runs, the calibration protocol's (7 epochs of 182 iterations of 256 cliques)
ORIGINAL_ITERATIONS = 1274


#: Further ``scept``-preset arms scored like the re-run's (the same evaluator, agents and ``--decode-per-n``), shown
#: under it with ratios and verdicts against it: (row label, label in verdicts, file in ``results/diagnostics``).
ORIGINAL_RERUN_ARMS = (
    ("`scept` preset with ScePT's pedestrian γ and collision schedules", "preset with ScePT's schedules",
     "eth_ucy_cal_scept_ped_schedules.json"),
    ("the same with the collision term off (ScePT's, as it runs)", "schedules and no collision term",
     BEFORE_TRACKING),
    ("the same with ScePT's tracking term from the last decoded mode", "schedules, no collision term, ScePT's "
     "tracking term", BEFORE_FRAME),
    ("the same with ScePT's pedestrian frame, world axes (the preset now)", "the preset now (ScePT's frame)",
     NOW_WORLD_AXES),
)
#: The arm of :data:`ORIGINAL_RERUN_ARMS` that is the preset as it is now (the scorecard's re-run row reads it).
PRESET_NOW_ARM = NOW_WORLD_AXES


def eth_ucy_original_rerun(results: Path) -> str:
    """The original ScePT re-run here (:data:`ORIGINAL_RERUN`, method ``scept_original``, one record per number
    over its training seeds), the scept preset scored in the same call, the preset's later arms
    (:data:`ORIGINAL_RERUN_ARMS`) and the original's numbers as quoted by the ScePT-baseline issue; a verdict per
    number only with 3 seeds on both sides."""
    path = results / ORIGINAL_RERUN
    if not path.is_file():
        return "- Not run yet."
    recs = [r for r in read_records(path) if not r.curve]
    lines = ["| split | model | steps | seeds | N = 1 minADE / minFDE | N = 5 | N = 20 | scored agents | "
             "preset / re-run at N = 5 (ADE, FDE) | at N = 20 |", "|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    arms: list[tuple[str, str, list[Record]]] = [("`scept` preset (this repo), the same evaluation call",
                                                  "`scept` preset", [r for r in recs if r.method == "scept"])]
    for label, short, name in ORIGINAL_RERUN_ARMS:
        extra = results / "diagnostics" / name
        if extra.is_file():
            arms.append((label, short, [r for r in read_records(extra) if r.method == "scept"
                                                   and not r.curve]))
    for split, quoted in SCEPT_ORIGINAL_ETH_UCY.items():
        orig = [r for r in recs if r.split == split and r.method == "scept_original"]
        o20 = _one(orig, metric="min_fde_20")
        if o20 is None:
            continue
        lines.append(f"| {split} | original ScePT re-run here (NVlabs code, its pedestrian config), scored by simmf "
                     f"| {ORIGINAL_ITERATIONS} | {len(o20.seeds)} | "
                     + " | ".join(_pair(orig, n, {}) for n in (1, 5, 20)) + f" | {o20.scored_agents:,} | 1.00, 1.00 "
                     "| 1.00, 1.00 |")
        for label, short, arm in arms:
            ours = [r for r in arm if r.split == split and r.modes == "joint"]
            s20 = _one(ours, metric="min_fde_20")
            if s20 is None:
                continue
            if s20.scored_agents != o20.scored_agents:
                raise ValueError(f"{split}: {short} scored {s20.scored_agents} agents, the re-run "
                                 f"{o20.scored_agents}: not the same evaluation")
            ratios = []
            for n in (5, 20):
                pair = [(_one(ours, metric=f"min_{m}_{n}"), _one(orig, metric=f"min_{m}_{n}")) for m in ("ade", "fde")]
                ratios.append(", ".join(f"{a.value / b.value:.2f}" if a and b else "–" for a, b in pair))
            lines.append(f"| {split} | {label} | {s20.train_steps} | "
                         f"{len(s20.seeds)} | " + " | ".join(_pair(ours, n, {}) for n in (1, 5, 20))
                         + f" | {s20.scored_agents:,} | {ratios[0]} | {ratios[1]} |")
            if min(len(o20.seeds), len(s20.seeds)) < 3:
                notes.append(f"- {split}: {short} against a re-run of {len(o20.seeds)} seed(s): no verdict before 3.")
            else:
                notes.append(f"- *{short}* against the re-run: "
                             + "; ".join(_verdicts(split, (short, ours), ("original re-run", orig))) + ".")
        lines.append(f"| {split} | original ScePT as quoted by the ScePT-baseline issue (one run) | "
                     f"{ORIGINAL_ITERATIONS} | 1 | "
                     + " | ".join(f"{quoted[n][0]:.3f} / {quoted[n][1]:.3f}" for n in (1, 5, 20))
                     + f" | {SCEPT_ORIGINAL_SCORED_AGENTS[split]:,} | – | – |")
    return "\n".join(lines) + ("\n\n" + "\n".join(notes) if notes else "")


RENDERERS["issue_targets"] = issue_targets
#: The preset before the pedestrian-schedule fix (the batch-rule run's checkpoints), scored with ``--decode-per-n``
#: like the arms after it: zara1 from the re-run's evaluation call, eth re-scored.
BEFORE_SCHEDULES = "eth_ucy_cal_before_schedules.json"
RENDERERS["eth_ucy_ped_schedules"] = lambda r: _compare_files(
    r, ("γ centre 3000, width 1000; collision width 100 (before)", BEFORE_SCHEDULES),
    ("ScePT's pedestrian schedules: γ centre 1500, width 500; collision width 50",
     "eth_ucy_cal_scept_ped_schedules.json"))
RENDERERS["eth_ucy_no_collision"] = lambda r: _compare_files(
    r, ("ScePT's pedestrian schedules, collision 1 → 2", "eth_ucy_cal_scept_ped_schedules.json"),
    ("the same, no collision term", BEFORE_TRACKING))
#: Two more of ScePT's behaviours as its code runs them, each probed on the preset before the tracking term
#: (:data:`BEFORE_TRACKING`; 3 seeds, full budget, ``--decode-per-n``, on the splits its file holds): (title, arm
#: label, file in ``results/diagnostics``). The second is the preset now.
AS_IT_RUNS_PROBES = (
    ("untrained middle layers", "+ `latent.potential_frozen_middle`, `policy.head_frozen_middle`",
     "eth_ucy_now_frozen_middle.json"),
    ("tracking term from the last decoded mode", "+ `loss.tracking_form=scept` (in the preset since)", BEFORE_FRAME),
)


def eth_ucy_as_it_runs_probes(results: Path) -> str:
    """The preset before the tracking term (:data:`BEFORE_TRACKING`) against each of :data:`AS_IT_RUNS_PROBES`."""
    now = ("the preset then (tracking averaged over every decoded mode)", BEFORE_TRACKING)
    parts = []
    for title, label, name in AS_IT_RUNS_PROBES:
        probe = results / "diagnostics" / name
        splits = tuple(sorted({r.split for r in read_records(probe)}, key=lambda sp: (sp != "zara1", sp))) \
            if probe.is_file() else ("zara1",)
        parts.append(f"*{title[0].upper()}{title[1:]}:*\n\n" + _compare_files(results, now, (label, name), splits))
    return "\n\n".join(parts)


RENDERERS["eth_ucy_as_it_runs_probes"] = eth_ucy_as_it_runs_probes


#: Row labels of the group errors' methods: ``scept`` is the calibration run now (``results/eth_ucy.json``),
#: ``scept_before_tracking`` the one before ScePT's tracking term and frame (:data:`BEFORE_TRACKING`).
GROUP_ERROR_LABELS = {"scept_original": "original ScePT re-run here", "scept": "`scept` preset now",
                      "scept_before_tracking": "`scept` preset before ScePT's tracking term and frame"}


def eth_ucy_group_errors(results: Path) -> str:
    """``results/diagnostics/eth_ucy_group_errors.json`` (``scripts/eth_ucy_group_errors.py``): best of N by the
    size of the group each model predicted an agent in, mean ± std over seeds."""
    path = results / "diagnostics" / "eth_ucy_group_errors.json"
    if not path.is_file():
        return "- Not run yet."
    body = json.loads(path.read_text())
    labels = GROUP_ERROR_LABELS
    ns = body["best_of"]
    lines = ["| split | model | seeds | agents | " + " | ".join(f"N = {n} minADE / minFDE" for n in ns) + " |",
             "|" + "---|" * (4 + len(ns))]
    for group in ("all", "alone", "in a clique"):
        for name, d in body["methods"].items():
            row = d["groups"][group]

            def cell(metric: str, row: dict = row) -> str:
                return f"{row[metric]['mean']:.3f} ± {row[metric]['std']:.3f}"

            lines.append(f"| {body['split']} | {labels.get(name, name)}, {group} | {len(d['seeds'])} | "
                         f"{row['agents']['mean']:,.0f} | "
                         + " | ".join(f"{cell(f'min_ade_{n}')} / {cell(f'min_fde_{n}')}" for n in ns) + " |")
    return "\n".join(lines) + f"\n\n*Command: `{body['command']}`.*"


RENDERERS["eth_ucy_group_errors"] = eth_ucy_group_errors
RENDERERS["eth_ucy_preset_now_vs_before"] = lambda r: _compare_files(
    r, ("the preset before (γ centre 3000, collision 1 → 2)", BEFORE_SCHEDULES),
    ("ScePT's γ schedule, no collision term", BEFORE_TRACKING),
    splits=("zara1", "eth"))
RENDERERS["eth_ucy_preset_tracking_vs_before"] = lambda r: _compare_files(
    r, ("the preset before (γ centre 3000, collision 1 → 2, our tracking term)", BEFORE_SCHEDULES),
    ("ScePT's γ schedule and tracking term, no collision term", BEFORE_FRAME),
    splits=("zara1", "eth"))
RENDERERS["eth_ucy_original_rerun"] = eth_ucy_original_rerun
RENDERERS["eth_ucy_now_world_axes"] = lambda r: _compare_files(
    r, ("heading-aligned pedestrian frames (before)", BEFORE_FRAME),
    ("+ `encoder.pedestrian_world_axes=true` (ScePT's frame: world axes; the preset now)", NOW_WORLD_AXES),
    splits=("zara1", "eth"))


def eth_ucy_curve_table(results: Path, arms: tuple[tuple[str, str], ...] = (
        ("the preset now", "eth_ucy.json"), ("before ScePT's frame", f"diagnostics/{BEFORE_FRAME}"),
        ("before the tracking term", f"diagnostics/{BEFORE_TRACKING}"))) -> str:
    """Seed 0's learning curve (the kept step checkpoints and the end of the budget) of each ``(label, file)`` arm:
    best of 5 and 20 (joint modes) per split and step, so that curves are quoted from records, not typed."""
    lines = ["| split | arm | step | N = 5 minADE / minFDE | N = 20 minADE / minFDE |", "|---|---|---|---|---|"]
    for split in ("zara1", "eth"):
        for label, name in arms:
            recs = [r for r in _records(results, name) if r.split == split and r.method == "scept"
                    and r.modes == "joint"]
            steps = sorted({r.train_steps for r in recs if r.curve and r.train_steps is not None})
            for step in [*steps, None]:
                pick = [r for r in recs if (r.curve and r.train_steps == step) or (step is None and not r.curve)]
                cells = []
                for n in (5, 20):
                    a, f = (_one(pick, metric=f"min_{m}_{n}") for m in ("ade", "fde"))
                    # the end of the budget: seed 0's own value, as the curve points are seed 0's
                    va, vf = ((x.seeds[0] if step is None else x.value) if x else None for x in (a, f))
                    cells.append(f"{va:.3f} / {vf:.3f}" if va is not None and vf is not None else "–")
                if steps:
                    end = next((r.train_steps for r in pick if not r.curve), "end")
                    lines.append(f"| {split} | {label} | {step if step is not None else end} | {cells[0]} | "
                                 f"{cells[1]} |")
    return "\n".join(lines)


RENDERERS["eth_ucy_tracking_curve_notes"] = eth_ucy_curve_table
RENDERERS["eth_ucy_per_agent"] = eth_ucy_per_agent
RENDERERS["eth_ucy_full_vres"] = lambda r: _compare_files(
    r, ("scept, velocity offsets, endpoint selection", "eth_ucy_endpoints_vres.json", "scept"),
    ("simmf, velocity offsets, endpoint selection", "eth_ucy_simmf_full_vres_endpoints.json", "simmf"))
RENDERERS["eth_ucy_medoid_selection"] = lambda r: eth_ucy_endpoint_selection(r, MEDOID_ARMS, MEDOID_PAIRS, (1, 3))


def _bench_blocks(text: str) -> str:
    """The speed/memory blocks (``<!-- bench:NAME -->``), through the benchmark suite's own renderer
    (``benchmarks/run_all.py``) over ``benchmarks/results/*.json``: one renderer per kind of block."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("simmf_run_all", ROOT / "benchmarks" / "run_all.py")
    if spec is None or spec.loader is None:  # pragma: no cover - the file ships with the repository
        return text
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("simmf_run_all", mod)
    spec.loader.exec_module(mod)
    new, _ = mod.readme_blocks(text, mod.load_results(ROOT / "benchmarks" / "results", list(mod.SECTIONS)))
    return str(new)


def render(text: str, results: Path) -> str:
    """``text`` with every known results block (and the benchmark suite's blocks) regenerated."""
    def sub(m: re.Match[str]) -> str:
        name = m.group(1)
        if name not in RENDERERS:
            raise KeyError(f"README block results:{name} has no renderer; known {sorted(RENDERERS)}")
        return f"<!-- results:{name} -->\n{RENDERERS[name](results)}\n<!-- /results:{name} -->"

    return _bench_blocks(re.sub(r"<!-- results:(\w+) -->\n.*?<!-- /results:\1 -->", sub, text, flags=re.S))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the documents are up to date")
    ap.add_argument("--doc", type=Path, action="append", default=None,
                    help="a markdown file with results blocks (repeatable; default: every file of DOCUMENTS)")
    ap.add_argument("--results", type=Path, default=ROOT / "results")
    ap.add_argument("--figures", action="store_true",
                    help="also redraw docs/images/eth_ucy_learning_curve.png from the learning-curve records")
    a = ap.parse_args(argv)
    if a.figures:
        from simmf.evaluation.benchmarks import plot_learning_curves
        from simmf.evaluation.results import curves

        cs = curves(read_records(a.results / "eth_ucy.json"), "eth_ucy")
        if cs:
            print(f"drew {plot_learning_curves(cs, ROOT / 'docs' / 'images' / 'eth_ucy_learning_curve.png')}")
    stale = []
    for doc in a.doc or [ROOT / d for d in DOCUMENTS]:
        old = doc.read_text()
        new = render(old, a.results)
        if a.check:
            if new != old:
                stale.append(doc)
            continue
        if new != old:
            doc.write_text(new)
        print(f"rendered {len(re.findall(r'<!-- results:', new))} results blocks into {doc}")
    for doc in stale:
        print(f"{doc} is out of date with {a.results}: run python scripts/render_results.py", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
