# ETH/UCY leave-one-out (pedestrians only, no map): dt 0.4 s, 8 observed / 12 predicted frames, with
# ScePT's pedestrian configuration (config/clique_ped_config.json of NVlabs/ScePT) for every variant:
# K = 6, cliques of up to 5 within 4 m over a 13-step propagation, 5 + 5 training modes, its policy wiring
# (obs LSTM without the history encoding, guide started from [x, z]), CVaR level
# 0.05 -> 0.5, KL weight 0 -> 100, reference weight 1 -> 0.1, its tracking term from the last decoded mode,
# its translation-only pedestrian frame, no collision term (ScePT's is inert, below),
# Adam 1.5e-3 decayed 0.9999 per iteration, gradient values clipped at 1, batches of 256 cliques.
# The budget is a number of optimisation steps (never a wall-clock cap): ScePT's 7 epochs of
# 1,274 iterations on this machine type.
name: simmf
model: simmf
model_overrides:
  agent_types: [PEDESTRIAN]
  time: {dt: 0.4, history_frames: 8, horizon_steps: 12}
  map: {enabled: false, types: []}
  # ScePT's PED_rel_state: pedestrian frames are translated to the agent, not turned to its heading (world axes).
  # On zara1 this is worth 11-15 % at best of 5 and 20 (zara2, the same street and camera, is in its training set)
  encoder: {node_hidden: 32, edge_hidden: 32, future_hidden: 32, pedestrian_world_axes: true}
  latent:
    num_categories: 6
    max_enumeration: 7776   # 6^5: every clique of up to 5 enumerated exactly, as ScePT
    train_modes: 5
    train_random_modes: 5
    step_s: 1.6             # simmf: 3 latent steps over the 4.8 s horizon
  # ScePT's pedestrian obs-LSTM width, and its policy wiring: the obs LSTM reads no history encoding and starts
  # from the current state (the history reaches the rollout through the guide's waypoints), the guide starts
  # from [x, z] (see the README's calibration section)
  policy: {hidden: 32, static_context: false, guide_h0_latent: true}
  loss:
    cvar_gamma: {kind: sigmoid, start: 0.05, end: 0.5, center: 1500.0, width: 500.0}   # gamma_crossover 1500 / divisor 3
    reference: {kind: exponential, start: 1.0, end: 0.1, rate: 0.997}
    kl: {kind: sigmoid, start: 0.0, end: 100.0, center: 400.0, width: 100.0}
    # ScePT's config asks for a collision weight 1 -> 2 (col_crossover 200 / divisor 4), but its PED_PED_collision
    # takes the distance as the norm over every edge of the batch at once (torch.linalg.norm without dim), so
    # sigmoid(3 (0.5 - that norm)) is ~0 whenever a batch holds more than a few pairs: as it runs, the term is off
    collision: {kind: constant, start: 0.0, end: 0.0}
    collision_alpha: 3.0
    # ScePT's tracking term as its decoder computes it: from the last decoded mode only, per type the norm of the
    # rollout-minus-guide positions over the batch's agents divided by their number (3 seeds at the full budget:
    # better best of 1 on zara1 and best of 20 on eth beyond the spread, within noise elsewhere)
    tracking_form: scept
cliques: scept
clique_overrides:
  horizon_steps: 13
  max_clique_size: 5
  # ScePT's recursive Louvain split as it runs (python-louvain 0.16): resolution max(R / d) of the component,
  # uncapped, breaks crowded components into mostly single agents (zara1 training: 47,621 cliques of mean
  # size 1.13 against ScePT's 46,503 / 1.13; see simmf.cliques.partition)
  split_method: scept
  alpha_cap: 1000000.0
  distance_radius: {VV: 20.0, VP: 5.0, VC: 10.0, PP: 4.0, PC: 4.0, CC: 5.0}   # ScePT peds: PP 4 m
  max_neighbours: null   # every pair within reach, as ScePT's adjacency (and the recorded calibration runs)
data:
  train_split: train
  val_split: val
  sample_stride: 1
  batch_size: 8
  cliques_per_batch: 256
  keep_built_samples: true
  num_workers: 1
  max_val_samples: 64
optim:
  lr: 0.0015
  lr_decay_per_epoch: 1.0
  lr_decay_per_step: 0.9999
  grad_clip_norm: null
  grad_clip_value: 1.0
trainer:
  max_epochs: 1000
  max_steps: 1274
  checkpoint_every_n_steps: 100
  keep_every_n_steps: 250   # checkpoints/step-<N>.ckpt for the learning curve
  seed: 0
out_dir: runs/eth_ucy/train
