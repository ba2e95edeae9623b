# Full-size training on the synthetic world (`simmf generate --out data/synthetic --scenes 1000`).
name: simmf
model: simmf
cliques: simmf
data:
  root: data/synthetic
  sample_stride: 2
  batch_size: 8
  num_workers: 1
  max_val_samples: 128
optim:
  lr: 0.003
  lr_decay_per_epoch: 0.9
trainer:
  max_epochs: 20
  seed: 0
out_dir: runs/train/simmf
