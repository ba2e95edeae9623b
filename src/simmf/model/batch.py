"""The typed model input :class:`CliqueBatch` and its builder from scenes + clique labels.

One *item* is ``(scene, t, clique_ids)``: the scene at the current timestep ``t`` with the clique
former's labels ``clique_ids [N]`` (``-1`` for agents not in any clique). A batch holds one or more
items. Its agents are the *targets* (members of the predicted cliques, grouped by clique) followed,
per item, by *context* agents: every other agent of the scene valid at ``t`` within
``attention.radius_m`` of a target (only when attention is enabled). Context agents are encoded
and attended to but not predicted, so inter-clique context reaches every agent, and a batch of one
clique gives the same predictions as the same clique inside a batch of many.

Shapes (``A`` agents, ``C`` cliques, ``n_max`` largest clique, ``E`` edges, ``P`` attention pairs,
``I`` items, ``H`` history frames, ``T`` horizon steps, ``L`` map channels, ``K`` raster side):

=================== ==================== ===========================================================
field               shape / dtype        meaning
=================== ==================== ===========================================================
hist                [A, H, 5] f32        x, y (m), heading (rad), vx, vy (m/s) in the agent's frame at
                                         ``t`` (origin at its position, x along its heading); frame
                                         ``H-1`` is ``t``; zeros outside the valid suffix
hist_mask           [A, H] bool          the valid suffix ending at ``t`` (a gap ends the history)
hist_len            [A] i64              its length (>= 1)
fut, fut_mask       [A, T, 5], [A, T]    ground-truth future ``t+1..t+T`` in the same frame (zeros /
                                         False when unknown)
types, sizes        [A] i64, [A, 2] f32  AgentType codes; length, width (m)
pos0, heading0      [A, 2], [A] f32      world position at ``t`` minus the item's ``anchor`` (m);
                                         world heading at ``t`` (rad)
maps, map_present   [A, L, K, K] u8, [A] rotated local raster (:mod:`simmf.maps.raster`), and
                                         whether the agent has one (False: zeros, e.g. ETH/UCY)
agent_item          [A] i64              item of each agent
agent_clique        [A] i64              batch clique index, -1 for context agents
agent_slot          [A] i64              position inside its clique, -1 for context agents
scene_agent         [A] i64              index of the agent in its scene
members             [C, n_max] i64       batch agent index of each clique member, -1 padding
clique_item         [C] i64              item of each clique
clique_label        [C] i64              the clique former's label
edge_dst, edge_src  [E] i64              edge ``dst <- src`` for every ordered pair of clique mates
                                         (same label) with ``dst`` in the batch; ``src`` is -1 when
                                         the mate is not in the batch (mates of context agents)
edge_src_type       [E] i64              AgentType code of ``src``
edge_hist           [E, H, 9] f32        src relative to dst in dst's frame at each frame:
                                         dx, dy, dvx, dvy, cos dθ, sin dθ, distance, src length, width
edge_mask, edge_len [E, H] bool, [E]     common valid suffix (both agents observed)
attn_dst, attn_src  [P] i64              attention candidates: target ``dst`` may attend to ``src``
                                         (same item, ``src != dst``, within the radius at ``t``)
anchor              [I, 2] f64           world origin of each item's ``pos0`` (m)
item_t, item_source [I] i64              current timestep; index of the item in the builder's input
=================== ==================== ===========================================================

``agent_ids`` / ``scene_ids`` are Python lists (one string per agent / item). Targets are the agents
with ``agent_clique >= 0``; their members are ordered by scene index inside a clique, cliques by
label. :func:`collate_batches` concatenates batches with index offsets; ``batch.to(device)`` moves
every tensor (Lightning's batch transfer calls it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor

from simmf.maps.raster import local_rasters
from simmf.model.config import ModelConfig
from simmf.scene.frames import to_frame_vectors, world_to_agent, wrap_angle
from simmf.scene.scene import Scene
from simmf.scene.types import AgentType

EDGE_FEATURES: tuple[str, ...] = ("dx", "dy", "dvx", "dvy", "cos_dheading", "sin_dheading", "distance",
                                  "src_length", "src_width")


class BatchError(ValueError):
    """Bad input to the batch builder; the message names the field and the expectation."""


@dataclasses.dataclass
class CliqueBatch:
    """Model input for many cliques of many scenes (fields and shapes in the module docstring)."""

    hist: Tensor
    hist_mask: Tensor
    hist_len: Tensor
    fut: Tensor
    fut_mask: Tensor
    types: Tensor
    sizes: Tensor
    pos0: Tensor
    heading0: Tensor
    maps: Tensor
    map_present: Tensor
    agent_item: Tensor
    agent_clique: Tensor
    agent_slot: Tensor
    scene_agent: Tensor
    members: Tensor
    clique_item: Tensor
    clique_label: Tensor
    edge_dst: Tensor
    edge_src: Tensor
    edge_src_type: Tensor
    edge_hist: Tensor
    edge_mask: Tensor
    edge_len: Tensor
    attn_dst: Tensor
    attn_src: Tensor
    anchor: Tensor
    item_t: Tensor
    item_source: Tensor
    agent_ids: list[str]
    scene_ids: list[str]
    dt: float

    # ------------------------------------------------------------------ sizes
    @property
    def num_agents(self) -> int:
        return int(self.hist.shape[0])

    @property
    def num_cliques(self) -> int:
        return int(self.members.shape[0])

    @property
    def num_items(self) -> int:
        return int(self.anchor.shape[0])

    @property
    def target_index(self) -> Tensor:
        """Batch indices ``[A_t]`` of the predicted agents, in batch order."""
        return torch.nonzero(self.agent_clique >= 0).reshape(-1)

    @property
    def device(self) -> torch.device:
        return self.hist.device

    def to(self, device: torch.device | str, non_blocking: bool = False) -> CliqueBatch:
        """A copy with every tensor on ``device`` (float64 ``anchor`` included)."""
        changes = {
            f.name: getattr(self, f.name).to(device, non_blocking=non_blocking)
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), Tensor)
        }
        return dataclasses.replace(self, **changes)

    def pin_memory(self) -> CliqueBatch:
        changes = {
            f.name: getattr(self, f.name).pin_memory()
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), Tensor)
        }
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        return (
            f"CliqueBatch(items={self.num_items}, cliques={self.num_cliques}, agents={self.num_agents} "
            f"(targets {int((self.agent_clique >= 0).sum())}), edges={int(self.edge_dst.numel())}, "
            f"attention pairs={int(self.attn_dst.numel())}, H={self.hist.shape[1]}, T={self.fut.shape[1]})"
        )


# --------------------------------------------------------------------------------------------- helpers
def _trailing_run(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Length of the run of True ending at the last column, per row of ``mask [R, H]``."""
    if mask.shape[1] == 0:
        return np.zeros(mask.shape[0], dtype=np.int64)
    rev = mask[:, ::-1]
    first_false = np.where(rev.all(axis=1), mask.shape[1], np.argmin(rev, axis=1))
    return first_false.astype(np.int64)


