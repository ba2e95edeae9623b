"""Scene data model: invariants, validation errors, slicing, frames."""

from __future__ import annotations

import numpy as np
import pytest

from simmf.scene import (
    AgentType,
    Scene,
    SceneValidationError,
    agent_to_world,
    map_agent_type,
    world_to_agent,
    wrap_angle,
)
from simmf.scene.frames import rotate_vectors


def make_scene(n: int = 4, t: int = 6, dt: float = 0.5, **kw: object) -> Scene:
    rng = np.random.default_rng(0)
    states = rng.normal(size=(n, t, 5)).astype(np.float32)
    args: dict[str, object] = dict(
        scene_id="s0", source="test", dt=dt, agent_ids=np.array([f"a{i}" for i in range(n)]),
        types=np.array([i % 3 for i in range(n)], dtype=np.int8), states=states,
        valid=np.ones((n, t), bool), sizes=np.full((n, 2), 2.0, np.float32), is_ego=np.eye(1, n, 0, dtype=bool)[0],
        timestamps=dt * np.arange(t),
    )
    args.update(kw)
    return Scene(**args)  # type: ignore[arg-type]


def test_basic_properties() -> None:
    s = make_scene()
    assert s.num_agents == 4 and s.num_timesteps == 6
    assert s.positions.shape == (4, 6, 2) and s.velocities.shape == (4, 6, 2)
    assert np.shares_memory(s.positions, s.states)
    assert s.ego_index == 0
    np.testing.assert_allclose(s.speeds, np.hypot(s.states[..., 3], s.states[..., 4]), rtol=1e-6)
    assert list(s.agents_of_type(AgentType.PEDESTRIAN)) == [1]
    assert s.index_of("a2") == 2
    with pytest.raises(KeyError):
        s.index_of("nope")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("states", np.zeros((4, 6, 4)), "states"),
        ("valid", np.ones((4, 5), bool), "valid"),
        ("valid", np.ones((4, 6), np.int8), "valid"),
        ("types", np.array([0, 1, 7, 0]), "types"),
        ("sizes", np.ones((4, 3)), "sizes"),
        ("sizes", -np.ones((4, 2)), "sizes"),
        ("timestamps", np.array([0, 0.5, 0.4, 1.5, 2.0, 2.5]), "timestamps"),
        ("timestamps", np.arange(6) * 0.1, "timestamps"),
        ("agent_ids", np.array(["a", "a", "b", "c"]), "agent_ids"),
        ("is_ego", np.ones(4, bool), "is_ego"),
        ("dt", -0.5, "dt"),
    ],
)
def test_validation_names_field(field: str, value: object, match: str) -> None:
    with pytest.raises(SceneValidationError, match=match):
        make_scene(**{field: value})


def test_nan_where_valid_is_an_error_but_fine_where_invalid() -> None:
    s = make_scene()
    st = s.states.copy()
    st[2, 3, 0] = np.nan
    with pytest.raises(SceneValidationError, match=r"states.*'a2'.*timestep 3"):
        make_scene(states=st)
    valid = np.ones((4, 6), bool)
    valid[2, 3] = False
    assert make_scene(states=st, valid=valid).valid.sum() == 23


def test_slicing_is_cheap_and_consistent() -> None:
    n, t = 1000, 200
    states = np.zeros((n, t, 5), np.float32)
    states[..., 0] = np.arange(t)[None]
    s = Scene.from_tracks("big", "test", 0.1, [str(i) for i in range(n)], [0] * n, states)
    assert s.states.nbytes == n * t * 5 * 4
    w = s.slice_time(50, 70)
    assert w.num_timesteps == 20 and np.shares_memory(w.states, s.states)
    assert w.states[0, 0, 0] == 50 and w.timestamps[0] == pytest.approx(5.0)
    sub = s.select_agents(np.arange(0, n, 10))
    assert sub.num_agents == 100 and sub.agent_ids[1] == "10"
    valid = np.zeros((n, t), bool)
    valid[:10, :30] = True
    s2 = s.replace(valid=valid)
    assert s2.slice_time(40, 60, drop_unobserved=True).num_agents == 0
    assert s2.slice_time(20, 60, drop_unobserved=True).num_agents == 10
    with pytest.raises(IndexError):
        s.slice_time(10, 300)


def test_agent_type_parsing_and_explicit_mapping() -> None:
    assert AgentType.parse("vehicle") is AgentType.VEHICLE and AgentType.parse(1) is AgentType.PEDESTRIAN
    with pytest.raises(ValueError, match="unknown agent type"):
        AgentType.parse("bus")
    mapping = {"vehicle.": AgentType.VEHICLE, "human.pedestrian.": AgentType.PEDESTRIAN, "movable_object.": None}
    assert map_agent_type("vehicle.car", mapping) is AgentType.VEHICLE
    assert map_agent_type("human.pedestrian.adult", mapping) is AgentType.PEDESTRIAN
    assert map_agent_type("movable_object.barrier", mapping) is None
    with pytest.raises(ValueError, match="animal"):
        map_agent_type("animal", mapping)


def test_frames_round_trip_and_known_answers() -> None:
    rng = np.random.default_rng(3)
    origin = rng.normal(size=(7, 2)) * 50
    heading = rng.uniform(-np.pi, np.pi, size=7)
    pts = rng.normal(size=(7, 11, 2)) * 20
    local = world_to_agent(pts, origin, heading)
    np.testing.assert_allclose(agent_to_world(local, origin, heading), pts, atol=1e-9)
    np.testing.assert_allclose(world_to_agent(agent_to_world(pts, origin, heading), origin, heading), pts, atol=1e-9)
    # a point 1 m ahead of an agent facing +y (heading pi/2) is at world (x, y+1)
    np.testing.assert_allclose(agent_to_world(np.array([[1.0, 0.0]]), np.array([3.0, 4.0]), np.pi / 2),
                               [[3.0, 5.0]], atol=1e-12)
    # a point to the agent's left is +y in the agent frame
    np.testing.assert_allclose(world_to_agent(np.array([[2.0, 4.0]]), np.array([3.0, 4.0]), np.pi / 2),
                               [[0.0, 1.0]], atol=1e-12)
    # distances are preserved
    np.testing.assert_allclose(np.linalg.norm(local - local[:, :1], axis=-1),
                               np.linalg.norm(pts - pts[:, :1], axis=-1), atol=1e-9)
    v = rotate_vectors(np.array([1.0, 0.0]), np.pi / 2)
    np.testing.assert_allclose(v, [0.0, 1.0], atol=1e-12)
    assert wrap_angle(3 * np.pi) == pytest.approx(-np.pi)
    assert np.all(np.abs(wrap_angle(rng.uniform(-20, 20, 100))) <= np.pi)
