"""Regression tests for the reliability cases of issue 15, found by feeding simmf truncated, malformed,
malicious and interrupted inputs: no silent leakage, no silent garbage, one clear error line,
deterministic and resumable. Small inputs only (the whole module runs in well under a minute)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from conftest import shared_data_dir
from simmf.cli import app
from simmf.scene.cache import CacheError
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.preprocess import merge_shards, preprocess
from simmf.sources.synthetic import SyntheticConfig, generate_dataset

TINY = SyntheticConfig(layout="intersection", duration_s=2.0, warmup_s=1.0)


def run_cli(*args: str) -> Any:
    """Run ``simmf ARGS``; returns the click result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(app, list(args))


def assert_one_line_error(res: Any, *needles: str) -> str:
    """A user error: exit 2, no traceback, one ``simmf: error:`` line containing every needle."""
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2, (res.exit_code, res.output)
    assert "Traceback" not in res.output and "Error:" not in res.stderr.split("simmf: error:")[0], res.stderr
    lines = [ln for ln in res.stderr.splitlines()  # not progress bars or warnings
             if ln.strip() and "|" not in ln and not ln.startswith("simmf: warning:")]
    assert len(lines) == 1 and lines[0].startswith("simmf: error: "), res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return str(lines[0])


@pytest.fixture(scope="module")
def mini_eth_ucy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The real ETH/UCY tree cut to its first 120 rows per file (15 scenes, ~1 s to preprocess)."""
    src = shared_data_dir("eth-ucy")
    root = tmp_path_factory.mktemp("eth_ucy_mini")
    for f in sorted(src.glob("*/*.txt")):
        dst = root / f.parent.name / f.name
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_text("".join(f.read_text().splitlines(keepends=True)[:120]))
    return root


# --- case 1: generate into an existing folder ------------------------------------------------------


def _splits_of(ds: DatasetDir) -> dict[str, str]:
    seen: dict[str, str] = {}
    for sp in ds.splits:
        for sid in ds.scene_ids(sp):
            assert sid not in seen, f"{sid} in {seen[sid]} and {sp}"
            seen[sid] = sp
    return seen


def test_generate_refuses_other_options_in_existing_folder(tmp_path: Path) -> None:
    out = tmp_path / "syn"
    ds = generate_dataset(out, 10, seed=0, config=TINY, progress=False)
    before = json.loads((out / "manifest.json").read_text())
    for kwargs, field in (({"n_scenes": 20}, "n_scenes=10"), ({"seed": 100}, "seed=0"),
                          ({"config": SyntheticConfig(layout="merge", duration_s=2.0, warmup_s=1.0)},
                           "config.layout")):
        args: dict[str, Any] = {"n_scenes": 10, "seed": 0, "config": TINY, **kwargs}
        with pytest.raises(CacheError, match=field):
            generate_dataset(out, args.pop("n_scenes"), progress=False, **args)
    assert json.loads((out / "manifest.json").read_text()) == before  # nothing written
    # the same options resume (nothing new); --force replaces the folder whole
    assert generate_dataset(out, 10, seed=0, config=TINY, progress=False).manifest["summary"]["generated_now"] == 0
    ds = generate_dataset(out, 20, seed=0, config=TINY, progress=False, force=True)
    assert {s: len(ds.scene_ids(s)) for s in ds.splits} == {"train": 16, "val": 2, "test": 2}
    assert len(_splits_of(ds)) == 20  # no scene id in two splits
    assert len(list((out / "scenes" / "train").glob("*.npz"))) == 16


def test_generate_refuses_a_partial_folder_of_another_plan(tmp_path: Path) -> None:
    """A folder whose manifest lacks recorded options (older simmf, interrupted) is checked scene by scene."""
    out = tmp_path / "syn"
    generate_dataset(out, 10, seed=0, config=TINY, progress=False)
    m = json.loads((out / "manifest.json").read_text())
    del m["generate"]
    m["summary"] = {}
    (out / "manifest.json").write_text(json.dumps(m))
    # seed 8 is val of 10 scenes but train of 20
    with pytest.raises(CacheError, match=r"split 'val' holds .*000008.*split 'train'"):
        generate_dataset(out, 20, seed=0, config=TINY, progress=False)
    ds = generate_dataset(out, 10, seed=0, config=TINY, progress=False)  # the same plan resumes
    assert ds.manifest["summary"]["generated_now"] == 0


def test_generate_cli_refuses_and_force(tmp_path: Path) -> None:
    out = str(tmp_path / "syn")
    common = ["--duration", "2", "--layout", "intersection"]
    assert run_cli("generate", "--out", out, "--scenes", "4", *common).exit_code == 0
    assert_one_line_error(run_cli("generate", "--out", out, "--scenes", "6", *common), "n_scenes=4", "--force")
    res = run_cli("generate", "--out", out, "--scenes", "6", "--force", *common)
    assert res.exit_code == 0 and "wrote 6 scenes" in res.stdout
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    assert_one_line_error(run_cli("generate", "--out", str(other), "--scenes", "2", "--force", *common),
                          "not a simmf dataset")
    cache = tmp_path / "cache"  # a preprocessed cache is never deleted, even with --force
    preprocess_like = DatasetDir(out).manifest | {"source": "eth_ucy"}
    cache.mkdir()
    (cache / "manifest.json").write_text(json.dumps(preprocess_like))
    assert_one_line_error(run_cli("generate", "--out", str(cache), "--scenes", "2", "--force", *common),
                          "'eth_ucy' dataset")
    assert (cache / "manifest.json").is_file()
    assert (other / "keep.txt").read_text() == "mine"


# --- case 3 / 8 / 9: preprocess manifest order, merged caches, option defaults, orphan temp files ---------


def test_preprocess_manifest_does_not_depend_on_workers_or_completion_order(mini_eth_ucy: Path,
                                                                           tmp_path: Path) -> None:
    import simmf.sources.preprocess as pp

    one = preprocess("eth_ucy", mini_eth_ucy, tmp_path / "one", progress=False)
    two = preprocess("eth_ucy", mini_eth_ucy, tmp_path / "two", workers=2, progress=False)
    m1 = json.loads((tmp_path / "one" / "manifest.json").read_text())
    m2 = json.loads((tmp_path / "two" / "manifest.json").read_text())
    assert m1["splits"] == m2["splits"] and m1["preprocess"]["done"] == m2["preprocess"]["done"]
    assert one["agents"] == two["agents"]
    # completion order reversed (what imap_unordered may do): the manifest still lists keys sorted
    orig = pp._consume

    def reversed_consume(results: Any, writer: Any, bar: Any) -> int:
        return orig(iter(list(results)[::-1]), writer, bar)

    pp._consume = reversed_consume  # type: ignore[assignment]
    try:
        preprocess("eth_ucy", mini_eth_ucy, tmp_path / "rev", progress=False)
    finally:
        pp._consume = orig  # type: ignore[assignment]
    m3 = json.loads((tmp_path / "rev" / "manifest.json").read_text())
    assert m3["splits"] == m1["splits"] and m3["preprocess"]["done"] == m1["preprocess"]["done"]
    assert all(ids == sorted(ids) for ids in m1["splits"].values())


def test_merged_shard_cache_resumes_as_merged(mini_eth_ucy: Path, tmp_path: Path) -> None:
    out = tmp_path / "cache"
    full = preprocess("eth_ucy", mini_eth_ucy, tmp_path / "full", progress=False)
    for i in range(2):
        preprocess("eth_ucy", mini_eth_ucy, out, shard=(i, 2), progress=False)
    merged = merge_shards(out)
    assert merged["scenes"] == full["scenes"] == 15 and merged["agents"] == full["agents"]
    again = preprocess("eth_ucy", mini_eth_ucy, out, progress=False)
    assert again["scenes_new"] == 0 and again["scenes_skipped"] == 15
    assert again["scenes"] == full["scenes"] and again["agents"] == full["agents"]
    assert DatasetDir(out).manifest["splits"] == DatasetDir(tmp_path / "full").manifest["splits"]


def test_option_defaults_equal_explicit_values_and_unknown_options(mini_eth_ucy: Path, tmp_path: Path) -> None:
    out = tmp_path / "cache"
    preprocess("eth_ucy", mini_eth_ucy, out, progress=False)
    again = preprocess("eth_ucy", mini_eth_ucy, out, progress=False, test_scene="zara1")  # the default
    assert again["scenes_new"] == 0 and again["options"]["test_scene"] == "zara1"
    with pytest.raises(CacheError, match="test_scene"):
        preprocess("eth_ucy", mini_eth_ucy, out, progress=False, test_scene="eth")
    # a cache written before the defaults were recorded (options {}) resumes with the default given
    m = json.loads((out / "manifest.json").read_text())
    m["preprocess"]["options"] = {}
    (out / "manifest.json").write_text(json.dumps(m))
    assert preprocess("eth_ucy", mini_eth_ucy, out, progress=False, test_scene="zara1")["scenes_new"] == 0
    assert_one_line_error(run_cli("preprocess", "--dataset", "eth_ucy", "--root", str(mini_eth_ucy), "--out",
                                  str(tmp_path / "x"), "--opt", "bogus=1"), "unknown option 'bogus'", "test_scene")


def test_orphan_temp_files_are_removed_on_the_next_run(mini_eth_ucy: Path, tmp_path: Path) -> None:
    out = tmp_path / "cache"
    preprocess("eth_ucy", mini_eth_ucy, out, progress=False, split="val")
    orphans = [out / "scenes" / "val" / ".biwi_eth_val.npz.abc123.tmp", out / ".manifest.json.x1.tmp"]
    for f in orphans:  # what kill -9 inside atomic_write_bytes leaves
        f.write_bytes(b"partial")
    preprocess("eth_ucy", mini_eth_ucy, out, progress=False)
    assert not any(f.exists() for f in orphans)
    assert not list(out.rglob("*.tmp"))


# --- case 2: corrupted / NaN checkpoints, non-finite predictions, strict JSON ----------------------------

BUNDLED = Path(__file__).resolve().parents[1] / "src" / "simmf" / "resources" / "synthetic_simmf.ckpt"


def _flip_one_byte_per_tensor(src: Path, dst: Path) -> int:
    """Copy ``src`` flipping the middle byte of every stored tensor (zip member ``*/data/<n>``)."""
    import zipfile

    raw = bytearray(src.read_bytes())
    n = 0
    with zipfile.ZipFile(src) as z:
        for info in z.infolist():
            if "/data/" not in info.filename or info.file_size == 0:
                continue
            name_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little")
            extra_len = int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
            start = info.header_offset + 30 + name_len + extra_len
            raw[start + info.file_size // 2] ^= 0x40
            n += 1
    dst.write_bytes(bytes(raw))
    return n


def test_bit_flipped_checkpoint_is_refused(tmp_path: Path) -> None:
    from simmf.training.checkpoint import CheckpointError, load_checkpoint

    bad = tmp_path / "last.ckpt"
    assert _flip_one_byte_per_tensor(BUNDLED, bad) > 10
    with pytest.raises(CheckpointError, match="CRC-32"):
        load_checkpoint(bad)
    res = run_cli("predict", "synthetic:intersection:0", "--checkpoint", str(bad), "--out", str(tmp_path / "p.png"),
                  "--json", str(tmp_path / "p.json"))
    assert_one_line_error(res, str(bad), "CRC-32")
    assert not (tmp_path / "p.json").exists()


def test_random_bytes_and_truncated_checkpoints_give_one_line(tmp_path: Path) -> None:
    import random

    rnd = tmp_path / "random.ckpt"
    rnd.write_bytes(random.Random(0).randbytes(4096))
    trunc = tmp_path / "trunc.ckpt"
    trunc.write_bytes(BUNDLED.read_bytes()[: BUNDLED.stat().st_size // 2])
    for p in (rnd, trunc):
        assert_one_line_error(run_cli("export", str(p), str(tmp_path / "x.ckpt")), str(p), "checkpoint")


def test_non_finite_weights_are_refused(tmp_path: Path) -> None:
    import torch

    from simmf.training.checkpoint import CheckpointError, load_checkpoint

    ck = torch.load(BUNDLED, map_location="cpu", weights_only=True)
    key = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
    ck["state_dict"][key] = torch.full_like(ck["state_dict"][key], float("nan"))
    nan = tmp_path / "nan.ckpt"
    torch.save(ck, nan)
    with pytest.raises(CheckpointError, match=f"non-finite.*{key}"):
        load_checkpoint(nan)
    res = run_cli("predict", "synthetic:intersection:0", "--checkpoint", str(nan), "--out", str(tmp_path / "p.png"),
                  "--json", str(tmp_path / "p.json"))
    assert_one_line_error(res, "non-finite", key)


def test_predictor_refuses_non_finite_trajectories_and_json_is_strict(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from simmf.model.simmf import SIMMF
    from simmf.predictor import Predictor
    from simmf.sources.resolve import resolve_scene

    sc = resolve_scene("synthetic:intersection:0")
    p = Predictor.from_checkpoint(BUNDLED, 2)
    ok = p.predict(sc, sc.num_timesteps // 2)
    assert len(ok.agent_ids) > 1
    res = run_cli("predict", "synthetic:intersection:0", "--checkpoint", str(BUNDLED), "--modes", "2",
                  "--out", str(tmp_path / "p.png"), "--json", str(tmp_path / "p.json"))
    assert res.exit_code == 0, res.output
    json.loads((tmp_path / "p.json").read_text(), parse_constant=lambda c: pytest.fail(f"bare {c} in JSON"))

    orig = SIMMF.predict

    def poisoned(self: Any, batch: Any, k: int) -> Any:
        out = orig(self, batch, k)
        out.trajectories[1, :, -1] = float("nan")  # one agent's last step
        return out

    monkeypatch.setattr(SIMMF, "predict", poisoned)
    with pytest.raises(ValueError, match=r"non-finite .* 1 of \d+ agents"):
        p.predict(sc, sc.num_timesteps // 2)
    (tmp_path / "p.json").unlink()
    res = run_cli("predict", "synthetic:intersection:0", "--checkpoint", str(BUNDLED), "--modes", "2",
                  "--out", str(tmp_path / "p.png"), "--json", str(tmp_path / "p.json"))
    assert_one_line_error(res, "non-finite")
    assert not (tmp_path / "p.json").exists()


# --- case 5: corrupt ScenarioNet pickles under --on-error -------------------------------------------------


def _bomb(size: int) -> bytes:
    """12 bytes: protocol 4, BINBYTES8 declaring ``size`` bytes, STOP (MemoryError / OverflowError before)."""
    return b"\x80\x04\x8e" + size.to_bytes(8, "little") + b"."


@pytest.mark.parametrize("payload,why", [
    (_bomb(2**40), "expected 1099511627776 bytes"),
    (_bomb(2**63 + 5), "sys.maxsize"),
    (b"\x80\x04\x95" + (2**40).to_bytes(8, "little") + b"N.", "frame of"),
    (b"\x80\x04\x8c\x05posix\x8c\x06system\x93\x8c\x02id\x85R.", "truncated or corrupt|not allowed"),
    (b"\x80\x04cos\nsystem\n(S'id'\ntR.", "not allowed"),
    (b"\x80\x04]\x94(K\x01K\x02", "truncated"),
])
def test_safe_load_pickle_caps_declared_sizes(tmp_path: Path, payload: bytes, why: str) -> None:
    from simmf.sources.base import SourceError
    from simmf.sources.scenarionet import safe_load_pickle

    p = tmp_path / "x.pkl"
    p.write_bytes(payload)
    with pytest.raises(SourceError, match=why) as ei:
        safe_load_pickle(p)
    assert str(p) in str(ei.value)


def test_corrupt_scenarionet_pickles_are_counted_skips_or_one_line(tmp_path: Path) -> None:
    real = shared_data_dir("nuscenes-mini-scenarionet") / "nuscenes_2" / "0.pkl"  # a real scene, 0.65 MB
    root = tmp_path / "sn"
    root.mkdir()
    (root / "0.pkl").write_bytes(real.read_bytes())
    (root / "bomb.pkl").write_bytes(_bomb(2**40))
    (root / "overflow.pkl").write_bytes(_bomb(2**63 + 5))
    (root / "half.pkl").write_bytes(real.read_bytes()[: real.stat().st_size // 2])  # not in any summary
    res = run_cli("preprocess", "--dataset", "scenarionet", "--root", str(root), "--out", str(tmp_path / "c"))
    assert_one_line_error(res, "bomb.pkl", "expected 1099511627776 bytes")
    s = preprocess("scenarionet", root, tmp_path / "c", on_error="skip", progress=False)
    assert sorted(s["errors"]) == ["unreadable:bomb.pkl", "unreadable:half.pkl", "unreadable:overflow.pkl"]
    assert s["scenes"] == 1 and all("corrupt pickle" in v for v in s["errors"].values())


# --- case 9: CSV corruptions for the INTERACTION and ETH/UCY readers (hypothesis) ------------------------
#
# Property: a corrupted file is either refused with one SourceError naming the file, or read exactly as a
# clean file holding the rows that a strict reference grammar finds in it (the same arrays and the same
# drop counts). Never a traceback, never a silently coerced / NaN-filled / partially read row.

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_TOKENS = ["", " ", "nan", "NaN", "inf", "-inf", "abc", "1e999", "0x10", "1_0", '"1"', "#", "1.5", "-3", "7", "1e2",
           " 4 ", "\t", ",", "\r", "\n", "P4", "car", "pedestrian/bicycle", "NA", "null", "1,", "\x00", "é"]

_INSERTS = ["#", "\t", ",", "\r", "\n", " ", '"', "nan", "1", ".", "e", "-", "_"]


def _lines(text: str) -> list[str]:
    """Universal newlines, as both readers split."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def _number(tok: str, integer: bool = False) -> float | None:
    t = tok.strip(" ")
    if not _NUMBER.fullmatch(t):
        return None
    v = float(t)
    if not np.isfinite(v) or (integer and v % 1 != 0):
        return None
    return v


