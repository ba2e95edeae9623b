# Ablation "w/o A": no multi-head attention global encoding (local features only).
base: simmf
name: wo_A
attention:
  enabled: false
