# @package _global_
# The paper's full settings: long tuning/training budgets (hours on 2 cores).
profile_name: paper
controller:
  tune:
    evaluations: 300
    episodes_per_evaluation: 5
    episode_s: 90.0
  train:
    episodes: 200
