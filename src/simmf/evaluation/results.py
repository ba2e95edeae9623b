"""Re-checkable results: one machine-written record per number, in ``results/<benchmark>.json``.

A record holds ``benchmark, split, method, modes ("joint" | "per_agent" | "single"), metric, value,
std, seeds (per-seed values), scored_agents, train_steps, train_wall_s, threads, date, command``.
``value`` is the mean over ``seeds`` and ``std`` their sample standard deviation (0 for one seed).
Benchmarks: ``eth_ucy``, ``interaction``, ``nuscenes_mini``, ``demo``; averages over splits are records
of their own with ``split: "average"``. Metric names: ``min_ade_N``, ``min_fde_N``, ``fde3@Ts`` (e.g.
``fde3@3s``), ``mac_N``, ``collision_rate``. Learning curves are records with ``train_steps`` set to the
checkpoint's step and ``curve: true``.

:func:`merge_records` rewrites a results file atomically, replacing the records with the same key
(benchmark, split, method, modes, metric, curve, train_steps when a curve) and keeping the others, so
that several runs (one split each, say) fill one file. The README's tables are rendered from these files
by ``scripts/render_results.py`` (:func:`render_table`), never typed by hand.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from simmf.scene.cache import atomic_write_bytes, exclusive_lock

MODES: tuple[str, ...] = ("joint", "per_agent", "single")


@dataclasses.dataclass(frozen=True)
class Record:
    """One number of a results table (see the module docstring)."""

    benchmark: str
    split: str
    method: str
    modes: str
    metric: str
    value: float
    std: float
    seeds: tuple[float, ...]
    scored_agents: int
    train_steps: int | None
    train_wall_s: float | None
    threads: int | None
    date: str
    command: str
    curve: bool = False

    def __post_init__(self) -> None:
        if self.modes not in MODES:
            raise ValueError(f"result record field 'modes': expected one of {list(MODES)}, got {self.modes!r}")
        if not self.seeds:
            raise ValueError("result record field 'seeds': at least one per-seed value is required")

    @property
    def key(self) -> tuple[Any, ...]:
        return (self.benchmark, self.split, self.method, self.modes, self.metric, self.curve,
                self.train_steps if self.curve else None)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["seeds"] = list(self.seeds)
        return d


def from_seeds(values: Sequence[float], **fields: Any) -> Record:
    """A record whose value / std are the mean / sample std of the per-seed ``values``."""
    vals = tuple(float(v) for v in values)
    finite = [v for v in vals if math.isfinite(v)]
    mean = statistics.fmean(finite) if finite else float("nan")
    std = statistics.stdev(finite) if len(finite) > 1 else 0.0
    return Record(value=mean, std=std, seeds=vals, **fields)


def _json_number(v: Any) -> Any:
    """Strict JSON: non-finite floats become null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_json_number(x) for x in v]
    return v


def read_records(path: str | Path) -> list[Record]:
    """The records of a results file (``[]`` when it does not exist)."""
    p = Path(path)
    if not p.exists():
        return []
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not a valid results file ({e})") from None
    out = []
    for i, r in enumerate(data.get("records", [])):
        try:
            r = dict(r)
            r["seeds"] = tuple(float("nan") if v is None else v for v in r["seeds"])
            for f in ("value", "std"):
                r[f] = float("nan") if r[f] is None else r[f]
            out.append(Record(**r))
        except (TypeError, KeyError) as e:
            raise ValueError(f"{p}: record {i} is malformed ({e})") from None
    return out


def merge_records(path: str | Path, records: Iterable[Record]) -> list[Record]:
    """Write ``records`` into the results file at ``path`` (atomically), replacing same-key records.
    Several processes may merge into one file at once (an exclusive lock on ``<path>.lock`` orders them)."""
    p = Path(path)
    new = list(records)
    keys = {r.key for r in new}
    with exclusive_lock(p.with_name(p.name + ".lock")):
        kept = [r for r in read_records(p) if r.key not in keys]
        allr = kept + new
        allr.sort(key=lambda r: (r.benchmark, r.split, r.method, r.modes, r.curve, r.train_steps or 0, r.metric))
        body = {"schema": "simmf results v1", "records": [{k: _json_number(v) for k, v in r.to_dict().items()}
                                                          for r in allr]}
        atomic_write_bytes(p, lambda f: f.write(json.dumps(body, indent=1, allow_nan=False).encode()))
    return allr


def curves(records: Iterable[Record], benchmark: str) -> dict[str, dict[str, list[tuple[int, dict[str, float]]]]]:
    """Learning-curve records of ``benchmark`` as ``{split: {method: [(step, {metric: value})]}}`` by step."""
    out: dict[str, dict[str, dict[int, dict[str, float]]]] = {}
    for r in records:
        if r.curve and r.benchmark == benchmark and r.train_steps is not None:
            out.setdefault(r.split, {}).setdefault(r.method, {}).setdefault(r.train_steps, {})[r.metric] = r.value
    return {s: {m: sorted(pts.items()) for m, pts in ms.items()} for s, ms in out.items()}


def select(records: Iterable[Record], **where: Any) -> list[Record]:
    """The records whose fields equal every ``where`` value."""
    return [r for r in records if all(getattr(r, k) == v for k, v in where.items())]


def fmt_mean_std(r: Record | None, digits: int = 3) -> str:
    """``mean ± std (n seeds)`` or just the value for one seed; ``–`` when missing."""
    if r is None or not math.isfinite(r.value):
        return "–"
    if len(r.seeds) > 1:
        return f"{r.value:.{digits}f} ± {r.std:.{digits}f}"
    return f"{r.value:.{digits}f}"


def render_table(records: Sequence[Record], rows: Sequence[tuple[str, dict[str, Any]]],
                 columns: Sequence[tuple[str, dict[str, Any]]], digits: int = 3) -> str:
    """A markdown table: one row per ``(label, filter)``, one column per ``(header, filter)``; each cell is
    the single record matching both filters (``–`` when none)."""
    head = ["", *[h for h, _ in columns]]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for label, rf in rows:
        cells = []
        for _, cf in columns:
            hit = select(records, **{**rf, **cf})
            cells.append(fmt_mean_std(hit[0] if hit else None, digits))
        lines.append("| " + " | ".join([label, *cells]) + " |")
    return "\n".join(lines)
