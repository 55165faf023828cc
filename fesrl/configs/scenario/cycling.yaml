# FES cycling: 18-muscle legs on a frictionless crank; 6 channels (rect_fem, glut_max, hamstrings; right, left).
name: cycling
env:
  fatigue: riener
  control_period_s: 0.05     # 20 Hz: 15 deg of crank per step at 50 RPM
  episode_s: 90.0
  error_scale: 2.0           # RPM of cadence error that cost one reward unit
  stimulation_change_weight: 2.0  # reward cost on mean|a[t]-a[t-1]|; 0 is the paper's reward (the env's default)
test_trajectories: [cadence_steps]