@st.composite
def corruptions(draw: st.DrawFn, text: str) -> bytes:
    """Up to three edits of ``text``: truncation, field replacement, character insert / delete, duplicated or
    deleted lines, random bytes."""
    data = text.encode()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["truncate", "field", "field", "field", "insert", "delete", "dup", "drop",
                                     "bytes"]))
        if kind == "truncate":
            data = data[:draw(st.integers(0, max(len(data) - 1, 0)))]
        elif kind in ("field", "dup", "drop"):
            lines = data.decode(errors="surrogateescape").split("\n")
            i = draw(st.integers(0, len(lines) - 1))
            if kind == "dup":
                lines.insert(i, lines[i])
            elif kind == "drop":
                del lines[i]
            else:
                sep = "\t" if "\t" in lines[i] else ","
                fields = lines[i].split(sep)
                fields[draw(st.integers(0, len(fields) - 1))] = draw(st.sampled_from(_TOKENS))
                lines[i] = sep.join(fields)
            data = "\n".join(lines).encode(errors="surrogateescape")
        elif kind == "insert":
            pos = draw(st.integers(0, len(data)))
            data = data[:pos] + draw(st.sampled_from(_INSERTS)).encode() + data[pos:]
        elif kind == "delete" and data:
            pos = draw(st.integers(0, len(data) - 1))
            data = data[:pos] + data[pos + draw(st.integers(1, 3)):]
        else:
            pos = draw(st.integers(0, len(data)))
            data = data[:pos] + draw(st.binary(min_size=1, max_size=4)) + data[pos:]
    return data


