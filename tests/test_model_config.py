"""ModelConfig: presets (YAML files), overrides, validation errors, schedules."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from simmf.model import ConfigError, load_model_config
from simmf.model.config import ScheduleConfig, from_dict, preset_dir


@pytest.mark.parametrize("name", ["simmf", "wo_T", "wo_A", "scept"])
def test_yaml_presets_load_with_their_name(name: str) -> None:
    assert (preset_dir() / f"{name}.yaml").exists()
    assert load_model_config(name).name == name


def test_unknown_preset_names_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="known presets"):
        load_model_config("no_such_preset")


def test_preset_switches() -> None:
    s, t, a, c = (load_model_config(n) for n in ("simmf", "wo_T", "wo_A", "scept"))
    assert s.attention.enabled and s.latent.temporal and s.num_latent_steps == 4 and s.steps_per_latent == 2
    assert t.attention.enabled and not t.latent.temporal and t.num_latent_steps == 1 and t.steps_per_latent == 8
    assert not a.attention.enabled and a.latent.temporal
    assert not c.attention.enabled and not c.latent.temporal and c.map.types == ("VEHICLE",)
    assert s.time.dt == 0.5 and s.time.history_frames == 8 and s.time.horizon_steps == 8


def test_overrides_nested_and_dotted_and_eth_time_base() -> None:
    cfg = load_model_config("simmf", {"time": {"dt": 0.4, "horizon_steps": 12}, "latent.num_categories": 6,
                                      "map.rasters.VEHICLE.size_px": 32, "map.rasters.PEDESTRIAN.size_px": 32,
                                      "map.rasters.CYCLIST.size_px": 32})
    assert cfg.time.dt == 0.4 and cfg.latent.num_categories == 6
    assert cfg.steps_per_latent == 2 and cfg.num_latent_steps == 6  # 0.8 s latent steps over 4.8 s
    assert cfg.map.rasters["VEHICLE"].resolution_m == 0.5 and cfg.raster_size == 32
    assert cfg.replace({"latent.temporal": False}).num_latent_steps == 1
    ped = load_model_config("simmf", {"agent_types": ["PEDESTRIAN"]})
    assert ped.type_codes == (1,)


def test_eth_ucy_preset_wires_the_policy_as_scept_for_every_variant() -> None:
    """The ``eth_ucy`` train preset gives every variant ScePT's pedestrian policy wiring; the driving presets keep
    the default (their checkpoints and results predate the switches)."""
    from simmf.training.config import load_train_config

    for variant in ("simmf", "scept", "wo_A", "wo_T"):
        cfg = load_train_config("eth_ucy", [f"model={variant}"]).model_config()
        assert cfg.policy.guide and not cfg.policy.static_context and cfg.policy.guide_h0_latent
        assert cfg.policy.hidden == 32 and cfg.latent.num_categories == 6
    for name in ("simmf", "scept"):
        drive = load_model_config(name).policy
        assert drive.static_context and not drive.guide_h0_latent

def test_eth_ucy_annealers_follow_scept_pedestrian_config() -> None:
    """ScePT's sigmoid annealer is ``start + (finish - start) * sigmoid((step - crossover) / (crossover / divisor))``;
    its pedestrian config (``clique_ped_config.json``) sets gamma 0.05 -> 0.5 (crossover 1500, divisor 3) and KL
    weight 0 -> 100 (400, 4). The ``eth_ucy`` preset's schedules must give the same values at every step of the budget
    (the nuScenes gamma crossover, 3000, was once copied here). The config's collision weight (1 -> 2) multiplies a
    term that is ~0 as ScePT computes it (its ``PED_PED_collision`` takes one norm over all the batch's edges; see
    the preset's comment): the preset has none. Its tracking term is ScePT's, from the last decoded mode."""
    from simmf.training.config import load_train_config

    def scept(start: float, end: float, crossover: float, divisor: float, step: int) -> float:
        return start + (end - start) / (1.0 + math.exp(-(step - crossover) / (crossover / divisor)))

    loss = load_train_config("eth_ucy", ["model=scept"]).model_config().loss
    for step in (0, 200, 400, 700, 1000, 1274):
        assert loss.cvar_gamma.value(step) == pytest.approx(scept(0.05, 0.5, 1500, 3, step), abs=1e-12)
        assert loss.kl.value(step) == pytest.approx(scept(0.0, 100.0, 400, 4, step), abs=1e-9)
        assert loss.collision.value(step) == 0.0
    assert loss.cvar_gamma.value(1274) == pytest.approx(0.225, abs=1e-3)  # not WTA-like 0.118 at the end
    assert loss.tracking_form == "scept"
    assert load_model_config("scept").loss.tracking_form == "mean"  # the driving preset keeps ours


def test_eth_ucy_pedestrian_frame_is_scepts_and_driving_keeps_heading_frames() -> None:
    """ScePT's ``PED_rel_state`` translates pedestrian states without turning them: the ``eth_ucy`` preset does so for
    every variant; the driving presets keep heading-aligned frames."""
    from simmf.training.config import load_train_config

    for model in ("scept", "simmf"):
        assert load_train_config("eth_ucy", [f"model={model}"]).model_config().encoder.pedestrian_world_axes
    for name in ("simmf", "scept"):
        assert not load_model_config(name).encoder.pedestrian_world_axes




def test_dict_and_json_round_trip() -> None:
    import json

    for name in ("simmf", "scept"):
        cfg = load_model_config(name, {"latent.num_categories": 3})
        assert from_dict(cfg.to_dict()) == cfg
        assert from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_yaml_file_with_base(tmp_path: Path) -> None:
    f = tmp_path / "mine.yaml"
    f.write_text("base: wo_A\nname: mine\nlatent:\n  num_categories: 5\n")
    cfg = load_model_config(f)
    assert cfg.name == "mine" and not cfg.attention.enabled and cfg.latent.num_categories == 5


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"latent.foo": 1}, "latent"),
        ({"time.dt": -1.0}, "time.dt"),
        ({"time.dt": "fast"}, "time.dt"),
        ({"latent.num_categories": 1}, "latent.num_categories"),
        ({"map.rasters.VEHICLE.size_px": 32}, "map.rasters"),
        ({"policy.dynamics.VEHICLE": "bicycle"}, "policy.dynamics.VEHICLE"),
        ({"agent_types": ["TRUCK"]}, "agent_types"),
        ({"loss.kl.kind": "cosine"}, "loss.kl.kind"),
        ({"attention.enabled": 1}, "attention.enabled"),
    ],
)
def test_invalid_values_name_the_field(overrides: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_model_config("simmf", overrides)


def test_unknown_preset_and_missing_file() -> None:
    with pytest.raises(ConfigError, match="unknown model preset"):
        load_model_config("nope")
    with pytest.raises(ConfigError, match="does not exist"):
        load_model_config("/nonexistent/x.yaml")


def test_schedules() -> None:
    assert ScheduleConfig("constant", end=2.0).value(10**6) == 2.0
    sig = ScheduleConfig("sigmoid", start=1.0, end=100.0, center=400.0, width=100.0)
    assert math.isclose(sig.value(400), 50.5) and sig.value(0) < 3.0 and sig.value(2000) > 99.9
    lin = ScheduleConfig("linear", start=0.0, end=1.0, center=10.0, width=5.0)
    assert lin.value(0) == 0.0 and math.isclose(lin.value(10), 0.5) and lin.value(99) == 1.0
    ex = ScheduleConfig("exponential", start=0.3, end=0.2, rate=0.997)
    assert math.isclose(ex.value(0), 0.3) and abs(ex.value(5000) - 0.2) < 1e-6
