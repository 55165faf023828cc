# Elbow in the sagittal plane, gravity on; 1 channel on the biceps group (BIClong, BICshort, BRA).
name: vertical
env:
  control_period_s: 0.1      # 10 Hz (activation time constant 0.26 s)
  episode_s: 90.0            # random training episodes (the paper's 90 s)
  error_scale: 2.0           # deg of tracking error that cost one reward unit
  stimulation_change_weight: 2.0  # reward cost on mean|a[t]-a[t-1]|; 0 is the paper's reward (the env's default)
test_trajectories: [ramp, square_70_20]
