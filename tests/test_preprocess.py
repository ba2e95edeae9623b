"""Preprocessing: cache layout, resume after a crash, workers, shards + merge, summaries."""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import shared_data_dir
from simmf.scene import Scene
from simmf.scene.cache import CacheError
from simmf.sources import registry
from simmf.sources.base import DropCounter, SourceError
from simmf.sources.dataset_dir import DatasetDir
from simmf.sources.preprocess import merge_shards, parse_shard, preprocess, shard_dir


class FakeSource:
    """A tiny in-memory adapter: 2 splits x ``n`` scenes, each dropping one agent; fails on request."""

    name = "fake"

    def __init__(self, root: Path, n: int = 5, fail_on: str | None = None, delay_s: float = 0.0) -> None:
        self.root, self.n, self.fail_on, self.delay_s = root, n, fail_on, delay_s
        self._drops = DropCounter()
        self.loaded: list[str] = []

    def splits(self) -> list[str]:
        return ["train", "val"]

    def scene_keys(self, split: str) -> list[str]:
        return [f"{split}/{i:03d}" for i in range(self.n)]

    def drop_report(self) -> dict[str, int]:
        return self._drops.as_dict()

    def load_scene(self, key: str) -> Scene:
        if key == self.fail_on:
            raise ValueError(f"broken scene {key}")
        time.sleep(self.delay_s)
        self.loaded.append(key)
        self._drops.add("agent_type:static")
        i = int(key.split("/")[1])
        st = np.zeros((i % 3 + 1, 4, 5))
        st[..., 0] = np.arange(4)
        return Scene.from_tracks(key.replace("/", "-"), "fake", 0.5, [f"a{j}" for j in range(i % 3 + 1)],
                                 [j % 2 for j in range(i % 3 + 1)], st)


@pytest.fixture
def fake() -> Any:
    registry.register("fake", f"{__name__}:FakeSource")
    yield "fake"
    registry._ADAPTERS.pop("fake", None)


def test_parse_shard() -> None:
    assert parse_shard("0/4") == (0, 4) and parse_shard(" 3 / 4 ") == (3, 4)
    for bad in ("4/4", "a/b", "1", "-1/3", "0/0"):
        with pytest.raises(ValueError, match="shard"):
            parse_shard(bad)


def test_preprocess_and_resume(fake: str, tmp_path: Path) -> None:
    out = tmp_path / "cache"
    with pytest.raises(SourceError, match=r"fake scene 'train/003'.*broken scene"):
        preprocess(fake, tmp_path, out, progress=False, fail_on="train/003")
    # the crash left the first three scenes listed (the manifest is flushed on the way out)
    ds = DatasetDir(out)
    assert ds.scene_ids("train") == ["train-000", "train-001", "train-002"]
    with pytest.raises(CacheError, match="fail_on"):  # another option set cannot resume this cache
        preprocess(fake, tmp_path, out, progress=False)
    s = preprocess(fake, tmp_path, out, progress=False, fail_on="train/003", on_error="skip")
    assert s["scenes_new"] == 6 and s["scenes_skipped"] == 3 and list(s["errors"]) == ["train/003"]
    assert s["scenes"] == 9 and s["splits"] == {"train": 4, "val": 5}
    again = preprocess(fake, tmp_path, out, progress=False, fail_on="train/003", on_error="skip")
    assert again["scenes_new"] == 0 and again["scenes_skipped"] == 9
    assert again["dropped"] == {"agent_type:static": 9}  # counted once per scene over all runs
    ds = DatasetDir(out)
    assert len(ds.scene_ids("val")) == 5 and ds.manifest["summary"]["scenes"] == 9
    sc = ds.load("val", "val-004")
    np.testing.assert_array_equal(sc.states[..., 0], np.broadcast_to(np.arange(4), (2, 4)))
    # agents by type: scene i has i % 3 + 1 agents, alternating vehicle / pedestrian
    assert s["agents_by_type"] == {"vehicle": 5 + 6, "pedestrian": 3 + 3}  # train 0, 1, 2, 4; val 0..4