def _eth_reference(data: bytes) -> str | None:
    """The clean ETH/UCY text holding the rows of ``data``, or None where the grammar refuses it."""
    try:
        text = data.decode()
    except UnicodeDecodeError:
        return None
    rows, seen = [], set()
    for ln in _lines(text):
        if not ln.strip(" \t"):
            continue
        f = ln.split("\t")
        if len(f) != 4:
            return None
        vals = [_number(f[0], True), _number(f[1], True), _number(f[2]), _number(f[3])]
        if any(v is None for v in vals) or vals[0] % 10 != 0 or (vals[0], vals[1]) in seen:  # type: ignore[operator]
            return None
        seen.add((vals[0], vals[1]))
        rows.append("\t".join(x.strip(" ") for x in f))
    return "\n".join(rows) + "\n" if rows else None


def _close(a: Any, b: Any) -> None:
    """Equal up to 1e-12: numpy's SIMD arctan2 (headings from velocities) can differ in the last bit with the
    arrays' memory alignment, so identical inputs may give results 1 ulp apart."""
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True)


def _same_scene(a: Any, b: Any) -> None:
    assert list(a.agent_ids) == list(b.agent_ids)
    np.testing.assert_array_equal(a.valid, b.valid)
    _close(a.states, b.states)
    np.testing.assert_array_equal(a.timestamps, b.timestamps)


