defaults:
  - sac_gru_cycling
