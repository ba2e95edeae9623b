# SIMMF, all components on: global multi-head attention (A) and time-dependent latents (T).
# Every value below is the default of simmf.model.config.ModelConfig; presets for the ablations
# name this file as their base and change one switch.
name: simmf
agent_types: [VEHICLE, PEDESTRIAN, CYCLIST]
time:
  dt: 0.5              # s between frames (nuScenes 2 Hz; ETH/UCY: 0.4)
  history_frames: 8    # observed frames including the current one (3.5 s)
  horizon_steps: 8     # predicted steps (4 s; ETH/UCY: 12)
map:
  enabled: true
  types: [VEHICLE, PEDESTRIAN, CYCLIST]
  rasters:             # K x K px at resolution_m m/px, agent behind_m from the back edge
    VEHICLE: {size_px: 64, resolution_m: 0.5, behind_m: 8.0}
    PEDESTRIAN: {size_px: 64, resolution_m: 0.25, behind_m: 4.0}
    CYCLIST: {size_px: 64, resolution_m: 0.5, behind_m: 8.0}
  channels: [drivable, road_divider, lane_divider, crosswalk, walkway]
  lane_half_width_m: 1.75
  line_width_m: 0.5
encoder:
  node_hidden: 32
  edge_hidden: 32
  map_hidden: 32
  map_conv_channels: [16, 32, 32]
  future_hidden: 32
  dropout: 0.1
  position_scale_m: 10.0
  velocity_scale_mps: 5.0
attention:
  enabled: true
  radius_m: 30.0
  hidden: 32
  relative_values: true
latent:
  num_categories: 4
  temporal: true
  step_s: 1.0          # one latent per second of the horizon
  potential_hidden: [64]
  max_enumeration: 256 # K^n above this -> Gibbs sampling
  gibbs_chains: 64
  gibbs_sweeps: 8
  min_hamming: 2
  beam_width: 0        # 0: the number of requested modes
  train_modes: 8
  train_random_modes: 2
policy:
  hidden: 64
  interaction_hidden: 32
  mlp_hidden: [64]
  control_limits:      # unicycle: (|a| m/s^2, |yaw rate| rad/s); double integrator: (|ax|, |ay|) m/s^2
    VEHICLE: [5.0, 1.0]
    PEDESTRIAN: [5.0, 5.0]
    CYCLIST: [3.0, 1.5]
  dynamics:
    VEHICLE: unicycle
    PEDESTRIAN: double_integrator
    CYCLIST: unicycle
loss:
  trajectory_weight: 1.0
  wta_weight: 0.0      # 0..1: blend of posterior-weighted and winner-takes-all matching
  heading_weight: 0.0
  kl: {kind: sigmoid, start: 0.05, end: 1.0, center: 500.0, width: 150.0, rate: 0.999}
  collision: {kind: sigmoid, start: 0.0, end: 0.5, center: 1000.0, width: 300.0, rate: 0.999}
  collision_alpha: 5.0
  collision_margin_m: 0.0