def _suffix_mask(length: NDArray[np.int64], h: int) -> NDArray[np.bool_]:
    return np.arange(h)[None, :] >= (h - length)[:, None]


def _window(scene: Scene, idx: NDArray[np.int64], frames: NDArray[np.int64]) -> tuple[
        NDArray[np.float64], NDArray[np.bool_]]:
    """States ``[R, F, 5]`` (float64, NaN-free: zeros where invalid) and validity ``[R, F]`` of agents
    ``idx`` at scene frames ``frames`` (frames outside the scene are invalid)."""
    inside = (frames >= 0) & (frames < scene.num_timesteps)
    fr = np.clip(frames, 0, scene.num_timesteps - 1)
    st = scene.states[idx][:, fr].astype(np.float64)
    va = scene.valid[idx][:, fr] & inside[None, :]
    st = np.where(va[..., None], st, 0.0)
    return st, va


def _to_frame(st: NDArray[np.float64], origin: NDArray[np.float64], heading: NDArray[np.float64]) -> NDArray[
        np.float64]:
    """States ``[R, F, 5]`` (x, y, heading, vx, vy; world) into the frames of ``origin [R, 2]``,
    ``heading [R]``."""
    h = heading[:, None]
    return np.concatenate([world_to_agent(st[..., :2], origin, heading), wrap_angle(st[..., 2:3] - h[..., None]),
                           to_frame_vectors(st[..., 3:5], h)], axis=-1)


Item = tuple[Scene, int, ArrayLike] | tuple[Scene, int, ArrayLike, Sequence[int] | None]


