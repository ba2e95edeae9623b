# The README demo: the same fixed schedule (max_steps) for every variant, sized so that generate +
# two trainings + evaluation fit in ~10 minutes on a 2-core CPU. max_time_s is only a guard: if it
# stops a run early the report's training table shows the steps each variant got.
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
  max_steps: 250
  max_time_s: 300
  seed: 0
out_dir: runs/demo/train/simmf
