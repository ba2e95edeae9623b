"""Preprocess a dataset into a simmf dataset directory: resumable, parallel, shardable.

``preprocess("argoverse2", root, out)`` enumerates the adapter's scene keys (:mod:`simmf.sources.registry`),
builds each scene, and writes it to ``out`` in the :mod:`simmf.sources.dataset_dir` layout (one
atomically written ``.npz`` per scene, one per map id; a map shared by many scenes is written
once). The manifest records the finished keys, so a second run skips them (**resume**); it is
flushed every few seconds and when the run ends or is interrupted, and a scene is listed only
after its file exists.

**Workers.** ``workers > 1`` builds scenes in that many processes (``spawn``); each worker
writes its scene and map files itself and sends back a few counts; the parent alone writes the
manifest.

**Shards** (cluster job arrays). ``shard=(i, n)`` takes the keys whose position in the global
order (splits in order, keys sorted) is ``i`` modulo ``n`` and writes them to the dataset directory
``out/shards/<i>-of-<n>/``. Run every shard (``simmf preprocess ... --shard i/n`` for i = 0..n-1),
then :func:`merge_shards` ``(out)`` hard-links (or copies) all shards' files into ``out`` and writes
the merged manifest and summary.

**Summary** (returned, and stored in ``manifest["summary"]``): scenes per split, agents by type,
timesteps, maps, dropped agents/records by reason (each counted once, see the convention in
:mod:`simmf.sources.base`), errors (with ``on_error="skip"``), seconds and scenes/s.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import re
import shutil
import time
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from simmf.maps.cache import save_map
from simmf.scene.cache import CacheError, atomic_write_bytes, exclusive_lock, save_scene
from simmf.scene.types import AgentType
from simmf.sources.base import SceneSource, SourceError
from simmf.sources.dataset_dir import DatasetDir, DatasetWriter, safe_name
from simmf.sources.registry import adapter_target, canonical_name, create_source, register

_SHARD_RE = re.compile(r"^\s*(\d+)\s*/\s*(\d+)\s*$")
_SHARD_DIR_RE = re.compile(r"^(\d+)-of-(\d+)$")
FLUSH_SECONDS = 5.0


def parse_shard(spec: str) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)`` with ``0 <= i < n`` (0-based, e.g. ``$SLURM_ARRAY_TASK_ID/$N``)."""
    m = _SHARD_RE.match(spec)
    if not m:
        raise ValueError(f"shard {spec!r}: expected 'i/n' with 0 <= i < n, e.g. '0/4'")
    i, n = int(m.group(1)), int(m.group(2))
    if n < 1 or not 0 <= i < n:
        raise ValueError(f"shard {spec!r}: expected 0 <= i < n and n >= 1")
    return i, n


def shard_dir(out: str | os.PathLike[str], shard: tuple[int, int]) -> Path:
    """Dataset directory of shard ``(i, n)`` under ``out``."""
    i, n = shard
    return Path(out) / "shards" / f"{i:04d}-of-{n:04d}"


