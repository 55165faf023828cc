# Elbow in the horizontal plane, gravity compensated; 2 channels: biceps group, triceps group.
name: horizontal
env:
  fatigue: riener
  control_period_s: 0.1
  episode_s: 90.0
  error_scale: 2.0
test_trajectories: [horizontal_6min]
