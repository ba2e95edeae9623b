# INTERACTION (drone recordings, vehicles + pedestrians/bicycles) at 2 Hz: 1 s observed (3 frames
# including the current one, the INTERACTION challenge's history) and 3 s predicted (6 steps).
# Split by location (test location never seen in training): see simmf.sources.interaction.
name: simmf
model: simmf
model_overrides:
  # Our loss for every variant (winner-takes-all 0.8, a small KL: against latent mode collapse), not ScePT's
  # nuScenes schedule; on INTERACTION the scept variant under ScePT's settings is within noise of this
  # (results/diagnostics/interaction_scept_nusc_config.json, the README's INTERACTION section).
  loss: {wta_weight: 0.8, kl: {kind: sigmoid, start: 0.005, end: 0.05, center: 500.0, width: 150.0}}
  time: {dt: 0.5, history_frames: 3, horizon_steps: 6}
cliques: simmf
data:
  train_split: train
  val_split: val
  sample_stride: 1
  batch_size: 8
  num_workers: 0
  max_val_samples: 64
optim:
  lr: 0.003
  lr_decay_per_epoch: 0.9
trainer:
  max_epochs: 20
  max_steps: 1000     # the same number of optimisation steps for every variant (no wall-clock cap)
  seed: 0
out_dir: runs/benchmark/interaction/train