def test_split_and_shards_merge(fake: str, tmp_path: Path) -> None:
    out = tmp_path / "sharded"
    sums = [preprocess(fake, tmp_path, out, shard=(i, 3), progress=False, n=7) for i in range(3)]
    assert [s["scenes"] for s in sums] == [5, 5, 4]  # 14 keys round-robin
    assert (shard_dir(out, (1, 3)) / "manifest.json").is_file()
    merged = merge_shards(out)
    ref = preprocess(fake, tmp_path, tmp_path / "plain", progress=False, n=7)
    ds, dref = DatasetDir(out), DatasetDir(tmp_path / "plain")
    for sp in dref.splits:
        assert ds.scene_ids(sp) == dref.scene_ids(sp)
        for sid in ds.scene_ids(sp):
            np.testing.assert_array_equal(ds.load(sp, sid).states, dref.load(sp, sid).states)
    for k in ("scenes", "splits", "agents_by_type", "dropped", "timesteps"):
        assert merged[k] == ref[k], k
    os.remove(shard_dir(out, (2, 3)) / "manifest.json")
    with pytest.raises(CacheError, match="not a simmf dataset directory"):
        merge_shards(out)
    with pytest.raises(CacheError, match=r"shards \[2\] of 3 are missing"):
        merge_shards(out, [shard_dir(out, (0, 3)), shard_dir(out, (1, 3))])
    part = preprocess(fake, tmp_path, tmp_path / "val_only", split="val", progress=False)
    assert part["splits"] == {"val": 5}
    with pytest.raises(KeyError, match="no split 'test'"):
        preprocess(fake, tmp_path, tmp_path / "x", split="test", progress=False)


def test_interaction_workers_and_map_once(tmp_path: Path) -> None:
    root = shared_data_dir("interaction")
    one = preprocess("interaction", root, tmp_path / "w1", progress=False)
    two = preprocess("interaction", root, tmp_path / "w2", workers=2, progress=False)
    for k in ("scenes", "splits", "agents_by_type", "dropped", "maps", "timesteps"):
        assert one[k] == two[k], k
    assert one["scenes"] == 134 and one["maps"] == 6
    assert one["dropped"]["map:unpaired_pedestrian_marking"] == 1  # counted once although 2 workers built EP0
    maps = sorted(p.name for p in (tmp_path / "w2" / "maps").glob("*.npz"))
    assert len(maps) == 6  # one map file per location, shared by all its windows
    d1, d2 = DatasetDir(tmp_path / "w1"), DatasetDir(tmp_path / "w2")
    sid = d1.scene_ids("test")[3]
    a, b = d1.load("test", sid), d2.load("test", sid)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.map is not None and len(a.map.lanes) == 48 and a.map is d1.load("test", 0).map  # shared per map
    man = json.loads((tmp_path / "w2" / "manifest.json").read_text())
    assert sorted(man["splits"]["test"]) == sorted(d1.scene_ids("test"))


def test_eth_ucy_and_av2_summaries(tmp_path: Path) -> None:
    eth = preprocess("eth_ucy", shared_data_dir("eth-ucy"), tmp_path / "eth", progress=False, test_scene="univ")
    assert eth["splits"] == {"train": 6, "val": 6, "test": 2} and eth["maps"] == 0
    assert set(eth["agents_by_type"]) == {"pedestrian"}
    av2 = preprocess("av2", shared_data_dir("argoverse2-motion-forecasting"), tmp_path / "av2", progress=False,
                     dt=0.1)
    assert av2["dataset"] == "argoverse2" and av2["scenes"] == 4 and av2["maps"] == 4
    assert av2["agents_by_type"] == {"vehicle": 29 + 59 + 15 + 32, "pedestrian": 5 + 3 + 12, "cyclist": 3}
    assert av2["dropped"]["agent_type:static"] == 17
    ds = DatasetDir(tmp_path / "av2")
    s = ds.load("train", 0)
    assert s.metadata["focal_track_id"] == "89320" and s.map is not None and s.map.map_id.startswith("av2:")


def test_workers_with_runtime_adapter(fake: str, tmp_path: Path) -> None:
    """A worker process sees adapters registered at run time, and a failing scene stops the run by name."""
    s = preprocess(fake, tmp_path, tmp_path / "w", workers=2, progress=False, n=6)
    assert s["scenes"] == 12 and s["dropped"] == {"agent_type:static": 12}
    with pytest.raises(SourceError, match=r"fake scene 'val/002'"):
        preprocess(fake, tmp_path, tmp_path / "w_fail", workers=2, progress=False, fail_on="val/002")
    done = DatasetDir(tmp_path / "w_fail")  # what finished before the failure is kept for the resume
    assert "val-002" not in done.manifest["splits"].get("val", [])


def test_concurrent_runs_into_one_directory_take_turns(fake: str, tmp_path: Path) -> None:
    """Two runs into one dataset directory at once (one process per seed on a fresh cache): the second waits
    for the first's lock on the directory, then finds every scene done, so neither deletes the other's
    in-flight temp files; every scene is written once and none is lost."""
    out = tmp_path / "shared"
    with ThreadPoolExecutor(2) as ex:
        runs = [ex.submit(preprocess, fake, tmp_path, out, progress=False, n=4, delay_s=0.05) for _ in range(2)]
        sums = [r.result() for r in runs]
    assert sorted(s["scenes_new"] for s in sums) == [0, 8]
    assert sorted(s["scenes_skipped"] for s in sums) == [0, 8]
    done = DatasetDir(out)
    assert {sp: len(v) for sp, v in done.manifest["splits"].items()} == {"train": 4, "val": 4}
    assert not list(out.rglob(".*.tmp"))
