"""ETH/UCY adapter on the real files in shared/data/eth-ucy: splits, window counts, causal velocities."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_data_dir
from simmf.scene import AgentType, Scene
from simmf.sources.base import SourceError, backward_velocity
from simmf.sources.eth_ucy import LEAVE_ONE_OUT, EthUcySource, count_windows, evaluation_windows, read_tracks

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def root() -> Path:
    return shared_data_dir("eth-ucy")


@pytest.fixture(scope="module")
def zara1(root: Path) -> Scene:
    return EthUcySource(root, "zara1").load_scene("test/crowds_zara01")


def test_leave_one_out_splits(root: Path) -> None:
    for name, held in LEAVE_ONE_OUT.items():
        src = EthUcySource(root, name)
        assert src.splits() == ["train", "val", "test"]
        assert src.scene_keys("test") == sorted(f"test/{h}" for h in held)
        train = [k.split("/")[1] for k in src.scene_keys("train")]
        assert len(train) == 8 - len(held)
        assert not any(t.startswith(h) for t in train for h in held)  # the test location is unseen
    with pytest.raises(SourceError, match="option 'test_scene'"):
        EthUcySource(root, "zara3")


def test_standard_window_counts(root: Path, zara1: Scene) -> None:
    """Every pedestrian window with 8 observed + 12 future frames: the Social-GAN / Trajectron++ counts."""
    assert len(evaluation_windows(zara1)) == 2356
    expected = {"eth": 364, "hotel": 1197, "univ": 24334, "zara2": 5910}
    for name, n in expected.items():
        assert count_windows(EthUcySource(root, name), "test") == n, name


def test_scene_contents(root: Path, zara1: Scene) -> None:
    assert zara1.map is None and zara1.map_id is None and zara1.dt == 0.4
    np.testing.assert_allclose(np.diff(zara1.timestamps), 0.4)
    assert (zara1.types == AgentType.PEDESTRIAN).all()
    raw = np.loadtxt(root / "all_data" / "crowds_zara01.txt", delimiter="\t")
    peds, counts = np.unique(raw[:, 1], return_counts=True)
    assert zara1.num_agents == int((counts > 1).sum()) and len(peds) == 148  # SOURCE.md: 148 pedestrians
    assert zara1.valid.sum() == int(counts[counts > 1].sum())
    # every row is at its place (frame / 10 steps from the first frame)
    f0 = raw[:, 0].min()
    for fr, pid, x, y in raw[::97]:
        if counts[peds == pid][0] < 2:
            continue
        i, t = zara1.index_of(str(int(pid))), int((fr - f0) // 10)
        assert zara1.valid[i, t]
        np.testing.assert_allclose(zara1.positions[i, t], [x, y], rtol=1e-6)


def test_velocity_is_backward_difference(zara1: Scene) -> None:
    """v[t] = (p[t] - p[t-1]) / dt wherever both are observed; no central difference."""
    p, v, ok = zara1.positions.astype(np.float64), zara1.velocities.astype(np.float64), zara1.valid
    both = ok[:, 1:] & ok[:, :-1]
    ref = (p[:, 1:] - p[:, :-1]) / 0.4
    np.testing.assert_allclose(v[:, 1:][both], ref[both], rtol=1e-4, atol=1e-4)
    central = np.gradient(np.where(ok[..., None], p, np.nan), 0.4, axis=1)
    inner = both[:, :-1] & ok[:, 2:]  # observed at t-1, t and t+1
    assert np.abs(central[:, 1:-1][inner] - v[:, 1:-1][inner]).max() > 0.05  # they do differ on real data
    first = ok & ~np.concatenate([np.zeros((ok.shape[0], 1), bool), ok[:, :-1]], axis=1)
    assert (v[first] == 0).all()  # the first observation has no past


def test_no_future_leak(root: Path, tmp_path: Path) -> None:
    """Changing positions after frame F leaves every state up to F unchanged."""
    src_file = root / "all_data" / "crowds_zara01.txt"
    raw = np.loadtxt(src_file, delimiter="\t")
    cut = np.median(raw[:, 0])
    moved = raw.copy()
    later = moved[:, 0] > cut
    moved[later, 2:4] += np.random.default_rng(0).normal(scale=2.0, size=(int(later.sum()), 2))
    f = tmp_path / "crowds_zara01.txt"
    np.savetxt(f, moved, delimiter="\t", fmt="%.6f")
    a, b = read_tracks(src_file), read_tracks(f)
    upto = a.timestamps <= cut / 25 + 1e-9
    assert upto.any() and (~upto).any()
    np.testing.assert_array_equal(a.agent_ids, b.agent_ids)
    sa, sb = a.states[:, upto], b.states[:, upto]
    va = a.valid[:, upto]
    np.testing.assert_allclose(sa[va], sb[va], atol=1e-4)
    assert not np.allclose(a.states[:, ~upto][a.valid[:, ~upto]], b.states[:, ~upto][b.valid[:, ~upto]])


def test_backward_velocity_reference() -> None:
    """The vectorised kernel against a per-agent loop, with gaps in the tracks."""
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(6, 30, 2))
    valid = rng.random((6, 30)) > 0.3
    ts = np.cumsum(rng.uniform(0.3, 0.5, size=30))
    fast = backward_velocity(pos, valid, ts)
    ref = np.zeros_like(fast)
    for i in range(6):
        prev = None
        for t in range(30):
            if valid[i, t]:
                if prev is not None:
                    ref[i, t] = (pos[i, t] - pos[i, prev]) / (ts[t] - ts[prev])
                prev = t
    np.testing.assert_allclose(fast, ref)


def test_evaluation_windows_brute_force() -> None:
    rng = np.random.default_rng(5)
    valid = rng.random((7, 60)) > 0.1
    valid[2] = True
    st = np.where(valid[..., None], 0.0, np.nan) * np.ones((7, 60, 5))
    s = Scene.from_tracks("w", "t", 0.4, [str(i) for i in range(7)], [1] * 7, st, valid=valid)
    got = evaluation_windows(s, 8, 12)
    ref = [(a, t0) for t0 in range(60 - 19) for a in range(7) if valid[a, t0:t0 + 20].all()]
    assert [tuple(r) for r in got.tolist()] == ref
    assert len(evaluation_windows(s, 50, 20)) == 0


def test_bad_input(root: Path, tmp_path: Path) -> None:
    good = root / "all_data" / "biwi_eth.txt"
    rows = good.read_text().splitlines()
    f = tmp_path / "x.txt"
    f.write_text("\n".join([*rows[:5], rows[3]]) + "\n")
    with pytest.raises(SourceError, match="duplicated"):
        read_tracks(f)
    f.write_text("\n".join([*rows[:5], "790\t1.0\tnan\t3.0"]) + "\n")
    with pytest.raises(SourceError, match="field 'x' is NaN"):
        read_tracks(f)
    f.write_text("\n".join([*rows[:5], "795\t1.0\t2.0\t3.0"]) + "\n")
    with pytest.raises(SourceError, match="multiple of 10"):
        read_tracks(f)
    f.write_text("")
    with pytest.raises(SourceError, match="no rows"):
        read_tracks(f)
    f.write_text("780\t1.0\t8.46\n")
    with pytest.raises(SourceError, match="4 columns"):
        read_tracks(f)
    with pytest.raises(SourceError, match="not found"):
        read_tracks(tmp_path / "absent.txt")
    shutil.copytree(root / "all_data", tmp_path / "r" / "all_data")
    (tmp_path / "r" / "all_data" / "crowds_zara01.txt").unlink()
    with pytest.raises(SourceError, match=r"crowds_zara01\.txt: ETH/UCY file not found"):
        EthUcySource(tmp_path / "r", "zara1").load_scene("test/crowds_zara01")
    with pytest.raises(KeyError, match="scene key"):
        EthUcySource(root, "zara1").load_scene("test/biwi_eth")


def test_social_gan_layout(root: Path, tmp_path: Path) -> None:
    """The per-split folders of Social-GAN (copies of the same files) give the same keys and windows."""
    ref = EthUcySource(root, "zara1")
    for sp in ref.splits():
        (tmp_path / "zara1" / sp).mkdir(parents=True)
        for rel in ref.files[sp]:
            shutil.copy(root / rel, tmp_path / "zara1" / sp / Path(rel).name)
    sg = EthUcySource(tmp_path, "zara1")
    for sp in ref.splits():
        assert sg.scene_keys(sp) == ref.scene_keys(sp)
    assert count_windows(sg, "test") == 2356
    with pytest.raises(SourceError, match="not found"):
        EthUcySource(tmp_path, "eth").load_scene("test/biwi_eth")


def test_bundled_eth_ucy_model_beats_constant_velocity_on_the_held_out_scene(zara1: Scene) -> None:
    """``Predictor.pretrained("eth_ucy")`` (the scept preset trained without crowds_zara01) on zara01, every
    10th timestep: its best of 6 joint modes ends closer to the truth than constant velocity, on average."""
    from simmf import Predictor

    p = Predictor.pretrained("eth_ucy", num_modes=6)
    assert p.model.config.time.dt == pytest.approx(zara1.dt) and p.horizon_steps == 12
    h = p.horizon_steps
    ours, cv = [], []
    for t in range(8, zara1.num_timesteps - h, 10):
        out = p.predict(zara1, t)
        np.testing.assert_allclose(out.probabilities.sum(1), 1.0, atol=1e-5)
        idx = out.agent_index
        ok = zara1.valid[idx, t + 1:t + 1 + h].all(1) & zara1.valid[idx, t - 1]
        if not ok.any():
            continue
        end = zara1.positions[idx[ok], t + h]
        best = np.linalg.norm(out.trajectories[ok][:, :, -1] - end[:, None], axis=-1).min(1)
        vel = (zara1.positions[idx[ok], t] - zara1.positions[idx[ok], t - 1]) / zara1.dt
        ours.extend(best)
        cv.extend(np.linalg.norm(zara1.positions[idx[ok], t] + vel * h * zara1.dt - end, axis=-1))
    assert len(ours) > 100
    assert np.mean(ours) < 0.85 * np.mean(cv), (np.mean(ours), np.mean(cv))  # 0.74 vs 0.97 m when shipped
    with pytest.raises(ValueError, match="unknown pretrained model"):
        Predictor.pretrained("nowhere")


def test_eth_ucy_preset_forms_scept_sized_cliques_on_crowded_real_frames(root: Path) -> None:
    """The eth_ucy train preset's cliques (ScePT's split) on the crowded students003 training file: the
    original ScePT's training set is mostly single agents (46,503 cliques of mean size 1.13 on zara1's seven
    training files), and so is ours, where the agglomeration groups the same frames into cliques of 3-4."""
    from simmf.cliques import CliqueConfig, CliqueFormer
    from simmf.training.config import load_train_config

    sc = EthUcySource(root, "zara1").load_scene("train/students003_train")
    over = load_train_config("eth_ucy").clique_overrides
    sizes = {}
    for method, extra in (("scept", {}), ("agglomerate", {"split_method": "agglomerate"})):
        former = CliqueFormer(CliqueConfig.preset("scept", **(over | extra)))
        per = []
        for t in range(7, sc.num_timesteps - 12, 10):
            lab = former.form(sc, t).clique_ids
            lab = lab[lab >= 0]
            per.append(np.bincount(lab))
        allsz = np.concatenate(per)
        assert allsz.max() <= over["max_clique_size"]
        sizes[method] = float(allsz.mean())
    assert sizes["scept"] < 1.5 < 2.5 < sizes["agglomerate"]
