# Elbow in the horizontal plane, gravity compensated; 2 channels: biceps group, triceps group.
name: horizontal
env:
  control_period_s: 0.1
  episode_s: 90.0
  error_scale: 2.0
  stimulation_change_weight: 2.0  # reward cost on mean|a[t]-a[t-1]|; 0 is the paper's reward (the env's default)
test_trajectories: [horizontal_6min]
