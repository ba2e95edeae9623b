# ETH/UCY leave-one-out (pedestrians only, no map): dt 0.4 s, 8 observed / 12 predicted frames.
name: simmf
model: simmf
model_overrides:
  agent_types: [PEDESTRIAN]
  time: {dt: 0.4, history_frames: 8, horizon_steps: 12}
  map: {enabled: false, types: []}
  latent: {step_s: 1.6}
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
