# @package _global_
# The paper's agent and reward as printed (Wannawas et al.), on the quick profile's budgets, to set beside the
# defaults (README "Paper claims"): no stimulation-change cost, hindsight copies on, the policy sees the GRU state and
# the target only, no muscle-window mask; the cycling PID with de Sousa et al.'s (2016) published gains
# (Kp = 1.0 /(rad/s), Ki = 0.45 /rad, Kd = 0: docs/reference/cycling.md), in RPM (1 RPM = 0.10472 rad/s).
# Kept from the defaults: the training budget and gru_episodes_per_epoch (a compute cap, not an agent feature).
profile_name: paper_exact
scenario:
  env:
    stimulation_change_weight: 0.0
controller:
  agent:
    her: true
    observation_input: false
    error_input: false
    action_pattern: null
  default_gains:
    cycling: {kp: 0.10472, ki: 0.047124, kd: 0.0}
