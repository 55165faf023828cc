# profile=paper: the paper's tuning budget (hours on 2 cores).
tune:
  evaluations: 300
  episodes_per_evaluation: 5
  episode_s: 90.0
