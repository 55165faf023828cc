defaults:
  - sac_gru_paper_exact
