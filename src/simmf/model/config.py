"""Typed model configuration: :class:`ModelConfig` (nested dataclasses), validation, YAML presets.

A configuration is data: YAML -> :func:`load_model_config` -> a frozen, validated
:class:`ModelConfig`. Modules receive plain arguments taken from it.

Presets live in ``simmf/configs/model/<name>.yaml``, shipped inside the package (``configs/`` at the
repository root links there): ``simmf``, ``wo_T``, ``wo_A``, ``scept``. A preset may name a ``base:``
preset whose values it overrides. Dataset-specific values (time base, agent types, ScePT's pedestrian
setting for ETH/UCY) live in the dataset's train preset (``configs/train/<dataset>.yaml``,
``model_overrides``), not here.

Switches (one model class, four configurations):

=========== ================= ============================ ==========================================
preset      attention (A)     temporal latents (T)         notes
=========== ================= ============================ ==========================================
``simmf``   on                on (one latent per second)   the full model
``wo_T``    on                off (one latent per horizon)
``wo_A``    off               on
``scept``   off               off                          maps for vehicles only, like ScePT
=========== ================= ============================ ==========================================

Overrides are a nested dict (``{"latent": {"num_categories": 3}}``) or dotted keys
(``{"latent.num_categories": 3}``); an unknown key raises :class:`ConfigError` naming it.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from simmf.config_io import ConfigError, build_dataclass, deep_update, expand_dotted, to_plain
from simmf.scene.types import AgentType


# --------------------------------------------------------------------------------------------- sections
@dataclasses.dataclass(frozen=True)
class TimeConfig:
    """Protocol time base: ``dt`` (s) between frames, ``history_frames`` observed frames including the
    current one (8 -> 3.5 s at 2 Hz), ``horizon_steps`` predicted steps (8 -> 4 s at 2 Hz)."""

    dt: float = 0.5
    history_frames: int = 8
    horizon_steps: int = 8


@dataclasses.dataclass(frozen=True)
class RasterSpec:
    """One agent type's local raster: ``size_px`` x ``size_px`` pixels of ``resolution_m`` metres,
    the agent ``behind_m`` metres in front of the patch's back edge, centred laterally."""

    size_px: int = 64
    resolution_m: float = 0.5
    behind_m: float = 8.0


def _default_rasters() -> dict[str, RasterSpec]:
    return {
        "VEHICLE": RasterSpec(64, 0.5, 8.0),
        "PEDESTRIAN": RasterSpec(64, 0.25, 4.0),
        "CYCLIST": RasterSpec(64, 0.5, 8.0),
    }