# --------------------------------------------------------------------------------------------- builder
def _check_item(scene: Scene, t: int, clique_ids: ArrayLike, config: ModelConfig,
                target_cliques: Sequence[int] | None) -> tuple[int, NDArray[np.int64], NDArray[np.int64]]:
    """``(t, labels [N], target labels)`` of one item after checking it against the scene and the model."""
    where = f"scene {scene.scene_id!r}"
    if not 0 <= int(t) < scene.num_timesteps:
        raise BatchError(f"{where}: field 't' = {t} outside [0, {scene.num_timesteps})")
    t = int(t)
    labels = np.asarray(clique_ids)
    if labels.shape != (scene.num_agents,):
        raise BatchError(f"{where}: field 'clique_ids' must have shape [{scene.num_agents}], got {list(labels.shape)}")
    if labels.size and not np.issubdtype(labels.dtype, np.integer):
        raise BatchError(f"{where}: field 'clique_ids' must be integers, got dtype {labels.dtype}")
    labels = labels.astype(np.int64)
    valid_t = scene.valid[:, t]
    bad = (labels >= 0) & ~valid_t
    if bad.any():
        raise BatchError(
            f"{where}: field 'clique_ids' labels agent {scene.agent_ids[np.flatnonzero(bad)[0]]!r} "
            f"at t={t} where it is not valid (expected -1 for agents invalid at t)"
        )
    known = set(config.type_codes)
    present = {int(x) for x in np.unique(scene.types[valid_t])}
    if not present <= known:
        names = sorted(AgentType(c).name for c in present - known)
        raise BatchError(f"{where}: agent types {names} at t={t} are not in the model's agent_types "
                         f"{list(config.agent_types)}")
    if abs(scene.dt - config.time.dt) > 1e-6 * max(1.0, config.time.dt):
        raise BatchError(f"{where}: field 'dt' = {scene.dt} s does not match the model's time.dt = {config.time.dt} s")
    all_labels = np.unique(labels[labels >= 0])
    if target_cliques is None:
        return t, labels, all_labels
    tgt_labels = np.unique(np.asarray(list(target_cliques), dtype=np.int64))
    missing = np.setdiff1d(tgt_labels, all_labels)
    if missing.size:
        raise BatchError(f"{where}: field 'target_cliques' names labels {missing.tolist()} absent at t={t}")
    return t, labels, tgt_labels


def _select_agents(scene: Scene, t: int, labels: NDArray[np.int64], tgt_labels: NDArray[np.int64],
                   config: ModelConfig) -> tuple[NDArray[np.int64], int, NDArray[np.float64]]:
    """``(agents, number of targets, world positions at t [N, 2])``: targets grouped by clique (scene order
    inside), then the context agents within the attention radius of a target."""
    valid_t = scene.valid[:, t]
    is_tgt = np.isin(labels, tgt_labels) & (labels >= 0)
    tgt = np.flatnonzero(is_tgt)
    tgt = tgt[np.lexsort((tgt, labels[tgt]))]
    pos_t = scene.states[:, t, :2].astype(np.float64)
    if config.attention.enabled and tgt.size:
        cand = np.flatnonzero(valid_t & ~is_tgt)
        if cand.size:
            d = np.linalg.norm(pos_t[cand, None, :] - pos_t[None, tgt, :], axis=-1)
            ctx = cand[(d < config.attention.radius_m).any(axis=1)]
        else:
            ctx = cand
    else:
        ctx = np.zeros(0, dtype=np.int64)
    return np.concatenate([tgt, ctx]).astype(np.int64), int(tgt.size), pos_t


