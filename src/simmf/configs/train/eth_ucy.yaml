# ETH/UCY leave-one-out (pedestrians only, no map): dt 0.4 s, 8 observed / 12 predicted frames.
name: simmf
model: simmf
model_overrides:
  agent_types: [PEDESTRIAN]
  time: {dt: 0.4, history_frames: 8, horizon_steps: 12}
  map: {enabled: false, types: []}
  latent: {step_s: 1.6}
  # Against the collapse of the latents onto one mode (KL -> ~0.003 nats with the default schedule):
  # mostly winner-takes-all matching and a KL weight capped at 0.05. On zara1 with 4 min of training
  # this moved simmf from 0.33/0.67 to 0.30/0.55 (README, "Results on real data").
  loss: {wta_weight: 0.8, kl: {kind: sigmoid, start: 0.005, end: 0.05, center: 500.0, width: 150.0}}
cliques: scept
clique_overrides: {}
data:
  train_split: train
  val_split: val
  sample_stride: 1
  batch_size: 8
  num_workers: 1
  max_val_samples: 64
optim:
  lr: 0.003
  lr_decay_per_epoch: 0.9
trainer:
  max_epochs: 20
  max_time_s: 300
  seed: 0
out_dir: runs/eth_ucy/train
