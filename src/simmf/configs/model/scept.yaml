# ScePT-like baseline: no global attention, one latent per horizon, map encoding for vehicles only.
# Pair it with the clique former's distance-only preset "scept". ScePT's defects are not reproduced
# (all layers registered, maps rotated by -heading in radians, attention padding masked).
base: simmf
name: scept
attention:
  enabled: false
latent:
  temporal: false
map:
  types: [VEHICLE]
