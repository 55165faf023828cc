# The SAC settings cycling needs (ours, on top of the paper's agent; the CLI still wins).
agent:
  her: false                 # one-step hindsight copies always "reach" their target for free: they biased the
                             # policy to under-stimulate (docs/notes.md)
  observation_input: true    # the policy sees the crank angle and cadence, not only the GRU state
  error_input: true          # cadence error at the reward's gain
  gru_episodes_per_epoch: 16 # GRU work per learning phase stays flat as the buffer grows (docs/notes.md)
  # action_pattern stays null: the policy learns its own muscle selection (the paper's claim);
  # controller.agent.action_pattern=cycling_selection masks it with the PID's crank-angle windows
