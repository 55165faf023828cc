# Elbow in the sagittal plane, gravity on; 1 channel on the biceps group (BIClong, BICshort, BRA).
# scenario.env's other settings and their defaults: fesrl.config_schema.EnvConfig.
defaults:
  - /schema/scenario@_here_: base
  - _self_
name: vertical
env:
  control_period_s: 0.1      # 10 Hz (activation time constant 0.26 s)
test_trajectories: [ramp, square_70_20]