def effective_options(name: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The adapter's effective options: ``options`` checked against its constructor's keyword
    parameters (an unknown name is a ``ValueError`` listing the accepted ones) and completed with the
    defaults, so an option given with its default value equals the option left out (resume compares
    these)."""
    import inspect

    from simmf.sources.registry import get_source_class

    params = list(inspect.signature(get_source_class(name).__init__).parameters.values())[2:]  # self, root
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return dict(options)
    names = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    unknown = [k for k in options if k not in names]
    if unknown:
        raise ValueError(f"dataset {name!r}: unknown option {unknown[0]!r} (--opt {unknown[0]}=...); accepted: "
                         f"{', '.join(names) or 'none'}")
    out = {p.name: p.default for p in params if p.name in names and p.default is not p.empty}
    out.update(options)
    return out


def remove_orphan_temp_files(root: str | os.PathLike[str]) -> int:
    """Delete the temp files (``.<name>.*.tmp``) that a killed writer left in a dataset directory
    (its root, ``maps/`` and ``scenes/<split>/``); returns how many. Call before writing into it."""
    root = Path(root)
    n = 0
    for d in [root, root / "maps", *sorted((root / "scenes").glob("*"))]:
        if not d.is_dir():
            continue
        for f in d.glob(".*.tmp"):
            if f.is_file():
                f.unlink(missing_ok=True)
                n += 1
    return n


def _jsonable(options: Mapping[str, Any]) -> dict[str, Any]:
    """Adapter options as plain JSON (tuples/sets -> lists), to compare a cache's options on resume."""

    def conv(o: Any) -> Any:
        return sorted(o) if isinstance(o, (set, frozenset)) else list(o) if isinstance(o, tuple) else str(o)

    out: dict[str, Any] = json.loads(json.dumps(dict(options), sort_keys=True, default=conv))
    return out


class _Writer(DatasetWriter):
    """A :class:`DatasetWriter` whose scene files are written by workers; it registers them in the
    manifest (with the preprocessing state) and flushes the manifest at most every few seconds."""

    def __init__(self, root: Path, source: str, state: dict[str, Any]) -> None:
        super().__init__(root, source)
        old = self.manifest.get("preprocess")
        if old is not None:
            if old.get("dataset") == state["dataset"] and isinstance(old.get("options"), dict):
                # caches written before the defaults were recorded list only the options given
                try:
                    old["options"] = _jsonable(effective_options(state["dataset"], old["options"]))
                except ValueError:  # an option this adapter no longer has: reported as different below
                    pass
            for k in ("dataset", "options", "shard"):
                if old.get(k) != state[k]:
                    raise CacheError(
                        f"{root}: this cache was built with {k}={old.get(k)!r}, not {state[k]!r}; "
                        f"use another output directory (or delete this one) to rebuild it"
                    )
            self.state = old
        else:
            self.state = state
        self.state.setdefault("done", {})
        self.state.setdefault("errors", {})
        st = self.state.setdefault("stats", {})
        for k in ("agents_by_type", "scenes_by_split", "scene_drops", "map_drops"):
            st.setdefault(k, {})
        st.setdefault("timesteps", 0)
        self.manifest["preprocess"] = self.state
        self._done = {sp: set(ks) for sp, ks in self.state["done"].items()}
        self._maps = set(self.manifest["maps"])
        self._last_flush = 0.0
        self._dirty = False

    def is_done(self, split: str, key: str) -> bool:
        return key in self._done.get(split, ())

    def record(self, res: dict[str, Any]) -> None:
        split, key = res["split"], res["key"]
        st = self.state["stats"]
        if self.is_done(split, key):  # counted once, even if built again
            return
        if res["error"] is not None:
            self.state["errors"][key] = res["error"]
        else:
            ids = self.manifest["splits"].setdefault(split, [])
            if res["scene_id"] not in ids:
                ids.append(res["scene_id"])
            self.state["done"].setdefault(split, []).append(key)
            self._done.setdefault(split, set()).add(key)
            self.state["errors"].pop(key, None)
            if res["map_id"] is not None and res["map_id"] not in self._maps:
                self._maps.add(res["map_id"])
                self.manifest["maps"].append(res["map_id"])
                _add(st["map_drops"], res["map_drops"])
            _add(st["agents_by_type"], res["agents"])
            _add(st["scenes_by_split"], {split: 1})
            _add(st["scene_drops"], res["scene_drops"])
            st["timesteps"] += res["timesteps"]
        self._dirty = True
        if time.monotonic() - self._last_flush > FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        if self._dirty:
            # sorted (as merge_shards lists them): the manifest does not depend on the worker count or
            # on completion order, so seeded subsamples and training order do not either
            for ids in self.manifest["splits"].values():
                ids.sort()
            for keys in self.state["done"].values():
                keys.sort()
            self._write_manifest()
            self._dirty = False
        self._last_flush = time.monotonic()


def _add(acc: dict[str, int], more: Mapping[str, int]) -> None:
    for k, v in more.items():
        acc[k] = acc.get(k, 0) + int(v)


def _diff(after: Mapping[str, int], before: Mapping[str, int]) -> dict[str, int]:
    return {k: v - before.get(k, 0) for k, v in after.items() if v != before.get(k, 0)}


def _drops_path(map_path: Path) -> Path:
    return map_path.with_name(map_path.stem + ".drops.json")


def _build_one(src: SceneSource, dest: Path, split: str, key: str, on_error: str) -> dict[str, Any]:
    """Build and write one scene (and its map when its file is missing); return its counts."""
    res: dict[str, Any] = {"split": split, "key": key, "error": None, "scene_id": None, "map_id": None,
                           "agents": {}, "timesteps": 0, "scene_drops": {}, "map_drops": {}}
    before = src.drop_report()
    try:
        scene = src.load_scene(key)
        delta = _diff(src.drop_report(), before)
        map_drops = {k: v for k, v in delta.items() if k.startswith("map:")}
        if scene.map is not None:
            mpath = dest / "maps" / f"{safe_name(scene.map.map_id)}.npz"
            if not mpath.exists():
                # the map's drop counts go next to it, so merge_shards counts every map once
                data = json.dumps(map_drops).encode()
                atomic_write_bytes(_drops_path(mpath), lambda f: f.write(data))
                save_map(scene.map, mpath)
        save_scene(scene, dest / "scenes" / split / f"{safe_name(scene.scene_id)}.npz")
    except Exception as e:
        if on_error == "raise":
            raise SourceError(f"{src.name} scene {key!r}: {type(e).__name__}: {e}") from e
        res["error"] = f"{type(e).__name__}: {e}"
        return res
    res["scene_drops"] = {k: v for k, v in delta.items() if not k.startswith("map:")}
    res["map_drops"] = map_drops
    res["scene_id"] = scene.scene_id
    res["map_id"] = scene.map.map_id if scene.map is not None else scene.map_id
    counts = Counter(int(t) for t in scene.types)
    res["agents"] = {AgentType(t).name.lower(): n for t, n in sorted(counts.items())}
    res["timesteps"] = scene.num_timesteps
    return res


_WORKER: dict[str, Any] = {}


def _init_worker(name: str, target: str, root: str, options: dict[str, Any], dest: str, on_error: str) -> None:
    register(name, target)  # adapters registered at run time in the parent exist in the worker too
    _WORKER["src"] = create_source(name, root, **options)
    _WORKER["dest"] = Path(dest)
    _WORKER["on_error"] = on_error


def _work(item: tuple[str, str]) -> dict[str, Any]:
    return _build_one(_WORKER["src"], _WORKER["dest"], item[0], item[1], _WORKER["on_error"])


def _summary(state: Mapping[str, Any], manifest: Mapping[str, Any], root: Path,
             extra: Mapping[str, Any]) -> dict[str, Any]:
    st = state["stats"]
    dropped: dict[str, int] = {}
    _add(dropped, state.get("scan_drops", {}))
    _add(dropped, st["scene_drops"])
    _add(dropped, st["map_drops"])
    return {
        "dataset": state["dataset"],
        "root": state["root"],
        "out": str(root),
        "shard": state["shard"],
        "options": state["options"],
        "scenes": int(sum(st["scenes_by_split"].values())),
        "splits": dict(st["scenes_by_split"]),
        "agents_by_type": dict(sorted(st["agents_by_type"].items())),
        "agents": int(sum(st["agents_by_type"].values())),
        "timesteps": int(st["timesteps"]),
        "maps": len(manifest["maps"]),
        "dropped": dict(sorted(dropped.items())),
        "errors": dict(state["errors"]),
        **extra,
    }


def preprocess(
    dataset: str,
    root: str | os.PathLike[str],
    out: str | os.PathLike[str],
    split: str | None = None,
    workers: int = 1,
    shard: tuple[int, int] | None = None,
    progress: bool = True,
    on_error: str = "raise",
    **adapter_options: Any,
) -> dict[str, Any]:
    """Build the dataset ``dataset`` at ``root`` into the dataset directory ``out`` (see module docstring).

    ``split`` limits the run to one of the adapter's splits; ``workers`` processes build scenes;
    ``shard=(i, n)`` writes only shard ``i`` of ``n`` (to ``out/shards/<i>-of-<n>``); ``on_error``
    is ``"raise"`` (stop at the first bad scene, naming it) or ``"skip"`` (record it under
    ``summary["errors"]`` and go on; a later run retries it). ``adapter_options`` go to the adapter's
    constructor (e.g. ``dt=0.5``, ``test_scene="zara1"``). Returns the summary dict.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if shard is not None:
        i, n = shard
        if n < 1 or not 0 <= i < n:
            raise ValueError(f"shard {shard!r}: expected (i, n) with 0 <= i < n")
    name = canonical_name(dataset)
    t_start = time.perf_counter()
    options = effective_options(name, adapter_options)
    src = create_source(name, root, **adapter_options)
    splits = src.splits()
    if split is not None:
        if split not in splits:
            raise KeyError(f"{name} at {root}: no split {split!r}; available {splits}")
        splits = [split]
    items = [(sp, k) for sp in splits for k in src.scene_keys(sp)]
    if shard is not None:
        items = items[shard[0]::shard[1]]
    scan_drops = src.drop_report()
    dest = shard_dir(out, shard) if shard is not None else Path(out)
    state = {
        "dataset": name,
        "root": str(Path(root).resolve()),
        "options": _jsonable(options),
        "shard": list(shard) if shard is not None else None,
    }
    # one writer per dataset directory at a time: parallel runs (e.g. one per seed) on a fresh cache would
    # otherwise delete each other's in-flight temp files as orphans; a later one finds the scenes done
    with exclusive_lock(dest / ".preprocess.lock"):
        remove_orphan_temp_files(dest)
        writer = _Writer(dest, name, state)
        writer.state["scan_drops"] = scan_drops
        todo = [it for it in items if not writer.is_done(*it)]
        skipped = len(items) - len(todo)

        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"preprocess {name}", unit="scene", disable=not progress, dynamic_ncols=True)
        n_new = 0
        t_build = time.perf_counter()
        try:
            results: Iterator[dict[str, Any]]
            if workers == 1 or len(todo) <= 1:
                results = (_build_one(src, dest, sp, k, on_error) for sp, k in todo)
                n_new = _consume(results, writer, bar)
            else:
                ctx = mp.get_context("spawn")
                chunk = max(1, min(16, len(todo) // (workers * 8)))
                with ctx.Pool(workers, initializer=_init_worker,
                              initargs=(name, adapter_target(name), str(root), dict(adapter_options), str(dest),
                                        on_error)) as pool:
                    n_new = _consume(pool.imap_unordered(_work, todo, chunksize=chunk), writer, bar)
        finally:
            bar.close()
            writer.flush()
        elapsed = time.perf_counter() - t_build
        summary = _summary(writer.state, writer.manifest, writer.root, {
            "scenes_new": n_new,
            "scenes_skipped": skipped,
            "seconds": round(time.perf_counter() - t_start, 3),
            "scenes_per_s": round(n_new / elapsed, 3) if elapsed > 0 and n_new else None,
        })
        writer.set_summary(summary)
        return summary


def _consume(results: Iterator[dict[str, Any]], writer: _Writer, bar: Any) -> int:
    n = 0
    for res in results:
        writer.record(res)
        n += res["error"] is None
        bar.update(1)
    return n


def _link_or_copy(src: Path, dst: Path) -> None:
    if dst.exists() and dst.stat().st_size == src.stat().st_size:
        return
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.merge.tmp")
    if tmp.exists():
        tmp.unlink()
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copy2(src, tmp)
    os.replace(tmp, dst)


def merge_shards(
    out: str | os.PathLike[str], shard_dirs: Sequence[str | os.PathLike[str]] | None = None,
    allow_partial: bool = False,
) -> dict[str, Any]:
    """Merge the shard dataset directories (default: every ``out/shards/<i>-of-<n>``) into ``out``.

    Checks that the shards come from one run (same dataset, root, options and ``n``) and, unless
    ``allow_partial``, that all ``n`` shards are present. Scene and map files are hard-linked (copied
    across file systems); scene ids are listed sorted per split (the adapters' key order). Returns
    the merged summary (also stored in ``out/manifest.json``).
    """
    out = Path(out)
    dirs = [Path(d) for d in shard_dirs] if shard_dirs is not None else sorted(
        d for d in (out / "shards").glob("*-of-*") if d.is_dir() and _SHARD_DIR_RE.match(d.name))
    if not dirs:
        raise CacheError(f"{out}: no shard directories under {out / 'shards'} (run preprocess with shard=(i, n))")
    readers = [DatasetDir(d) for d in dirs]
    states = []
    for d, r in zip(dirs, readers, strict=True):
        st = r.manifest.get("preprocess")
        if st is None or st.get("shard") is None:
            raise CacheError(f"{d}: not a preprocess shard (no shard state in its manifest)")
        states.append(st)
    first = states[0]
    for d, st in zip(dirs, states, strict=True):
        for k in ("dataset", "root", "options"):
            if st[k] != first[k]:
                raise CacheError(f"{d}: shard has {k}={st[k]!r}, but {dirs[0]} has {first[k]!r}; not one run")
        if st["shard"][1] != first["shard"][1]:
            raise CacheError(f"{d}: shard of {st['shard'][1]}, but {dirs[0]} is a shard of {first['shard'][1]}")
    n = first["shard"][1]
    have = sorted({st["shard"][0] for st in states})
    if not allow_partial and have != list(range(n)):
        missing = sorted(set(range(n)) - set(have))
        raise CacheError(f"{out}: shards {missing} of {n} are missing; run them or pass allow_partial=True")
    source = readers[0].source
    merged_state: dict[str, Any] = {"dataset": first["dataset"], "root": first["root"], "options": first["options"],
                                    "shard": None, "merged_from": [str(d) for d in dirs]}
    if (out / "manifest.json").exists():
        old = DatasetDir(out).manifest
        if old.get("source") != source:
            raise CacheError(f"{out}: holds source {old.get('source')!r}, not {source!r}")
    w = DatasetWriter(out, source)
    splits: dict[str, set[str]] = {}
    maps: list[str] = []
    stats: dict[str, Any] = {"agents_by_type": {}, "scenes_by_split": {}, "scene_drops": {}, "map_drops": {},
                             "timesteps": 0}
    errors: dict[str, str] = {}
    done: dict[str, set[str]] = {}
    map_home: dict[str, Path] = {}
    seconds = 0.0
    for d, r, st in zip(dirs, readers, states, strict=True):
        for sp in r.splits:
            for sid in r.scene_ids(sp):
                f = safe_name(sid) + ".npz"
                _link_or_copy(d / "scenes" / sp / f, out / "scenes" / sp / f)
                splits.setdefault(sp, set()).add(sid)
        for mid in r.manifest["maps"]:
            if mid not in map_home:
                map_home[mid] = d
                maps.append(mid)
                mp_src = d / "maps" / f"{safe_name(mid)}.npz"
                _link_or_copy(mp_src, out / "maps" / mp_src.name)
                if _drops_path(mp_src).is_file():
                    _link_or_copy(_drops_path(mp_src), _drops_path(out / "maps" / mp_src.name))
        s = st["stats"]
        for k in ("agents_by_type", "scenes_by_split", "scene_drops"):
            _add(stats[k], s[k])
        stats["timesteps"] += s["timesteps"]
        errors.update(st.get("errors", {}))
        for sp, keys in st.get("done", {}).items():
            done.setdefault(sp, set()).update(keys)
        seconds += float(r.manifest.get("summary", {}).get("seconds") or 0.0)
    for mid, d in map_home.items():  # every map once, from the shard that wrote it
        side = _drops_path(d / "maps" / f"{safe_name(mid)}.npz")
        if side.is_file():
            _add(stats["map_drops"], json.loads(side.read_text()))
    w.manifest["splits"] = {sp: sorted(ids) for sp, ids in splits.items()}
    w.manifest["maps"] = maps
    merged_state.update({"stats": stats, "errors": errors, "scan_drops": first.get("scan_drops", {}),
                         # an unsharded run into ``out`` resumes the merged cache instead of rebuilding it
                         "done": {sp: sorted(keys) for sp, keys in done.items()}})
    w.manifest["preprocess"] = merged_state
    summary = _summary(merged_state, w.manifest, out,
                       {"shards": len(dirs), "of": n, "seconds_sum_shards": round(seconds, 3)})
    w.set_summary(summary)
    return summary


__all__ = ["effective_options", "merge_shards", "parse_shard", "preprocess", "remove_orphan_temp_files", "shard_dir"]
