# Ablation "w/o T": one discrete latent per agent for the whole horizon (no temporal latents).
base: simmf
name: wo_T
latent:
  temporal: false