@pytest.fixture(scope="module")
def eth_text() -> str:
    f = shared_data_dir("eth-ucy") / "all_data" / "crowds_zara01.txt"
    return "".join(f.read_text().splitlines(keepends=True)[:48])


@pytest.fixture(scope="module")
def interaction_texts() -> tuple[str, str]:
    d = shared_data_dir("interaction") / "recorded_trackfiles" / "DR_USA_Intersection_EP0"
    v = (d / "vehicle_tracks_000.csv").read_text().splitlines(keepends=True)
    p = (d / "pedestrian_tracks_000.csv").read_text().splitlines(keepends=True)
    return "".join(v[:1] + v[1:40] + v[300:330]), "".join(p[:30])


def test_eth_ucy_reader_under_csv_corruptions(eth_text: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    from simmf.sources.base import DropCounter, SourceError
    from simmf.sources.eth_ucy import read_tracks

    work = tmp_path_factory.mktemp("eth_fuzz")

    @settings(max_examples=250, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(corruptions(eth_text))
    def check(data: bytes) -> None:
        bad, clean = work / "bad.txt", work / "clean.txt"
        bad.write_bytes(data)
        ref = _eth_reference(data)
        d1 = DropCounter()
        if ref is None:
            with pytest.raises(SourceError, match=re.escape(str(bad))):
                read_tracks(bad, d1)
            return
        clean.write_text(ref)
        d2 = DropCounter()
        _same_scene(read_tracks(bad, d1), read_tracks(clean, d2))
        assert d1.as_dict() == d2.as_dict()

    check()


def _csv_reference(data: bytes) -> str | None:
    """The clean CSV text holding the fields of ``data`` (stripped), or None where its grammar refuses it:
    not UTF-8, a NUL, a quote, a row whose field count differs from the header's, a malformed token."""
    try:
        text = data.decode()
    except UnicodeDecodeError:
        return None
    if "\x00" in text or '"' in text:
        return None
    lines = [ln for ln in _lines(text) if ln != ""]
    if not lines:
        return None
    header = lines[0].split(",")
    out = [",".join(header)]
    for ln in lines[1:]:
        f = [x.strip(" ") for x in ln.split(",")]
        if len(f) != len(header):
            return None
        for name, tok in zip(header, f, strict=True):
            if name == "track_id" and not re.fullmatch(r"[A-Za-z0-9_.-]+", tok):
                return None
            if name == "agent_type" and not re.fullmatch(r"[a-z/]+", tok):
                return None
            if name not in ("track_id", "agent_type") and _number(tok) is None:
                return None
            if name in ("length", "width") and (_number(tok) or 0.0) <= 0:
                return None
        out.append(",".join(f))
    return "\n".join(out) + "\n"


def test_interaction_reader_under_csv_corruptions(interaction_texts: tuple[str, str],
                                                  tmp_path_factory: pytest.TempPathFactory) -> None:
    from simmf.sources.base import SourceError
    from simmf.sources.interaction import InteractionSource

    vtext, ptext = interaction_texts
    root = tmp_path_factory.mktemp("interaction_fuzz")
    d = root / "recorded_trackfiles" / "DR_USA_Intersection_EP0"
    d.mkdir(parents=True)
    clean_root = tmp_path_factory.mktemp("interaction_clean")
    cd = clean_root / "recorded_trackfiles" / "DR_USA_Intersection_EP0"
    cd.mkdir(parents=True)

    def read(r: Path) -> Any:
        src = InteractionSource(r)
        try:
            rec = src._read_recording("DR_USA_Intersection_EP0", "000")
        except SourceError as e:
            return e
        return rec, src.drop_report()

    @settings(max_examples=200, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(st.booleans(), st.data())
    def check(vehicle: bool, data: st.DataObject) -> None:
        bad = data.draw(corruptions(vtext if vehicle else ptext))
        name = "vehicle_tracks_000.csv" if vehicle else "pedestrian_tracks_000.csv"
        other, other_text = ("pedestrian_tracks_000.csv", ptext) if vehicle else ("vehicle_tracks_000.csv", vtext)
        (d / name).write_bytes(bad)
        (d / other).write_text(other_text)
        got = read(root)
        ref = _csv_reference(bad)
        if ref is None:
            assert isinstance(got, SourceError), f"accepted a file its grammar refuses: {bad!r}"
            assert str(d / name) in str(got) or str(d) in str(got)
            return
        (cd / name).write_text(ref)
        (cd / other).write_text(other_text)
        want = read(clean_root)
        if isinstance(want, SourceError):  # refused for its content (duplicates, timestamps, ...): both are
            assert isinstance(got, SourceError), f"accepted {bad!r}"
            assert str(got).replace(str(root), "") == str(want).replace(str(clean_root), "")
            return
        assert not isinstance(got, SourceError), got
        (r1, d1), (r2, d2) = got, want
        assert d1 == d2
        if r1 is None or r2 is None:
            assert r1 is None and r2 is None
            return
        assert list(r1.ids) == list(r2.ids) and r1.frame0 == r2.frame0
        np.testing.assert_array_equal(r1.types, r2.types)
        np.testing.assert_array_equal(r1.valid, r2.valid)
        _close(r1.states, r2.states)
        np.testing.assert_array_equal(r1.sizes, r2.sizes)

    check()


def test_interaction_named_corruptions(interaction_texts: tuple[str, str], tmp_path: Path) -> None:
    """The cases of issue 15: NaN width, a file cut right after a field separator, a non-number, a bad map."""
    from simmf.sources.base import SourceError
    from simmf.sources.interaction import InteractionSource, read_lanelet_map

    vtext, _ = interaction_texts
    d = tmp_path / "recorded_trackfiles" / "DR_USA_Intersection_EP0"
    d.mkdir(parents=True)
    f = d / "vehicle_tracks_000.csv"
    lines = vtext.splitlines()
    row = lines[5].split(",")
    cases = {
        "nan width": ("\n".join([*lines[:5], ",".join([*row[:-1], "NaN"]), *lines[6:]]), r"field 'width' is 'NaN'"),
        "cut after the last separator": (vtext[: vtext.rindex(",") + 1], r"field 'width' is NaN \(empty\) on line 70"),
        "cut after a separator": (vtext[: vtext.rindex("\n", 0, len(vtext) - 1) + 13],  # "4,140,14000,"
                                  r"line 70 has \d+ fields, the header 11"),
        "x = abc": ("\n".join([*lines[:5], ",".join([*row[:4], "abc", *row[5:]]), *lines[6:]]),
                    r"field 'x' is 'abc' on line 6; expected a finite number"),
    }
    for name, (text, why) in cases.items():
        f.write_text(text)
        with pytest.raises(SourceError, match=why) as ei:
            InteractionSource(tmp_path)._read_recording("DR_USA_Intersection_EP0", "000")
        assert str(f) in str(ei.value), name
    osm = tmp_path / "maps" / "broken.osm"
    osm.parent.mkdir()
    osm.write_text("<?xml version='1.0'?>\n<osm><node id='1' lat='0' lon='0'><tag k='a'</osm>")
    with pytest.raises(SourceError, match=re.escape(str(osm))):
        read_lanelet_map(osm, "interaction:broken")


# --- case 6 / 9: user errors are one line naming the field -----------------------------------------------


@pytest.fixture(scope="module")
def train_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("train_data") / "data"
    generate_dataset(root, 6, seed=3, config=SyntheticConfig(layout="intersection", duration_s=12.0),
                     progress=False)
    return root


def test_cli_user_errors_are_one_line(train_data: Path, tmp_path: Path) -> None:
    import torch

    assert_one_line_error(run_cli("train", "--config", "tiny", "--data", str(train_data), "--out",
                                  str(tmp_path / "r"), "trainer.max_steps=-5"), "'trainer.max_steps'", "-5")
    assert_one_line_error(run_cli("show", str(train_data), "--index", "99", "--out", str(tmp_path / "s.png")),
                          "index 99", "'train' has 4 scenes")
    assert_one_line_error(run_cli("evaluate", "--checkpoint", str(BUNDLED), "--data", str(train_data), "--out",
                                  str(tmp_path / "ev"), "--stride", "0"), "--stride", "got 0")
    ck = torch.load(BUNDLED, map_location="cpu", weights_only=True)
    del ck["simmf"]["model_config"]
    torch.save(ck, tmp_path / "nomodel.ckpt")
    assert_one_line_error(run_cli("export", str(tmp_path / "nomodel.ckpt"), str(tmp_path / "x.ckpt")),
                          "nomodel.ckpt", "'model_config'")


# --- case 4 / 7: kill -9 and resume equals uninterrupted; a changed config on a run folder is refused ---------

_KILLER = """
import os, signal, sys
import lightning as L
import torch
import simmf.training.train as tr
from simmf.training.config import load_train_config

torch.set_num_threads(1)
mode, k, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3:]


class Kill(L.Callback):  # kill -9 at the start of step k (its checkpoint is written) or of epoch k
    def on_train_batch_start(self, trainer, *a):
        if mode == "step" and trainer.global_step == k:
            os.kill(os.getpid(), signal.SIGKILL)

    def on_train_epoch_start(self, trainer, *a):
        if mode == "epoch" and trainer.current_epoch == k:
            os.kill(os.getpid(), signal.SIGKILL)


class Trainer(tr.L.Trainer):
    def __init__(self, *a, callbacks=(), **kw):
        super().__init__(*a, callbacks=[*callbacks, Kill()], **kw)


tr.L.Trainer = Trainer
tr.train(load_train_config("tiny", overrides))
"""


def _tiny(data: Path, out: Path, *more: str) -> list[str]:
    return [f"data.root={data}", f"out_dir={out}", "trainer.progress=false", "data.max_train_samples=12",
            "data.max_val_samples=4", "data.batch_size=4", "trainer.log_every_n_steps=1", "trainer.max_epochs=2",
            "model_overrides.map.enabled=false",  # no rasters: 10x faster; dropout and latent sampling use the RNG
            *more]


def _killed_then_resumed(data: Path, out: Path, mode: str, k: int, *more: str) -> Path:
    import os
    import signal
    import subprocess
    import sys

    from simmf.training.config import load_train_config
    from simmf.training.train import train

    script = out.parent / "killer.py"
    script.write_text(_KILLER)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, str(script), mode, str(k), *_tiny(data, out, *more)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    assert (out / "checkpoints" / "last.ckpt").is_file()
    train(load_train_config("tiny", _tiny(data, out, *more)))
    return out


@pytest.fixture(scope="module")
def uninterrupted(train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from simmf.training.config import load_train_config
    from simmf.training.train import train

    out = tmp_path_factory.mktemp("full") / "run"
    res = train(load_train_config("tiny", _tiny(train_data, out)))
    assert res.epochs == 2 and res.steps >= 4  # at least 2 steps per epoch: a mid-epoch kill exists
    return out


def _same_run(a: Path, b: Path) -> None:
    import torch

    ca = torch.load(a / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    cb = torch.load(b / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert ca["global_step"] == cb["global_step"] and ca["epoch"] == cb["epoch"]
    for k, v in ca["state_dict"].items():
        assert torch.equal(v, cb["state_dict"][k]), f"weight {k} differs"  # bit for bit on CPU
    la = (a / "logs" / "metrics.csv").read_text()
    lb = (b / "logs" / "metrics.csv").read_text()
    assert la == lb and la.count("\n") > 4  # the log continued: every row of the killed run's steps kept


def test_kill_at_a_step_and_resume_equals_uninterrupted(uninterrupted: Path, train_data: Path,
                                                        tmp_path: Path) -> None:
    # kill -9 at step 3: one step into epoch 1, after its step checkpoint (one checkpoint per step)
    out = _killed_then_resumed(train_data, tmp_path / "run", "step", 3, "trainer.checkpoint_every_n_steps=1")
    _same_run(uninterrupted, out)


def test_kill_at_an_epoch_boundary_and_resume_equals_uninterrupted(uninterrupted: Path, train_data: Path,
                                                                   tmp_path: Path) -> None:
    # last.ckpt is the end-of-epoch-0 checkpoint (no step checkpoints); killed as epoch 1 starts
    out = _killed_then_resumed(train_data, tmp_path / "run", "epoch", 1, "trainer.checkpoint_every_n_steps=1000")
    _same_run(uninterrupted, out)


def test_changed_config_on_existing_run_folder_is_refused_before_writing(uninterrupted: Path, train_data: Path,
                                                                         tmp_path: Path) -> None:
    import shutil

    from simmf.training.config import load_train_config
    from simmf.training.train import train

    out = tmp_path / "r"
    shutil.copytree(uninterrupted, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    res = run_cli("train", "--config", "tiny", *_tiny(train_data, out, "model=scept"))
    assert_one_line_error(res, str(out), "model: 'simmf' -> 'scept'", "another --out")
    with pytest.raises(ValueError, match=r"optim\.lr"):
        train(load_train_config("tiny", _tiny(train_data, out, "optim.lr=0.5")))
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # nothing written
    # run-control fields may change: the finished run is resumed (nothing left to train), not refused
    assert train(load_train_config("tiny", _tiny(train_data, out, "trainer.devices=1"))).epochs == 2


def test_training_wall_time_survives_a_resume(uninterrupted: Path, train_data: Path, tmp_path: Path) -> None:
    # the checkpoint keeps the training wall time; re-running a finished run reports that time, not the
    # few milliseconds of its (empty) fit, so a benchmark that resumes finished runs keeps their real cost
    import shutil

    import torch

    from simmf.training.config import load_train_config
    from simmf.training.train import train

    out = tmp_path / "run"
    shutil.copytree(uninterrupted, out)
    stored = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    wall = float(stored["simmf_train_wall_s"])
    assert wall > 0.05  # several optimisation steps and validations
    res = train(load_train_config("tiny", _tiny(train_data, out)))
    assert res.steps == stored["global_step"] and wall <= res.wall_time_s < wall + 30.0
