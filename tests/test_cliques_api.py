"""Public API of :mod:`simmf.cliques`: scenes and snapshots, presets, explanations, degenerate inputs,
clear errors, symmetry, determinism, and the clique picture."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from simmf.cliques import (
    PRESETS,
    CliqueConfig,
    CliqueFormer,
    CliqueResult,
    form_cliques,
    form_cliques_from_states,
    form_cliques_over_time,
    reason_names,
)
from simmf.maps import VectorMap
from test_cliques_builders import (
    C,
    P,
    V,
    agents,
    divided_road,
    merge_map,
    random_map,
    random_snapshot,
    to_scene,
)


def check_cover(r: CliqueResult, max_size: int = 4) -> None:
    """Every valid agent in exactly one clique of at most max_size; invalid agents -1."""
    assert r.clique_ids.shape == (r.num_agents,)
    assert (r.clique_ids[~r.valid] == -1).all()
    assert (r.clique_ids[r.valid] >= 0).all()
    members = np.concatenate(r.cliques()) if r.num_cliques else np.zeros(0, np.int64)
    assert sorted(members.tolist()) == np.flatnonzero(r.valid).tolist()
    if r.num_cliques:
        assert r.clique_sizes().max() <= max_size
        assert r.clique_sizes().sum() == int(r.valid.sum())


# ---------------------------------------------------------------------------------------- presets / config
def test_presets_switch_the_criteria() -> None:
    assert PRESETS == ("simmf", "scept", "wo_B", "wo_O", "wo_D")
    on = {n: (c.direction_on, c.barrier_on, c.lanes_on) for n in PRESETS for c in [CliqueConfig.preset(n)]}
    assert on == {"simmf": (True, True, True), "scept": (False, False, False), "wo_B": (True, False, True),
                  "wo_O": (True, True, False), "wo_D": (False, True, True)}
    assert [CliqueConfig.preset(n).name for n in PRESETS] == list(PRESETS)
    assert CliqueConfig.preset("scept", max_clique_size=5).max_clique_size == 5
    with pytest.raises(ValueError, match="unknown clique preset 'wo_X'"):
        CliqueConfig.preset("wo_X")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon_steps": 0}, "horizon_steps"),
        ({"max_clique_size": 0}, "max_clique_size"),
        ({"alpha_cap": 0.0}, "alpha_cap"),
        ({"edge_threshold": -1.0}, "edge_threshold"),
        ({"direction_horizon_s": -2.0}, "direction_horizon_s"),
        ({"distance_radius": {"VV": 20.0, "VP": 5.0, "VC": 10.0, "PP": 3.0, "PC": 4.0}}, "missing type pair 'CC'"),
        ({"distance_radius": {"VV": 20.0, "VX": 5.0}}, "unknown type-pair code 'VX'"),
        ({"direction_radius": {"VV": -1.0}}, r"direction_radius\['VV'\]"),
        ({"lane_radius": {"VV": 1.0, "VP": 1.0, "PV": 2.0}}, "given twice"),
        ({"split_method": "spectral"}, "split_method"),
        ({"barrier_kinds": frozenset({"moat"})}, "unknown divider kind"),
        ({"louvain_max_level": 0}, "louvain_max_level"),
        ({"max_neighbours": 0}, "max_neighbours"),
        ({"max_neighbours": 2.5}, "max_neighbours"),
        ({"max_neighbours": True}, "max_neighbours"),
    ],
)
def test_config_validation_names_the_field(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CliqueConfig(**kwargs)  # type: ignore[arg-type]


def test_config_round_trip_and_hash() -> None:
    cfg = CliqueConfig(max_clique_size=5, distance_radius={"VV": 25.0, "PV": 6.0, "VC": 10.0, "PP": 3.0,
                                                           "CP": 4.0, "CC": 5.0})
    assert cfg.distance_radius["VP"] == cfg.distance_radius["PV"] == 6.0
    d = cfg.to_dict()
    assert d["distance_radius"]["VP"] == 6.0 and d["barrier_kinds"] == sorted(d["barrier_kinds"])
    assert CliqueConfig.from_dict(d) == cfg
    assert hash(CliqueConfig.from_dict(d)) == hash(cfg)
    partial = CliqueConfig.from_dict({"preset": "wo_D", "lane_radius": {"VV": 50.0}})
    assert partial.name == "wo_D" and partial.lane_c[V, V] == 50.0 and partial.lane_c[V, P] == 15.0
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['max_size'\]"):
        CliqueConfig.from_dict({"max_size": 3})
    for m in (None, 3):
        assert CliqueConfig.from_dict(CliqueConfig(max_neighbours=m).to_dict()).max_neighbours == m


def test_pair_tables_are_symmetric_matrices() -> None:
    cfg = CliqueConfig()
    for m in (cfg.d0, cfg.direction_d, cfg.lane_c):
        np.testing.assert_array_equal(m, m.T)
        assert not m.flags.writeable  # computed once per config, shared by every call
    assert cfg.replace(distance_radius={**cfg.distance_radius, "VV": 30.0}).d0[V, V] == 30 and cfg.d0[V, V] == 20
    assert cfg.d0[V, V] == 20 and cfg.d0[V, P] == 5 and cfg.d0[P, P] == 3 and cfg.d0[V, C] == 10
    assert (cfg.direction_d < cfg.d0).all()


# ---------------------------------------------------------------------------------------- scenes
def test_form_cliques_on_scene_and_over_time() -> None:
    s = agents([(V, -35.0, 0.0, 0.0, 10.0), (V, -3.5, -3.5, math.pi / 4, 10.0), (P, 60.0, 40.0, 0.0, 1.0)],
               merge_map())
    s.valid = np.array([True, True, False])
    scene = to_scene(s, steps=4)
    r = form_cliques(scene, 2)
    assert r.t == 2 and r.skipped == ()
    assert r.clique_ids.tolist() == [0, 0, -1]
    check_cover(r)
    rs = form_cliques_over_time(scene, [0, 3], CliqueConfig.preset("wo_O"))
    assert [x.t for x in rs] == [0, 3]
    assert all(x.edges.shape[0] == 0 for x in rs)
    assert len(form_cliques_over_time(scene)) == 4
    assert CliqueFormer()(scene, 1).edges.tolist() == r.edges.tolist()
    with pytest.raises(IndexError, match="timestep 4 outside"):
        form_cliques(scene, 4)
    with pytest.raises(TypeError, match="integer"):
        form_cliques(scene, 1.5)  # type: ignore[arg-type]


def test_explanations() -> None:
    rows = [(V, 0.0, -2.0, 0.0, 10.0), (V, 30.0, 2.0, math.pi, 10.0), (V, -15.0, -2.0, 0.0, 10.0),
            (V, 300.0, 0.0, 0.0, 0.0)]
    s = agents(rows, divided_road())
    s.valid = np.array([True, True, True, False])
    r = form_cliques_from_states(*s.args(), valid=s.valid)
    assert r.pair_status(0, 2)[0] == "edge" and r.pair_status(2, 0)[0] == "edge"
    assert "edge alpha=" in r.explain(0, 2) and "same clique" in r.explain(0, 2)
    assert "pruned by barrier" in r.explain(1, 0)
    assert "not valid" in r.explain(0, 3)
    assert reason_names(1 | 4) == ("direction", "no_lane_overlap")
    with pytest.raises(ValueError, match="two different agents"):
        r.pair_status(1, 1)
    with pytest.raises(IndexError):
        r.explain(0, 9)
    adj = r.adjacency()
    assert adj.shape == (4, 4) and (adj != adj.T).nnz == 0


# ---------------------------------------------------------------------------------------- degenerate input
def test_zero_and_one_agent() -> None:
    empty = form_cliques_from_states(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0, np.int64),
                                     merge_map(), 0.5)
    assert empty.num_agents == 0 and empty.num_cliques == 0 and empty.cliques() == []
    assert empty.edges.shape == (0, 2) and empty.pruned_pairs.shape == (0, 2)
    one = form_cliques_from_states(np.zeros((1, 2)), np.zeros(1), np.zeros((1, 2)), np.array([V]), merge_map(), 0.5)
    assert one.clique_ids.tolist() == [0]
    none_valid = form_cliques_from_states(np.full((3, 2), np.nan), np.zeros(3), np.zeros((3, 2)),
                                          np.array([V, P, C]), None, 0.5, valid=np.zeros(3, bool))
    assert none_valid.clique_ids.tolist() == [-1, -1, -1]


def test_coincident_and_stopped_agents() -> None:
    r = form_cliques_from_states(np.zeros((3, 2)), np.zeros(3), np.zeros((3, 2)), np.array([V, V, P]), None, 0.5,
                                 config=CliqueConfig.preset("scept"))
    assert r.edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    np.testing.assert_allclose(r.weights, [10.0, 10.0, 10.0])  # alpha_cap guards d = 0
    assert len(set(r.clique_ids.tolist())) == 1
    # on a median line: coincident agents are never separated by it
    full = form_cliques_from_states(np.zeros((3, 2)), np.zeros(3), np.zeros((3, 2)), np.array([V, V, P]),
                                    divided_road(), 0.5)
    assert full.edges.shape[0] == 3 and np.isfinite(full.weights).all()
    assert len(set(full.clique_ids.tolist())) == 1


def test_no_map_and_empty_map() -> None:
    rng = np.random.default_rng(3)
    snap = random_snapshot(rng, None, n=30)
    no_map = form_cliques_from_states(*snap.args(), valid=snap.valid)
    assert no_map.skipped == ("barrier", "lanes")
    assert (no_map.agent_lane == -1).all()
    wo = form_cliques_from_states(*snap.args(), config=CliqueConfig(use_barrier=False, use_lanes=False),
                                  valid=snap.valid)
    assert no_map.edges.tolist() == wo.edges.tolist()  # no map = the map criteria switched off
    empty = form_cliques_from_states(snap.xy, snap.heading, snap.vel, snap.types, VectorMap("empty"), snap.dt,
                                     valid=snap.valid)
    assert empty.skipped == ()
    assert empty.edges.tolist() == no_map.edges.tolist()
    assert form_cliques_from_states(*snap.args(), config=CliqueConfig.preset("scept"), valid=snap.valid).skipped == ()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"xy": np.zeros((3, 3))}, r"'xy' must have shape \[N, 2\]"),
        ({"heading": np.zeros(2)}, r"'heading' must have shape \[3\]"),
        ({"vel": np.zeros((3,))}, r"'vel' must have shape \[3, 2\]"),
        ({"types": np.array([0, 1, 7])}, r"unknown AgentType codes \[7\]"),
        ({"types": np.array([0.0, 1.0, 1.0])}, "integer AgentType codes"),
        ({"dt": 0.0}, "'dt' must be a positive"),
        ({"valid": np.array([1, 1, 1])}, "'valid' must be a boolean"),
        ({"xy": np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0]])},
         r"'xy' is NaN/inf for 1 valid agents \(first index 1\)"),
        ({"vmap": "town"}, "'vmap' must be a VectorMap"),
    ],
)
def test_bad_input_gives_clear_errors(change: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"xy": np.zeros((3, 2)), "heading": np.zeros(3), "vel": np.zeros((3, 2)),
                               "types": np.array([0, 1, 2]), "vmap": None, "dt": 0.5, "valid": None}
    args.update(change)
    with pytest.raises((ValueError, TypeError), match=match):
        form_cliques_from_states(**args)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="CliqueConfig"):
        CliqueFormer({"max_clique_size": 3})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------- invariants
def test_cover_max_size_symmetry_and_determinism_on_random_scenes() -> None:
    for seed in range(40):
        rng = np.random.default_rng(seed)
        vmap = random_map(rng, size=50.0)
        snap = random_snapshot(rng, vmap, n=int(rng.integers(20, 60)), size=50.0)
        max_size = int(rng.integers(1, 6))
        cfg = CliqueConfig(max_clique_size=max_size, split_method="louvain" if seed % 3 else "greedy")
        r = form_cliques_from_states(*snap.args(), config=cfg, valid=snap.valid)
        check_cover(r, max_size)
        again = form_cliques_from_states(*snap.args(), config=cfg, valid=snap.valid)
        assert r.clique_ids.tolist() == again.clique_ids.tolist()
        assert r.edges.tolist() == again.edges.tolist()
        # permuting the agents permutes the graph (edges, weights and reasons are per pair)
        perm = rng.permutation(r.num_agents)
        pv = None if snap.valid is None else snap.valid[perm]
        rp = form_cliques_from_states(snap.xy[perm], snap.heading[perm], snap.vel[perm], snap.types[perm], vmap,
                                      snap.dt, config=cfg, valid=pv)
        inv = np.argsort(perm)

        def as_dict(res: CliqueResult, relabel: np.ndarray | None) -> dict[tuple[int, int], float]:
            e = res.edges if relabel is None else relabel[res.edges]
            return {(int(min(a, b)), int(max(a, b))): float(w) for (a, b), w in zip(e, res.weights, strict=True)}

        got, want = as_dict(rp, perm), as_dict(r, None)
        assert got.keys() == want.keys()
        assert np.allclose([got[k] for k in want], list(want.values()))
        check_cover(rp, max_size)
        assert (rp.clique_ids[inv] >= 0).tolist() == r.valid.tolist()


def test_timings_and_result_fields() -> None:
    rng = np.random.default_rng(9)
    vmap = random_map(rng)
    snap = random_snapshot(rng, vmap, n=30)
    r = form_cliques_from_states(*snap.args(), valid=snap.valid)
    from simmf.cliques.former import STAGES

    assert set(r.timings) == set(STAGES) and all(v >= 0 for v in r.timings.values())
    assert r.xy.shape == (30, 2) and r.types.dtype == np.int8 and r.pruned_reasons.dtype == np.uint8
    assert (r.edges[:, 0] < r.edges[:, 1]).all() and (r.pruned_pairs[:, 0] < r.pruned_pairs[:, 1]).all()
    assert (r.weights > 0).all()


# ---------------------------------------------------------------------------------------- picture
def test_plot_cliques_writes_png(tmp_path: Path) -> None:
    from simmf.viz.cliques import clique_colors, plot_cliques

    rows = [(V, 0.0, -2.0, 0.0, 10.0), (V, 30.0, 2.0, math.pi, 10.0), (V, -15.0, -2.0, 0.0, 10.0),
            (P, 10.0, 8.0, 0.0, 1.0)]
    scene = to_scene(agents(rows, divided_road()))
    r = form_cliques(scene, 1)
    out = tmp_path / "cliques.png"
    fig = plot_cliques(scene, r, out=out)
    assert out.stat().st_size > 10_000
    assert fig.axes[0].get_title().startswith("cliques (simmf)")
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "BO" in texts  # the pruned pair across the median is labelled barrier + no lane overlap
    fig2 = plot_cliques(None, form_cliques_from_states(*agents(rows, None).args()), out=tmp_path / "nomap.svg")
    assert (tmp_path / "nomap.svg").exists() and fig2 is not None
    cols = clique_colors(np.array([0, 0, 1, -1]))
    assert cols[0] == cols[1] and cols[2] == cols[3]  # singleton and invalid are grey
    with pytest.raises(ValueError, match="agents"):
        plot_cliques(to_scene(agents(rows[:2], None)), r)
