# Elbow in the horizontal plane, gravity compensated; 2 channels: biceps group, triceps group.
# scenario.env's other settings and their defaults: fesrl.config_schema.EnvConfig.
defaults:
  - /schema/scenario@_here_: base
  - _self_
name: horizontal
env:
  control_period_s: 0.1
test_trajectories: [horizontal_6min]
