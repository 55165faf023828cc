# profile=paper_exact: the paper's agent as printed: hindsight copies on, the policy sees the GRU state and the
# target only, no muscle-window mask (gru_episodes_per_epoch, a compute cap, is kept).
agent:
  her: true
  observation_input: false
  error_input: false
  action_pattern: null
