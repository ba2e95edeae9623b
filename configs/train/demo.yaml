# The README demo: a short CPU budget per model so that generate + 2 trainings + evaluation fit in
# ~10 minutes on a 2-core machine. Time-limited: training stops after max_time_s with a checkpoint.
name: simmf
model: simmf
cliques: simmf
data:
  root: runs/demo/data
  sample_stride: 2
  batch_size: 8
  num_workers: 0
  max_val_samples: 32
optim:
  lr: 0.003
  lr_decay_per_epoch: 0.9
trainer:
  max_epochs: 30
  max_time_s: 150
  seed: 0
out_dir: runs/demo/train/simmf