def _clique_layout(labels: NDArray[np.int64], tgt: NDArray[np.int64], tgt_labels: NDArray[np.int64],
                   na: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """``(clique labels [C], members [C, n_max], agent_clique [A], agent_slot [A])`` of the targets ``tgt``
    (the first batch agents, grouped by clique)."""
    clab = tgt_labels if tgt.size else np.zeros(0, dtype=np.int64)
    sizes_c = np.array([(labels[tgt] == c).sum() for c in clab], dtype=np.int64)
    nmax = int(sizes_c.max()) if sizes_c.size else 1
    members = np.full((clab.size, nmax), -1, dtype=np.int64)
    agent_clique = np.full(na, -1, dtype=np.int64)
    agent_slot = np.full(na, -1, dtype=np.int64)
    start = 0
    for ci, sz in enumerate(sizes_c.tolist()):
        members[ci, :sz] = np.arange(start, start + sz)
        agent_clique[start:start + sz] = ci
        agent_slot[start:start + sz] = np.arange(sz)
        start += sz
    return clab, members, agent_clique, agent_slot


@dataclasses.dataclass
class _Edges:
    dst: NDArray[np.int64]  # [E] batch index
    src: NDArray[np.int64]  # [E] batch index, -1 outside the batch
    src_scene: NDArray[np.int64]  # [E] scene index
    hist: NDArray[np.float64]  # [E, H, F]
    mask: NDArray[np.bool_]  # [E, H]
    length: NDArray[np.int64]  # [E]


def _edges(scene: Scene, labels: NDArray[np.int64], agents: NDArray[np.int64], st: NDArray[np.float64],
           va: NDArray[np.bool_], hist_frames: NDArray[np.int64], world_axes: NDArray[np.bool_]) -> _Edges:
    """Every ordered pair of clique mates (same label) with ``dst`` in the batch, with the history of ``src``
    relative to ``dst`` in ``dst``'s frame (``st`` / ``va``: the batch agents' world history window; the axes of
    ``dst``'s heading at each step, or the world's where ``world_axes [A]`` is set)."""
    h = hist_frames.size
    na = agents.size
    batch_of = np.full(scene.num_agents, -1, dtype=np.int64)
    batch_of[agents] = np.arange(na)
    dst_l: list[NDArray[np.int64]] = []
    src_l: list[NDArray[np.int64]] = []
    agent_labels = labels[agents]
    for lab in np.unique(agent_labels[agent_labels >= 0]).tolist():
        mates = np.flatnonzero(labels == lab)  # scene indices (all valid at t)
        in_b = batch_of[mates]
        for bi in in_b[in_b >= 0].tolist():
            others = mates[mates != agents[bi]]
            dst_l.append(np.full(others.size, bi, dtype=np.int64))
            src_l.append(others)
    if dst_l:
        e_dst = np.concatenate(dst_l)
        e_src_scene = np.concatenate(src_l)
    else:
        e_dst = np.zeros(0, dtype=np.int64)
        e_src_scene = np.zeros(0, dtype=np.int64)
    ne = e_dst.size
    e_src = batch_of[e_src_scene] if ne else np.zeros(0, dtype=np.int64)
    edge_hist = np.zeros((ne, h, len(EDGE_FEATURES)), dtype=np.float64)
    edge_len = np.zeros(ne, dtype=np.int64)
    if ne:
        sd, vd = st[e_dst], va[e_dst]
        ss, vs = _window(scene, e_src_scene, hist_frames)
        both = vd & vs
        edge_len = _trailing_run(both)
        emask = _suffix_mask(edge_len, h)
        axes = np.where(world_axes[e_dst][:, None], 0.0, sd[..., 2])
        r = to_frame_vectors(ss[..., :2] - sd[..., :2], axes)
        dv = to_frame_vectors(ss[..., 3:5] - sd[..., 3:5], axes)
        dth = ss[..., 2] - sd[..., 2]
        rx, ry = r[..., 0], r[..., 1]
        sz = scene.sizes[e_src_scene].astype(np.float64)
        feats = np.stack(
            [rx, ry, dv[..., 0], dv[..., 1], np.cos(dth), np.sin(dth), np.hypot(rx, ry),
             np.broadcast_to(sz[:, None, 0], rx.shape), np.broadcast_to(sz[:, None, 1], rx.shape)],
            axis=-1,
        )
        edge_hist = np.where(emask[..., None], feats, 0.0)
    else:
        emask = np.zeros((0, h), dtype=bool)
    return _Edges(e_dst, e_src.astype(np.int64), e_src_scene, edge_hist, emask, edge_len)


def _attention_pairs(origin: NDArray[np.float64], nt: int, config: ModelConfig) -> tuple[NDArray[np.int64],
                                                                                       NDArray[np.int64]]:
    """``(dst, src)``: target ``dst`` may attend to batch agent ``src != dst`` within the radius at ``t``."""
    if config.attention.enabled and nt:
        d = np.linalg.norm(origin[:nt, None, :] - origin[None, :, :], axis=-1)
        ok = d < config.attention.radius_m
        ok[np.arange(nt), np.arange(nt)] = False
        a_dst, a_src = np.nonzero(ok)
        return a_dst.astype(np.int64), a_src.astype(np.int64)
    empty = np.zeros(0, dtype=np.int64)
    return empty, empty


def _rasters(scene: Scene, agents: NDArray[np.int64], origin: NDArray[np.float64], head0: NDArray[np.float64],
             config: ModelConfig) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Local rasters ``[A, L, K, K]`` rotated to each agent's heading (per type spec) and which agents have one."""
    mcfg = config.map
    na = agents.size
    nch, k = len(mcfg.channels), config.raster_size
    maps = np.zeros((na, nch, k, k), dtype=np.uint8)
    map_present = np.zeros(na, dtype=bool)
    if mcfg.enabled and scene.map is not None and na:
        types_a = scene.types[agents]
        for name in mcfg.types:
            if name not in config.agent_types:
                continue
            sel = np.flatnonzero(types_a == int(AgentType.parse(name)))
            if sel.size == 0:
                continue
            spec = mcfg.rasters[name]
            maps[sel] = local_rasters(scene.map, origin[sel], head0[sel], spec.size_px, spec.resolution_m,
                                      spec.behind_m, mcfg.channels, mcfg.lane_half_width_m, mcfg.line_width_m)
            map_present[sel] = True
    return maps, map_present


def _build_one(
    scene: Scene,
    t: int,
    clique_ids: ArrayLike,
    config: ModelConfig,
    target_cliques: Sequence[int] | None,
    item_source: int,
) -> CliqueBatch:
    t, labels, tgt_labels = _check_item(scene, t, clique_ids, config, target_cliques)
    agents, nt, pos_t = _select_agents(scene, t, labels, tgt_labels, config)
    na = agents.size
    h, horizon = config.time.history_frames, config.time.horizon_steps
    origin = pos_t[agents]
    # ScePT's PED_rel_state (encoder.pedestrian_world_axes): pedestrians' frames translated, not rotated
    world_axes = (scene.types[agents] == AgentType.PEDESTRIAN) & config.encoder.pedestrian_world_axes
    head0 = np.where(world_axes, 0.0, scene.states[agents, t, 2].astype(np.float64))
    anchor = origin[:nt].mean(axis=0) if nt else (origin.mean(axis=0) if na else np.zeros(2))

    # node histories / futures in each agent's frame at t
    hist_frames = np.arange(t - h + 1, t + 1)
    st, va = _window(scene, agents, hist_frames)
    hist_len = _trailing_run(va)
    hmask = _suffix_mask(hist_len, h)
    hist = np.where(hmask[..., None], _to_frame(st, origin, head0), 0.0)
    fst, fva = _window(scene, agents, np.arange(t + 1, t + 1 + horizon))
    fut = np.where(fva[..., None], _to_frame(fst, origin, head0), 0.0)

    clab, members, agent_clique, agent_slot = _clique_layout(labels, agents[:nt], tgt_labels, na)
    e = _edges(scene, labels, agents, st, va, hist_frames, world_axes)
    a_dst, a_src = _attention_pairs(origin, nt, config)
    maps, map_present = _rasters(scene, agents, origin, head0, config)

    f32 = torch.float32
    return CliqueBatch(
        hist=torch.as_tensor(hist, dtype=f32),
        hist_mask=torch.as_tensor(hmask),
        hist_len=torch.as_tensor(hist_len),
        fut=torch.as_tensor(fut, dtype=f32),
        fut_mask=torch.as_tensor(fva),
        types=torch.as_tensor(scene.types[agents].astype(np.int64)),
        sizes=torch.as_tensor(scene.sizes[agents], dtype=f32),
        pos0=torch.as_tensor(origin - anchor[None, :], dtype=f32),
        heading0=torch.as_tensor(head0, dtype=f32),
        maps=torch.as_tensor(maps),
        map_present=torch.as_tensor(map_present),
        agent_item=torch.zeros(na, dtype=torch.int64),
        agent_clique=torch.as_tensor(agent_clique),
        agent_slot=torch.as_tensor(agent_slot),
        scene_agent=torch.as_tensor(agents),
        members=torch.as_tensor(members),
        clique_item=torch.zeros(clab.size, dtype=torch.int64),
        clique_label=torch.as_tensor(clab.astype(np.int64)),
        edge_dst=torch.as_tensor(e.dst),
        edge_src=torch.as_tensor(e.src),
        edge_src_type=torch.as_tensor(scene.types[e.src_scene].astype(np.int64)),
        edge_hist=torch.as_tensor(e.hist, dtype=f32),
        edge_mask=torch.as_tensor(e.mask),
        edge_len=torch.as_tensor(e.length),
        attn_dst=torch.as_tensor(a_dst),
        attn_src=torch.as_tensor(a_src),
        anchor=torch.as_tensor(anchor[None, :], dtype=torch.float64),
        item_t=torch.tensor([t], dtype=torch.int64),
        item_source=torch.tensor([item_source], dtype=torch.int64),
        agent_ids=[str(x) for x in scene.agent_ids[agents]],
        scene_ids=[scene.scene_id],
        dt=float(scene.dt),
    )


def build_clique_batch(
    scene: Scene | Sequence[Item],
    t: int | None = None,
    clique_ids: ArrayLike | None = None,
    config: ModelConfig | None = None,
    *,
    target_cliques: Sequence[int] | None = None,
) -> CliqueBatch:
    """Build a :class:`CliqueBatch` for ``scene`` at timestep ``t`` with labels ``clique_ids [N]``.

    ``scene`` may instead be a list of items ``(scene, t, clique_ids)`` or
    ``(scene, t, clique_ids, target_cliques)``: they are built one by one and collated.
    ``target_cliques`` restricts the predicted cliques to those labels (default: every label >= 0);
    the other agents then serve as context. ``config`` supplies the time base, rasters and radius.
    """
    if config is None:
        raise BatchError("field 'config': a ModelConfig is required")
    if isinstance(scene, Scene):
        if t is None or clique_ids is None:
            raise BatchError("fields 't' and 'clique_ids' are required when building from one scene")
        return _build_one(scene, t, clique_ids, config, target_cliques, 0)
    if t is not None or clique_ids is not None:
        raise BatchError("fields 't' and 'clique_ids' must be omitted when passing a list of items")
    parts = []
    for i, item in enumerate(scene):
        if not isinstance(item, tuple) or len(item) not in (3, 4) or not isinstance(item[0], Scene):
            raise BatchError(f"item {i}: expected (scene, t, clique_ids[, target_cliques]), got {type(item).__name__}")
        tc = item[3] if len(item) == 4 else target_cliques
        parts.append(_build_one(item[0], int(item[1]), item[2], config, tc, i))
    if not parts:
        raise BatchError("field 'items': at least one item is required")
    return collate_batches(parts)


def collate_batches(batches: Sequence[CliqueBatch]) -> CliqueBatch:
    """Concatenate batches into one, offsetting agent, clique and item indices (``-1`` kept)."""
    if not batches:
        raise BatchError("collate_batches: at least one batch is required")
    if len(batches) == 1:
        return batches[0]
    dts = {round(b.dt, 9) for b in batches}
    if len(dts) != 1:
        raise BatchError(f"collate_batches: field 'dt' differs between batches: {sorted(dts)}")
    nmax = max(int(b.members.shape[1]) for b in batches)
    a_off = c_off = i_off = 0
    out: dict[str, list[Any]] = {f.name: [] for f in dataclasses.fields(CliqueBatch)}

    def shift(x: Tensor, off: int) -> Tensor:
        return torch.where(x >= 0, x + off, x)

    for b in batches:
        for f in dataclasses.fields(CliqueBatch):
            v = getattr(b, f.name)
            if f.name in ("members",):
                pad = torch.full((v.shape[0], nmax - v.shape[1]), -1, dtype=v.dtype, device=v.device)
                v = shift(torch.cat([v, pad], dim=1), a_off)
            elif f.name in ("edge_dst", "edge_src", "attn_dst", "attn_src"):
                v = shift(v, a_off)
            elif f.name in ("agent_clique",):
                v = shift(v, c_off)
            elif f.name in ("agent_item", "clique_item"):
                v = v + i_off
            out[f.name].append(v)
        a_off += b.num_agents
        c_off += b.num_cliques
        i_off += b.num_items
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(CliqueBatch):
        vals = out[f.name]
        if f.name == "dt":
            kwargs[f.name] = batches[0].dt
        elif isinstance(vals[0], list):
            kwargs[f.name] = [x for v in vals for x in v]
        else:
            kwargs[f.name] = torch.cat(vals, dim=0)
    return CliqueBatch(**kwargs)
