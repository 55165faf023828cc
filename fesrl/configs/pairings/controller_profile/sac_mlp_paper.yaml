defaults:
  - sac_gru_paper
