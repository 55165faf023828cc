# FES cycling: 18-muscle legs on a crank with a trainer load; 6 channels (rect_fem, glut_max, hamstrings; right, left).
name: cycling
env:
  control_period_s: 0.05     # 20 Hz: 15 deg of crank per step at 50 RPM
  episode_s: 90.0
  crank_load_nm_s_rad: 0.5   # viscous trainer load (about 2 N m at 40 RPM): the paper's crank is frictionless, but
                             # unloaded the cadence runs away, so intensity could not set it (docs/notes.md)
  error_scale: 2.0           # RPM of cadence error that cost one reward unit
  stimulation_change_weight: 2.0  # reward cost on mean|a[t]-a[t-1]|; 0 is the paper's reward (the env's default)
test_trajectories: [cadence_steps]
agent:                       # SAC settings this scenario needs (controller.agent.* reads them; the CLI still wins)
  action_pattern: null       # the policy learns its own muscle selection (the paper's claim); cycling_selection masks
                             # it with the PID's crank-angle windows (the PID's prior knowledge, an option)
  her: false                 # one-step hindsight copies always "reach" their target for free: they biased the
                             # policy to under-stimulate (docs/notes.md)
  observation_input: true    # the policy sees the crank angle and cadence, not only the GRU state
  error_input: true          # cadence error at the reward's gain
  gru_episodes_per_epoch: 16 # GRU work per learning phase stays flat as the buffer grows (docs/notes.md)
