# nuScenes v1.0-mini (ScenarioNet conversion) at 2 Hz: 8 observed frames (3.5 s before the current
# one) and 8 predicted steps (4 s), as in the paper's Table 2. Trained on mini_train (one scene held
# out for checkpoint selection), tested on mini_val.
name: simmf
model: simmf
model_overrides:
  # Our loss for every variant (winner-takes-all 0.8, a small KL: against latent mode collapse), not ScePT's
  # nuScenes schedule; on INTERACTION the scept variant under ScePT's settings is within noise of this
  # (results/diagnostics/interaction_scept_nusc_config.json, the README's INTERACTION section).
  loss: {wta_weight: 0.8, kl: {kind: sigmoid, start: 0.005, end: 0.05, center: 500.0, width: 150.0}}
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
out_dir: runs/benchmark/nuscenes_mini/train
