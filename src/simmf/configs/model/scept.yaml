# ScePT (Chen et al., CVPR 2022) in this code base: its nuScenes configuration (config/clique_nusc_config.json
# of NVlabs/ScePT), mapped onto our shared model. Pair it with the clique former's distance-only preset
# "scept" (ScePT's adj_radius, max clique size 4). ETH/UCY's train preset switches to ScePT's pedestrian
# configuration (K = 6, cliques of 5, ...). What we keep different on purpose is listed in the README's
# model section ("ScePT component -> our switch"). ScePT's defects are not reproduced (all layers
# registered, maps rotated by -heading, attention padding masked).
name: scept
attention:
  enabled: false          # no global attention (SIMMF's A)
latent:
  temporal: false         # one latent per agent for the whole horizon (SIMMF's T)
  num_categories: 4
  potential_hidden: [64, 64]
  train_modes: 10         # max_greedy_sample, ranked by the prior, Hamming-diverse
  train_random_modes: 10  # max_random_sample
  train_rank: prior
  kl_direction: p_q       # KL(p || q), summed over the cliques of a batch
  kl_reduction: sum
map:
  types: [VEHICLE]        # ScePT's nuScenes config encodes maps for vehicles only
encoder:
  position_scale_m: 1.0   # SI inputs, as ScePT (no standardisation)
  velocity_scale_mps: 1.0
  dropout: 0.25
policy:
  guide: true             # guide GRU(128) -> z-dependent reference waypoints
  guide_hidden: 128
  z_to_head: true         # the action MLP takes z
  mlp_hidden: [128, 64]
loss:
  matching: cvar
  matching_norm: frobenius
  cvar_gamma: {kind: sigmoid, start: 0.2, end: 0.9, center: 3000.0, width: 1000.0}
  cvar_argmax_from: 0.7
  cvar_scope: agent       # each agent re-weights the joint modes by its own loss (calc_traj_matching)
  reference: {kind: exponential, start: 0.3, end: 0.2, rate: 0.997}
  tracking_weight: 1.0
  wta_weight: 0.0
  kl: {kind: sigmoid, start: 1.0, end: 100.0, center: 400.0, width: 100.0}
  collision: {kind: constant, start: 0.0, end: 0.0}   # ScePT's nuScenes collision weight is 0
  collision_alpha: 5.0