@dataclasses.dataclass(frozen=True)
class MapConfig:
    """Local semantic rasters: which agent types get one, per-type raster geometry, drawing widths.

    ``channels`` are drawn in this order (see :mod:`simmf.maps.raster`); ``lane_half_width_m`` is
    used for lanes without boundary polylines; ``line_width_m`` is the drawn width of dividers.
    """

    enabled: bool = True
    types: tuple[str, ...] = ("VEHICLE", "PEDESTRIAN", "CYCLIST")
    rasters: dict[str, RasterSpec] = dataclasses.field(default_factory=_default_rasters)
    channels: tuple[str, ...] = ("drivable", "road_divider", "lane_divider", "crosswalk", "walkway")
    lane_half_width_m: float = 1.75
    line_width_m: float = 0.5


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Local encoders: node-history LSTM width, edge-history LSTM width (one LSTM per ordered type
    pair), map CNN conv widths and output width, posterior future encoder width, dropout.

    ``pedestrian_world_axes`` (ScePT's ``PED_rel_state``): a pedestrian's agent frame is its position at the
    current step with the world's axes (heading 0), not rotated to its heading; every input, output and
    rollout of that agent is then in world-aligned axes. Other types keep heading-aligned frames."""

    node_hidden: int = 32
    edge_hidden: int = 32
    map_hidden: int = 32
    map_conv_channels: tuple[int, ...] = (16, 32, 32)
    future_hidden: int = 32
    dropout: float = 0.1
    position_scale_m: float = 10.0
    velocity_scale_mps: float = 5.0
    pedestrian_world_axes: bool = False


@dataclasses.dataclass(frozen=True)
class AttentionConfig:
    """Global multi-head attention (A): one head per local feature (map, node, edge); an agent attends
    to every other agent of its scene within ``radius_m`` at the current time."""

    enabled: bool = True
    radius_m: float = 30.0
    hidden: int = 32
    relative_values: bool = True


@dataclasses.dataclass(frozen=True)
class LatentConfig:
    """Discrete joint latents (T).

    ``temporal``: one categorical latent per agent per ``step_s`` seconds of the horizon (otherwise
    one for the whole horizon). Each latent step's joint over a clique is a factor graph (node +
    ordered-pair potentials). Cliques with ``num_categories ** n <= max_enumeration`` are enumerated
    exactly; larger ones use Gibbs sampling (``gibbs_chains`` parallel chains, ``gibbs_sweeps``
    sweeps each). Mode selection keeps sequences at Hamming distance ``>= min_hamming`` (ScePT's rule).
    At inference (not in training) ``eval_selection: "coverage"`` instead picks, greedily, the joint mode
    that gives the most agents an own latent sequence none of the picked modes gave them (see
    :func:`simmf.model.latent.select_beam_by`), and ``"prefix"`` the one that gives the most agents a new
    own latent at the earliest latent step (per-second latents); ``eval_pool`` is how many best-ranked candidates the
    selection scans (0: ``max(3 N, N + 8)``; ScePT scans every assignment). ``"endpoints"`` selects in
    trajectory space instead: the beam (ScePT's Hamming rule) decodes ``max(N, eval_pool or max(3 N, N + 8))``
    joint hypotheses, and of those the prior-weighted medoid of the endpoints is taken first, then each time
    the one whose endpoints are farthest from the picks so far (:func:`simmf.model.latent.select_by_endpoints`);
    ``"medoids"`` takes the same medoid first, then each time the one that most lowers the prior-expected distance
    from a pool endpoint to its nearest pick (greedy k-medoids).
    The modes come in that order with their prior probabilities renormalised over the picks, so the best of
    ``n < N`` by that rule is an ``n``-mode prediction (the first ``n`` picks), not the ``n`` most probable.
    Training decodes ``train_modes`` ranked + ``train_random_modes`` random hypotheses; ``train_rank``
    ranks them by the ``"posterior"`` (default) or, like ScePT, the ``"prior"``.

    KL term: ``kl_direction`` ``"q_p"`` is ``KL(q || p)`` (the usual ELBO), ``"p_q"`` ScePT's
    ``KL(p || q)``; ``kl_reduction`` ``"mean"`` over cliques or ScePT's ``"sum"`` over the cliques of a
    batch; ``kl_step_reduction`` ``"sum"`` adds the KL of each latent step, ``"mean"`` averages it over the
    ``num_latent_steps`` steps, so that one weight schedule (tuned for ScePT's single latent) costs a clique the
    same whatever the number of latent steps; ``free_bits_nats``: each latent step's KL below this many nats
    costs nothing (the term is ``max(KL, free_bits)``), which keeps the posterior from collapsing onto the prior.

    ``potential_init_scale``: the output layers of the prior's and posterior's potential MLPs start with
    their default initial weights and biases times this factor (1: PyTorch's default). Near-uniform initial
    tables are a fixed point of ScePT's CVaR matching: once the best mode's posterior mass reaches the CVaR
    level, its weight is constant and the posterior gets no gradient from the matching term.

    ``potential_frozen_middle``: the potential MLPs' hidden-to-hidden layers keep their random initial
    weights and are never trained, as in ScePT, whose ``simplelinear`` keeps its middle layers in a plain
    list (unregistered); with ``potential_hidden: [64, 64]`` that is the 64 -> 64 layer of each MLP.

    ``log_potential_clamp`` (nats; ``None``: off): the unnormalised joint log-potential table of each latent step
    is clamped from below at this value before it is normalised, as ScePT does (``log_pi_clamp``: -9 for
    pedestrians, -10 for nuScenes); entries below it then get no gradient and keep a floor of probability.
    """

    num_categories: int = 4
    temporal: bool = True
    step_s: float = 1.0
    potential_hidden: tuple[int, ...] = (64,)
    max_enumeration: int = 256
    gibbs_chains: int = 64
    gibbs_sweeps: int = 8
    min_hamming: int = 2
    eval_selection: str = "hamming"
    eval_pool: int = 0
    beam_width: int = 0
    train_modes: int = 8
    train_random_modes: int = 2
    train_rank: str = "posterior"
    kl_direction: str = "q_p"
    kl_reduction: str = "mean"
    kl_step_reduction: str = "sum"
    free_bits_nats: float = 0.0
    potential_init_scale: float = 1.0
    potential_frozen_middle: bool = False
    log_potential_clamp: float | None = None


#: ``PolicyConfig.guide_output`` values: the guide's output is the waypoint, or a velocity offset from v_0.
GUIDE_OUTPUTS = ("position", "velocity_residual")


def _default_limits() -> dict[str, tuple[float, float]]:
    return {"VEHICLE": (5.0, 1.0), "PEDESTRIAN": (5.0, 5.0), "CYCLIST": (3.0, 1.5)}


def _default_dynamics() -> dict[str, str]:
    return {"VEHICLE": "unicycle", "PEDESTRIAN": "double_integrator", "CYCLIST": "unicycle"}


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Closed-loop policy: GRU width, interaction-attention width, action MLP hidden widths, per-type
    control bounds and dynamics. Unicycle bounds are ``(|a| m/s^2, |yaw rate| rad/s)``; double-integrator
    bounds are ``(|a_x|, |a_y|)`` m/s^2 in the agent frame.

    ``guide`` (ScePT's guide GRU): a GRU of width ``guide_hidden`` turns the static encoding and the
    current latent into agent-frame reference waypoints (m), one per policy step; the policy sees the
    offsets from its position to the previous and the next waypoint, and the loss adds the reference
    matching and tracking terms (:class:`LossConfig`). ``z_to_head``: the latent one-hot also enters the
    action head, not only the GRU input (ScePT's action MLP takes ``z``). ``head_frozen_middle``: the action
    head's hidden-to-hidden layers (``mlp_hidden[0] -> mlp_hidden[1]``, ...) keep their random initial weights
    and are never trained, as ScePT's ``simplelinear`` (its 128 -> 64 layer of the action net).

    ``static_context`` (ours, default on): the policy GRU takes the agent's static encoding (history, map,
    attention) as an input at every step and starts from a map of it. Off, it is wired as ScePT's obs LSTM: no
    static encoding, the initial state a map of the agent's current state (ego features at ``t = 0``), so that
    the history reaches the rollout only through the guide's waypoints. ``guide_h0_latent`` (ScePT's): the
    guide's initial state is a map of ``[x, one-hot z]`` (the first latent step's category), not of ``x``
    alone.

    ``guide_output``: what the guide's output layer gives at each policy step. ``"position"`` (ScePT's): the
    waypoint itself, ``w_t = Linear(g_t) * position_scale_m`` (agent frame, m). ``"velocity_residual"`` (ours):
    a velocity offset from the agent's current velocity ``v_0`` (agent frame, m/s), integrated,
    ``w_t = w_{t-1} + (v_0 + Linear(g_t) * velocity_scale_mps) * dt`` with ``w_{-1} = 0``, so an untrained guide
    is the constant-velocity path and the GRU only learns the departures from it."""

    hidden: int = 64
    interaction_hidden: int = 32
    mlp_hidden: tuple[int, ...] = (64,)
    guide: bool = False
    guide_hidden: int = 128
    z_to_head: bool = False
    head_frozen_middle: bool = False
    static_context: bool = True
    guide_h0_latent: bool = False
    guide_output: str = "position"
    control_limits: dict[str, tuple[float, float]] = dataclasses.field(default_factory=_default_limits)
    dynamics: dict[str, str] = dataclasses.field(default_factory=_default_dynamics)


@dataclasses.dataclass(frozen=True)
class ScheduleConfig:
    """A weight as a function of the training step.

    ``constant``: ``end``. ``sigmoid``: ``start + (end - start) * sigmoid((step - center) / width)``.
    ``linear``: ``start`` -> ``end`` between steps ``center - width`` and ``center + width``.
    ``exponential``: ``end - (end - start) * rate ** step``.
    """

    kind: str = "constant"
    start: float = 0.0
    end: float = 1.0
    center: float = 0.0
    width: float = 1.0
    rate: float = 0.999

    def value(self, step: int) -> float:
        if self.kind == "constant":
            return self.end
        if self.kind == "sigmoid":
            x = (step - self.center) / self.width
            s = 1.0 / (1.0 + math.exp(-max(min(x, 60.0), -60.0)))
            return self.start + (self.end - self.start) * s
        if self.kind == "linear":
            lo, hi = self.center - self.width, self.center + self.width
            f = 0.0 if step <= lo else 1.0 if step >= hi else (step - lo) / (hi - lo)
            return self.start + (self.end - self.start) * f
        if self.kind == "exponential":
            return self.end - (self.end - self.start) * self.rate ** max(step, 0)
        raise ConfigError(f"schedule kind {self.kind!r} unknown")


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Loss weights: trajectory matching (mean displacement, m), heading error (rad, vehicles),
    KL(q || p) and the collision penalty, the latter two as schedules of the training step.
    ``collision_alpha`` (1/m) is the sigmoid slope of the penalty on signed distance.
    ``wta_weight`` in [0, 1] blends the posterior-weighted matching with winner-takes-all matching
    (the best decoded joint hypothesis per clique), which keeps the decoded modes from collapsing.

    ``matching``: ``"weighted"`` (posterior weights over the decoded modes) or ScePT's ``"cvar"``: the
    posterior weights re-weighted towards the lowest-loss modes at level ``cvar_gamma(step)`` (see
    :func:`simmf.model.losses.cvar_weights`); from ``gamma >= cvar_argmax_from`` only the most probable
    mode keeps the gradient of its loss. ``cvar_scope``: ``"clique"`` re-weights the joint modes once per
    clique by the clique's summed loss; ScePT's ``"agent"`` does it for every agent by its own loss, so each
    agent's best joint mode takes the weight (a per-agent winner-takes-all while ``gamma`` is small, which is
    what makes each agent's latent categories specialise). ``matching_norm``: ``"ade"`` (mean L2 over valid steps, m) or
    ScePT's ``"frobenius"`` (``||error||_F`` over steps and x/y). With the policy's guide on, each mode's
    loss adds ``reference(step) * ||guide - future||`` and the total adds ``tracking_weight`` times the mean
    distance between the rollout and its guide (m). ``tracking_form``: ``"mean"`` (ours) averages that distance over
    the policy steps, the valid decoded modes and the agents; ScePT's ``"scept"`` takes the last decoded hypothesis
    column only (its decoder overwrites the term mode by mode; a clique with fewer valid modes pads that column
    with its first pick, where ScePT's padding decodes category 0) and, per agent type and policy step, the norm of
    the rollout-minus-guide positions over all the type's agents (Frobenius over agents and x/y) divided by their
    number, summed over the steps whose gap the policy reads (all but the last).

    ``ranking_weight`` (not in ScePT; 0 turns it off) adds the cross-entropy of the prior's and the
    posterior's distributions over the decoded joint modes towards each clique's lowest-loss mode
    (:func:`simmf.model.losses.best_mode_ranking`), averaged over the cliques with a future (summed
    over the batch, as ScePT's KL, it outweighs the matching term in the shared encoder and the decoded
    modes lose coverage: zara1 best of 20 FDE 0.72 m against 0.62 m at step 250). Without it, CVaR
    matching leaves the latent distributions free once the best mode has mass ``gamma``. On ETH/UCY it
    makes the most probable mode a better single guess but leaves the potentials nearly independent of
    the agents (the README's calibration section), so no preset turns it on."""

    trajectory_weight: float = 1.0
    wta_weight: float = 0.0
    heading_weight: float = 0.0
    kl: ScheduleConfig = dataclasses.field(
        default_factory=lambda: ScheduleConfig("sigmoid", start=0.05, end=1.0, center=500.0, width=150.0)
    )
    collision: ScheduleConfig = dataclasses.field(
        default_factory=lambda: ScheduleConfig("sigmoid", start=0.0, end=0.5, center=1000.0, width=300.0)
    )
    collision_alpha: float = 5.0
    collision_margin_m: float = 0.0
    matching: str = "weighted"
    matching_norm: str = "ade"
    cvar_gamma: ScheduleConfig = dataclasses.field(
        default_factory=lambda: ScheduleConfig("sigmoid", start=0.2, end=0.9, center=3000.0, width=1000.0)
    )
    cvar_argmax_from: float = 0.7
    cvar_scope: str = "clique"
    reference: ScheduleConfig = dataclasses.field(
        default_factory=lambda: ScheduleConfig("exponential", start=0.3, end=0.2, rate=0.997)
    )
    tracking_weight: float = 1.0
    tracking_form: str = "mean"
    ranking_weight: float = 0.0


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """The whole model configuration (see the module docstring)."""

    name: str = "simmf"
    agent_types: tuple[str, ...] = ("VEHICLE", "PEDESTRIAN", "CYCLIST")
    time: TimeConfig = dataclasses.field(default_factory=TimeConfig)
    map: MapConfig = dataclasses.field(default_factory=MapConfig)
    encoder: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)
    attention: AttentionConfig = dataclasses.field(default_factory=AttentionConfig)
    latent: LatentConfig = dataclasses.field(default_factory=LatentConfig)
    policy: PolicyConfig = dataclasses.field(default_factory=PolicyConfig)
    loss: LossConfig = dataclasses.field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        validate(self)

    # ------------------------------------------------------------------ derived quantities
    @property
    def type_codes(self) -> tuple[int, ...]:
        """``AgentType`` codes of :attr:`agent_types`, in order."""
        return tuple(int(AgentType.parse(t)) for t in self.agent_types)

    @property
    def steps_per_latent(self) -> int:
        """Policy steps covered by one latent step (the whole horizon when not temporal)."""
        if not self.latent.temporal:
            return self.time.horizon_steps
        return max(1, min(self.time.horizon_steps, round(self.latent.step_s / self.time.dt)))

    @property
    def num_latent_steps(self) -> int:
        """``S``: latent steps over the horizon (the last one may cover fewer policy steps)."""
        return -(-self.time.horizon_steps // self.steps_per_latent)

    @property
    def raster_size(self) -> int:
        """Common raster side (px) of every type."""
        return next(iter(self.map.rasters.values())).size_px

    def to_dict(self) -> dict[str, Any]:
        return dict(to_plain(self))

    def replace(self, overrides: Mapping[str, Any]) -> ModelConfig:
        """A copy with ``overrides`` (nested or dotted keys) applied and validated."""
        data = self.to_dict()
        deep_update(data, copy.deepcopy(expand_dotted(overrides, "model config")))
        return from_dict(data)


# --------------------------------------------------------------------------------------------- validation
def _require(cond: bool, field: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"model config field '{field}': {msg}")


def validate(cfg: ModelConfig) -> None:
    """Check ranges and cross-field consistency; raise :class:`ConfigError` naming the field."""
    t = cfg.time
    _require(t.dt > 0 and math.isfinite(t.dt), "time.dt", f"must be a positive number of seconds, got {t.dt}")
    _require(t.history_frames >= 1, "time.history_frames", f"must be >= 1, got {t.history_frames}")
    _require(t.horizon_steps >= 1, "time.horizon_steps", f"must be >= 1, got {t.horizon_steps}")
    _require(len(cfg.agent_types) > 0, "agent_types", "must name at least one agent type")
    for name in cfg.agent_types:
        try:
            AgentType.parse(name)
        except ValueError as err:
            raise ConfigError(f"model config field 'agent_types': {err}") from None
    _require(len(set(cfg.type_codes)) == len(cfg.type_codes), "agent_types", "has duplicates")
    m = cfg.map
    known_channels = ("drivable", "road_divider", "lane_divider", "crosswalk", "walkway")
    for c in m.channels:
        _require(c in known_channels, "map.channels", f"unknown channel {c!r}; known {list(known_channels)}")
    _require(0 < len(m.channels) <= 8, "map.channels", "must list 1..8 channels")
    for name in cfg.agent_types:
        _require(name in m.rasters, f"map.rasters.{name}", "missing raster spec for a configured agent type")
    sizes = {r.size_px for r in m.rasters.values()}
    _require(len(sizes) == 1, "map.rasters", f"every type must use the same size_px, got {sorted(sizes)}")
    for k, r in m.rasters.items():
        _require(r.size_px >= 8, f"map.rasters.{k}.size_px", f"must be >= 8, got {r.size_px}")
        _require(r.resolution_m > 0, f"map.rasters.{k}.resolution_m", "must be > 0 metres per pixel")
        _require(0 <= r.behind_m <= r.size_px * r.resolution_m, f"map.rasters.{k}.behind_m",
                 "must lie within the patch length")
    for name in m.types:  # types not in agent_types are ignored (e.g. pedestrian-only datasets)
        try:
            AgentType.parse(name)
        except ValueError as err:
            raise ConfigError(f"model config field 'map.types': {err}") from None
    _require(m.lane_half_width_m > 0, "map.lane_half_width_m", "must be > 0")
    _require(m.line_width_m > 0, "map.line_width_m", "must be > 0")
    e = cfg.encoder
    for f in ("node_hidden", "edge_hidden", "map_hidden", "future_hidden"):
        _require(getattr(e, f) >= 1, f"encoder.{f}", "must be >= 1")
    _require(len(e.map_conv_channels) >= 1 and min(e.map_conv_channels) >= 1, "encoder.map_conv_channels",
             "must list >= 1 positive widths")
    _require(0.0 <= e.dropout < 1.0, "encoder.dropout", f"must be in [0, 1), got {e.dropout}")
    a = cfg.attention
    _require(a.radius_m > 0, "attention.radius_m", "must be > 0 metres")
    _require(a.hidden >= 1, "attention.hidden", "must be >= 1")
    la = cfg.latent
    _require(la.num_categories >= 2, "latent.num_categories", f"must be >= 2, got {la.num_categories}")
    _require(la.step_s > 0, "latent.step_s", "must be > 0 seconds")
    _require(la.max_enumeration >= la.num_categories, "latent.max_enumeration",
             "must allow at least a single agent (>= num_categories)")
    _require(la.gibbs_chains >= 1 and la.gibbs_sweeps >= 1, "latent.gibbs_chains", "chains and sweeps >= 1")
    _require(la.min_hamming >= 0, "latent.min_hamming", "must be >= 0")
    _require(la.eval_selection in ("hamming", "coverage", "prefix", "endpoints", "medoids"), "latent.eval_selection",
             "must be 'hamming', 'coverage', 'prefix', 'endpoints' or 'medoids'")
    _require(la.eval_pool >= 0, "latent.eval_pool", "must be >= 0")
    _require(la.beam_width >= 0, "latent.beam_width", "must be >= 0 (0: the number of requested modes)")
    _require(la.train_modes >= 1, "latent.train_modes", "must be >= 1")
    _require(la.train_random_modes >= 0, "latent.train_random_modes", "must be >= 0")
    _require(la.train_rank in ("posterior", "prior"), "latent.train_rank",
             f"must be 'posterior' or 'prior', got {la.train_rank!r}")
    _require(la.kl_direction in ("q_p", "p_q"), "latent.kl_direction",
             f"must be 'q_p' or 'p_q', got {la.kl_direction!r}")
    _require(la.kl_reduction in ("mean", "sum"), "latent.kl_reduction",
             f"must be 'mean' or 'sum', got {la.kl_reduction!r}")
    _require(la.kl_step_reduction in ("mean", "sum"), "latent.kl_step_reduction",
             f"must be 'mean' or 'sum', got {la.kl_step_reduction!r}")
    _require(la.free_bits_nats >= 0, "latent.free_bits_nats", "must be >= 0 nats")
    _require(la.potential_init_scale > 0, "latent.potential_init_scale", "must be > 0")
    _require(la.log_potential_clamp is None or math.isfinite(la.log_potential_clamp), "latent.log_potential_clamp",
             f"must be a finite number of nats or null, got {la.log_potential_clamp}")
    p = cfg.policy
    _require(p.hidden >= 1 and p.interaction_hidden >= 1, "policy.hidden", "must be >= 1")
    _require(p.guide_hidden >= 1, "policy.guide_hidden", "must be >= 1")
    _require(p.guide or not p.guide_h0_latent, "policy.guide_h0_latent", "needs policy.guide: true")
    _require(p.guide_output in GUIDE_OUTPUTS, "policy.guide_output",
             f"must be one of {list(GUIDE_OUTPUTS)}, got {p.guide_output!r}")
    _require(p.guide or p.static_context, "policy.static_context",
             "false needs policy.guide: true (without the guide the rollout would never see the history)")
    for name in cfg.agent_types:
        _require(name in p.control_limits, f"policy.control_limits.{name}", "missing for a configured type")
        _require(name in p.dynamics, f"policy.dynamics.{name}", "missing for a configured type")
    for k, lim in p.control_limits.items():
        _require(len(lim) == 2 and min(lim) > 0, f"policy.control_limits.{k}",
                 f"must be two positive bounds, got {lim}")
    for k, d in p.dynamics.items():
        _require(d in ("unicycle", "double_integrator"), f"policy.dynamics.{k}",
                 f"must be 'unicycle' or 'double_integrator', got {d!r}")
    lo = cfg.loss
    for f in ("kl", "collision", "cvar_gamma", "reference"):
        s: ScheduleConfig = getattr(lo, f)
        _require(s.kind in ("constant", "sigmoid", "linear", "exponential"), f"loss.{f}.kind",
                 f"must be constant/sigmoid/linear/exponential, got {s.kind!r}")
        _require(s.width > 0, f"loss.{f}.width", "must be > 0")
    _require(lo.trajectory_weight >= 0 and lo.heading_weight >= 0, "loss.trajectory_weight", "must be >= 0")
    _require(lo.collision_alpha > 0, "loss.collision_alpha", "must be > 0")
    _require(0.0 <= lo.wta_weight <= 1.0, "loss.wta_weight", f"must be in [0, 1], got {lo.wta_weight}")
    _require(lo.matching in ("weighted", "cvar"), "loss.matching", f"must be 'weighted' or 'cvar', got {lo.matching!r}")
    _require(lo.ranking_weight >= 0, "loss.ranking_weight", f"must be >= 0, got {lo.ranking_weight}")
    _require(lo.cvar_scope in ("clique", "agent"), "loss.cvar_scope",
             f"must be 'clique' or 'agent', got {lo.cvar_scope!r}")
    _require(lo.matching_norm in ("ade", "frobenius"), "loss.matching_norm",
             f"must be 'ade' or 'frobenius', got {lo.matching_norm!r}")
    _require(lo.tracking_weight >= 0, "loss.tracking_weight", "must be >= 0")
    _require(lo.tracking_form in ("mean", "scept"), "loss.tracking_form",
             f"must be 'mean' or 'scept', got {lo.tracking_form!r}")


# --------------------------------------------------------------------------------------------- (de)serialisation
def from_dict(data: Mapping[str, Any]) -> ModelConfig:
    """Build and validate a :class:`ModelConfig` from a plain nested mapping (missing keys: defaults)."""
    d = dict(data)
    d.pop("base", None)
    return build_dataclass(ModelConfig, d, "", "model config")


# --------------------------------------------------------------------------------------------- presets
def preset_dir() -> Path:
    """``simmf/configs/model`` inside the package (``configs/`` at the repository root links to it)."""
    return Path(__file__).resolve().parents[1] / "configs" / "model"


def _load_yaml_chain(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    if path in seen:
        raise ConfigError(f"model config {path}: 'base' chain loops through {[str(p) for p in seen]}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"model config {path}: invalid YAML ({e})") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"model config {path}: top level must be a mapping, got {type(raw).__name__}")
    base = raw.pop("base", None)
    if base is None:
        return raw
    bpath = Path(base) if str(base).endswith((".yaml", ".yml")) else path.parent / f"{base}.yaml"
    if not bpath.is_absolute():
        bpath = path.parent / bpath if str(base).endswith((".yaml", ".yml")) else bpath
    if not bpath.exists() and (preset_dir() / f"{base}.yaml").exists():  # a shipped preset by name
        bpath = preset_dir() / f"{base}.yaml"
    if not bpath.exists():
        raise ConfigError(f"model config {path}: base preset {base!r} not found ({bpath})")
    data = _load_yaml_chain(bpath, (*seen, path))
    deep_update(data, raw)  # raw is freshly parsed: no copy needed
    return data


def load_model_config(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> ModelConfig:
    """Load a preset by name (``"simmf"``, ``"wo_T"``, ``"wo_A"``, ``"scept"``) or a YAML file path,
    apply ``overrides`` (nested or dotted keys), validate and return the :class:`ModelConfig`."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if not p.exists():
            raise ConfigError(f"model config file {p} does not exist")
        data = _load_yaml_chain(p)
    else:
        name = str(name_or_path)
        f = preset_dir() / f"{name}.yaml"
        if f.exists():
            data = _load_yaml_chain(f)
        else:
            known = sorted(q.stem for q in preset_dir().glob("*.yaml"))
            raise ConfigError(f"unknown model preset {name!r}; known presets {known} (or pass a .yaml path)")
    base = ModelConfig().to_dict()
    deep_update(base, data)  # data is freshly parsed from YAML
    if overrides:
        deep_update(base, copy.deepcopy(expand_dotted(overrides, "model config")))
    return from_dict(base)
