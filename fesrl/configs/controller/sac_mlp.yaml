# Ablation: the same SAC without the GRU (the policy sees the normalised raw observation).
defaults:
  - sac_gru
  - _self_
name: sac_mlp
agent:
  use_gru: false
