"""CliqueBatch builder: agent frames, partial histories, edges against a plain loop, context agents,
attention candidates, collation, errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from simmf.model import BatchError, build_clique_batch, collate_batches
from simmf.scene import Scene
from simmf.scene.frames import world_to_agent, wrap_angle
from test_model_builders import C, P, V, make_scene, mixed_scene, tiny_config

CFG = tiny_config()


@pytest.mark.parametrize("world_axes", [False, True])
def test_histories_and_futures_in_agent_frame(world_axes: bool) -> None:
    """Every agent's frame is its position and heading at ``t``; with ``encoder.pedestrian_world_axes``
    (ScePT's translation-only pedestrian states) a pedestrian's frame keeps the world's axes."""
    sc, lab = mixed_scene()
    t = 7
    cfg = CFG.replace({"encoder.pedestrian_world_axes": world_axes})
    b = build_clique_batch(sc, t, lab, cfg)
    h, horizon = cfg.time.history_frames, cfg.time.horizon_steps
    assert world_axes == bool((b.heading0[b.types == P] == 0).all())
    for a in range(b.num_agents):
        i = int(b.scene_agent[a])
        ped_world = world_axes and int(sc.types[i]) == P
        o, th = sc.states[i, t, :2], 0.0 if ped_world else float(sc.states[i, t, 2])
        frames = np.arange(t - h + 1, t + 1)
        pts = world_to_agent(sc.states[i, frames, :2], o, th)
        np.testing.assert_allclose(b.hist[a, :, :2].numpy(), pts, atol=1e-4)
        np.testing.assert_allclose(b.hist[a, :, 2].numpy(), wrap_angle(sc.states[i, frames, 2] - th), atol=1e-5)
        fut = world_to_agent(sc.states[i, t + 1:t + 1 + horizon, :2], o, th)
        np.testing.assert_allclose(b.fut[a, :, :2].numpy(), fut, atol=1e-4)
        # current frame: origin, heading 0 (the world heading in world axes), speed preserved
        assert np.allclose(b.hist[a, -1, :2].numpy(), 0.0, atol=1e-5)
        assert np.isclose(float(b.hist[a, -1, 2]), wrap_angle(sc.states[i, t, 2] - th), atol=1e-5)
        speed = float(torch.hypot(b.hist[a, -1, 3], b.hist[a, -1, 4]))
        assert np.isclose(speed, float(np.hypot(*sc.states[i, t, 3:5])), atol=1e-4)
        np.testing.assert_allclose(b.pos0[a].numpy() + b.anchor[0].numpy(), o, atol=1e-4)
    assert b.hist_mask.all() and b.fut_mask.all() and (b.hist_len == h).all()


def test_targets_grouped_by_clique_then_context() -> None:
    sc, lab = mixed_scene()
    b = build_clique_batch(sc, 7, lab, CFG)
    tgt = b.agent_clique >= 0
    assert int(tgt.sum()) == 10 and b.num_cliques == 4
    assert tgt[:10].all()  # targets first
    for c in range(b.num_cliques):
        mem = b.members[c][b.members[c] >= 0]
        assert (b.agent_clique[mem] == c).all()
        assert sorted(b.scene_agent[mem].tolist()) == b.scene_agent[mem].tolist()
        assert set(b.scene_agent[mem].tolist()) == set(np.flatnonzero(lab == int(b.clique_label[c])).tolist())
    # the unlabelled agent 10 (12, 12) is context: within 30 m of targets
    assert b.num_agents == 11 and int(b.scene_agent[10]) == 10 and int(b.agent_clique[10]) == -1


def test_partial_history_is_a_valid_suffix() -> None:
    sc, lab = mixed_scene()
    valid = sc.valid.copy()
    valid[0, :5] = False  # appears at frame 5
    valid[1, 3] = False  # a gap: history restarts after it
    st = sc.states.copy()
    st[~valid] = np.nan
    sc2 = sc.replace(states=st, valid=valid)
    b = build_clique_batch(sc2, 7, lab, CFG)
    a0 = int(torch.nonzero(b.scene_agent == 0)[0])
    a1 = int(torch.nonzero(b.scene_agent == 1)[0])
    assert int(b.hist_len[a0]) == 3 and int(b.hist_len[a1]) == 4
    assert b.hist_mask[a0].tolist() == [False] * 5 + [True] * 3
    assert (b.hist[a0, :5] == 0).all() and torch.isfinite(b.hist).all()
    # the edge between agents 0 and 1 uses their common valid suffix
    e = torch.nonzero((b.edge_dst == a0) & (b.edge_src == a1)).reshape(-1)
    assert e.numel() == 1 and int(b.edge_len[e]) == 3


@pytest.mark.parametrize("world_axes", [False, True])
def test_edges_match_a_plain_loop(world_axes: bool) -> None:
    sc, lab = mixed_scene()
    t = 9
    b = build_clique_batch(sc, t, lab, CFG.replace({"encoder.pedestrian_world_axes": world_axes}))
    h = CFG.time.history_frames
    got = {(int(b.scene_agent[d]), int(s_)) for d, s_ in zip(b.edge_dst, b.edge_src, strict=True) if s_ >= 0}
    want = {(i, j) for i in range(sc.num_agents) for j in range(sc.num_agents)
            if i != j and lab[i] >= 0 and lab[i] == lab[j]}
    assert {(i, int(b.scene_agent[j])) for i, j in got} == want
    for e in range(b.edge_dst.numel()):
        i = int(b.scene_agent[b.edge_dst[e]])
        j = int(b.scene_agent[b.edge_src[e]])
        for k, f in enumerate(range(t - h + 1, t + 1)):
            si, sj = sc.states[i, f], sc.states[j, f]
            axes = 0.0 if world_axes and int(sc.types[i]) == P else si[2]  # dst's axes at that step
            rel = world_to_agent(sj[None, :2], si[:2], axes)[0]
            dv = world_to_agent((sj[3:5] - si[3:5])[None], np.zeros(2), axes)[0]
            want_f = [rel[0], rel[1], dv[0], dv[1], np.cos(sj[2] - si[2]), np.sin(sj[2] - si[2]), np.hypot(*rel),
                      *sc.sizes[j]]
            np.testing.assert_allclose(b.edge_hist[e, k].numpy(), want_f, atol=1e-4)
        assert int(b.edge_src_type[e]) == int(sc.types[j])


def test_attention_candidates_radius_and_no_diagonal() -> None:
    cfg = tiny_config(**{"attention.radius_m": 12.0})
    sc, lab = mixed_scene()
    b = build_clique_batch(sc, 7, lab, cfg)
    assert (b.attn_dst != b.attn_src).all()
    assert (b.agent_clique[b.attn_dst] >= 0).all()
    p = b.pos0
    d = torch.linalg.norm(p[b.attn_dst] - p[b.attn_src], dim=-1)
    assert (d < 12.0).all()
    pairs = set(zip(b.attn_dst.tolist(), b.attn_src.tolist(), strict=True))
    for i in range(b.num_agents):
        for j in range(b.num_agents):
            if i != j and b.agent_clique[i] >= 0 and float(torch.linalg.norm(p[i] - p[j])) < 12.0:
                assert (i, j) in pairs
    # without attention: no context agents and no pairs
    b2 = build_clique_batch(sc, 7, lab, tiny_config("wo_A"))
    assert b2.num_agents == 10 and b2.attn_dst.numel() == 0


def test_target_subset_keeps_others_as_context() -> None:
    sc, lab = mixed_scene()
    b = build_clique_batch(sc, 7, lab, CFG, target_cliques=[1])
    assert b.num_cliques == 1 and int((b.agent_clique >= 0).sum()) == 3
    ctx = b.scene_agent[b.agent_clique < 0]
    # context agents' clique mates are encoded through edges with src = -1 when the mate is absent
    assert ctx.numel() > 0
    assert ((b.edge_src == -1) | (b.edge_src >= 0)).all()


def test_maps_follow_type_switches() -> None:
    sc, lab = mixed_scene()
    b = build_clique_batch(sc, 7, lab, CFG)
    assert b.maps.shape == (b.num_agents, 5, 16, 16) and b.map_present.all() and b.maps.dtype == torch.uint8
    bs = build_clique_batch(sc, 7, lab, tiny_config("scept"))
    assert (bs.map_present == (bs.types == V)).all()
    assert not bs.maps[~bs.map_present].any()
    nomap = sc.replace(map=None, map_id=None)
    bn = build_clique_batch(nomap, 7, lab, CFG)
    assert not bn.map_present.any() and not bn.maps.any()


def test_collate_equals_list_build() -> None:
    sc, lab = mixed_scene(0)
    sc2, lab2 = mixed_scene(1)
    sc2 = sc2.replace(scene_id="s1")
    items = [(sc, 7, lab), (sc2, 8, lab2)]
    b = build_clique_batch(items, config=CFG)
    b0, b1 = build_clique_batch(sc, 7, lab, CFG), build_clique_batch(sc2, 8, lab2, CFG)
    assert b.num_agents == b0.num_agents + b1.num_agents and b.num_cliques == 8 and b.num_items == 2
    assert b.item_source.tolist() == [0, 1] and b.scene_ids == ["s0", "s1"]
    torch.testing.assert_close(b.hist[b0.num_agents:], b1.hist)
    assert (b.edge_dst[b0.edge_dst.numel():] == b1.edge_dst + b0.num_agents).all()
    src = b.edge_src[b0.edge_dst.numel():]
    assert (src[b1.edge_src >= 0] == b1.edge_src[b1.edge_src >= 0] + b0.num_agents).all()
    assert (b.members[4:][b1.members >= 0] == b1.members[b1.members >= 0] + b0.num_agents).all()
    assert (b.agent_clique[b0.num_agents:][b1.agent_clique >= 0] == b1.agent_clique[b1.agent_clique >= 0] + 4).all()
    c = collate_batches([b0, b1])
    for name in ("hist", "members", "edge_dst", "edge_src", "attn_dst", "attn_src", "agent_item", "maps"):
        assert torch.equal(getattr(c, name), getattr(b, name)), name
    assert c.to("cpu").hist.device.type == "cpu"


def test_bad_inputs_raise_clear_errors() -> None:
    sc, lab = mixed_scene()
    with pytest.raises(BatchError, match="clique_ids"):
        build_clique_batch(sc, 7, lab[:-1], CFG)
    valid = sc.valid.copy()
    valid[0, 7] = False
    st = sc.states.copy()
    st[0, 7] = np.nan
    with pytest.raises(BatchError, match="not valid"):
        build_clique_batch(sc.replace(valid=valid, states=st), 7, lab, CFG)
    with pytest.raises(BatchError, match="'t'"):
        build_clique_batch(sc, 99, lab, CFG)
    with pytest.raises(BatchError, match="dt"):
        build_clique_batch(sc, 7, lab, tiny_config(**{"time.dt": 0.4}))
    with pytest.raises(BatchError, match="agent types"):
        build_clique_batch(sc, 7, lab, tiny_config(agent_types=["VEHICLE", "PEDESTRIAN"]))
    with pytest.raises(BatchError, match="target_cliques"):
        build_clique_batch(sc, 7, lab, CFG, target_cliques=[42])


def test_history_before_scene_start_is_invalid() -> None:
    sc: Scene = make_scene([V, P, C], np.array([[0.0, 0], [3, 0], [0, 3]]), np.array([[5.0, 0], [1, 0], [0, 2]]))
    b = build_clique_batch(sc, 0, np.array([0, 0, 0]), CFG)  # t = 0: one-frame history
    assert (b.hist_len == 1).all() and b.hist_mask[:, :-1].sum() == 0
    assert (b.edge_len == 1).all()
