"""Cache files: round trips, atomic writes, version and corruption errors."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from simmf.maps import Divider, Lane, PolygonElement, VectorMap
from simmf.maps.cache import load_map, save_map
from simmf.scene import Scene
from simmf.scene.cache import CacheError, load_scene, save_scene
from simmf.sources.dataset_dir import DatasetDir, DatasetWriter


def small_map() -> VectorMap:
    return VectorMap(
        "m1",
        lanes=(
            Lane("a", np.array([[0, 0], [10, 0.0]]), np.array([[0, 1.75], [10, 1.75]]),
                 np.array([[0, -1.75], [10, -1.75]]), successors=("b",), left_neighbors=("c",), speed_limit=13.9),
            Lane("b", np.array([[10, 0], [20, 0.0]]), predecessors=("a",), is_intersection=True),
            Lane("c", np.array([[0, 3.5], [10, 3.5]]), right_neighbors=("a",)),
        ),
        dividers=(Divider("d", "ROAD_DIVIDER", np.array([[0, 6], [20, 6.0]])),
                  Divider("e", "DASHED", np.array([[0, 1.75], [10, 1.75]]))),
        crosswalks=(PolygonElement("x", np.array([[12, -3], [14, -3], [14, 3], [12, 3.0]])),),
        walkways=(PolygonElement("w", np.array([[0, 7], [20, 7], [20, 9], [0, 9.0]])),),
        drivable_areas=(PolygonElement("da", np.array([[0, -3], [20, -3], [20, 6], [0, 6.0]])),),
    )


def small_scene(vmap: VectorMap | None = None) -> Scene:
    rng = np.random.default_rng(1)
    st = rng.normal(size=(3, 5, 5))
    st[1, 0] = np.nan
    return Scene.from_tracks("sc", "test", 0.5, ["x", "y", "z"], [0, 1, 2], st, ego_id="x", map=vmap)


def test_scene_round_trip(tmp_path: Path) -> None:
    vm = small_map()
    s = small_scene(vm)
    s.metadata["note"] = "hello"
    save_scene(s, tmp_path / "s.npz")
    r = load_scene(tmp_path / "s.npz", vm)
    for f in ("agent_ids", "types", "states", "valid", "sizes", "is_ego", "timestamps"):
        np.testing.assert_array_equal(getattr(r, f), getattr(s, f))
    assert (r.scene_id, r.source, r.dt, r.map_id, r.metadata) == ("sc", "test", 0.5, "m1", {"note": "hello"})
    assert r.map is vm
    with pytest.raises(CacheError, match="map"):
        load_scene(tmp_path / "s.npz", VectorMap("other"))


def test_map_round_trip(tmp_path: Path) -> None:
    vm = small_map()
    save_map(vm, tmp_path / "m.npz")
    r = load_map(tmp_path / "m.npz")
    assert r.map_id == "m1" and len(r.lanes) == 3
    for a, b in zip(vm.lanes, r.lanes, strict=True):
        assert (a.lane_id, a.successors, a.predecessors, a.left_neighbors, a.right_neighbors, a.is_intersection,
                a.speed_limit) == (b.lane_id, b.successors, b.predecessors, b.left_neighbors, b.right_neighbors,
                                   b.is_intersection, b.speed_limit)
        np.testing.assert_array_equal(a.centerline, b.centerline)
        assert (a.left_boundary is None) == (b.left_boundary is None)
    assert [d.kind for d in r.dividers] == [d.kind for d in vm.dividers]
    np.testing.assert_array_equal(r.crosswalks[0].polygon, vm.crosswalks[0].polygon)
    assert r.walkways[0].element_id == "w" and r.drivable_areas[0].element_id == "da"


def test_truncated_and_garbage_files_give_clear_errors(tmp_path: Path) -> None:
    p = tmp_path / "s.npz"
    save_scene(small_scene(), p)
    data = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(CacheError, match=r"trunc\.npz.*(unreadable|truncated)"):
        load_scene(tmp_path / "trunc.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all")
    with pytest.raises(CacheError, match=r"junk\.npz"):
        load_scene(tmp_path / "junk.npz")
    with pytest.raises(CacheError, match="not found"):
        load_scene(tmp_path / "missing.npz")
    save_map(small_map(), tmp_path / "m.npz")
    with pytest.raises(CacheError, match="simmf-scene"):
        load_scene(tmp_path / "m.npz")


def test_version_mismatch(tmp_path: Path) -> None:
    p = tmp_path / "s.npz"
    save_scene(small_scene(), p)
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["format_version"] = 999
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(p, **arrays)
    with pytest.raises(CacheError, match="version 999"):
        load_scene(p)


def test_atomic_write_leaves_old_file_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "s.npz"
    save_scene(small_scene(), p)
    before = p.read_bytes()

    def boom(*a: object, **k: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(RuntimeError):
        save_scene(small_scene(), p)
    assert p.read_bytes() == before
    assert [x.name for x in tmp_path.iterdir()] == ["s.npz"]  # no temp file left behind
    assert zipfile.is_zipfile(p)


def test_dataset_dir_round_trip_and_resume(tmp_path: Path) -> None:
    vm = small_map()
    w = DatasetWriter(tmp_path / "ds", "test")
    s1 = small_scene(vm)
    s2 = s1.replace(scene_id="sc/2")
    w.add(s1, "train")
    assert w.has("sc", "train") and not w.has("sc/2", "train")
    w2 = DatasetWriter(tmp_path / "ds", "test")  # resume
    assert w2.has("sc", "train")
    w2.add(s2, "val")
    ds = DatasetDir(tmp_path / "ds")
    assert ds.splits == ["train", "val"] and ds.scene_ids("val") == ["sc/2"]
    a, b = ds.load("train", 0), ds.load("val", "sc/2")
    assert a.map is b.map and a.map is not None and len(a.map.lanes) == 3
    with pytest.raises(KeyError, match="test"):
        ds.scene_ids("test")
    with pytest.raises(CacheError, match="source"):
        DatasetWriter(tmp_path / "ds", "other")
    with pytest.raises(CacheError, match="manifest"):
        DatasetDir(tmp_path / "nothing")
