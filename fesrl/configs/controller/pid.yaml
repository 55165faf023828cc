# PID baseline, gains tuned by CMA-ES (`fesrl tune controller=pid scenario=<name>`).
# vertical/horizontal: PID on angle error (deg); horizontal splits the signed output, + biceps, - triceps.
# cycling: PID on cadence error (RPM) times the crank-angle muscle-selection pattern (de Sousa et al. 2016).
name: pid
gains: null                 # a pid_gains.yaml written by `fesrl tune`; null: the shipped default_gains below
derivative_filter_s: null   # low-pass (s) on the measurement the derivative acts on; null: scenario default (arm 0, cycling 0.1)
# Starting gains, hand-set (NOT yet CMA-ES tuned: shipping tuned gains is open work). The arm's hold a constant
# 60 deg vertical target within 0.2 deg RMSE after 10 s (tests/integration/test_pid_tuning.py).
default_gains:
  vertical: {kp: 0.003, ki: 0.015, kd: 0.001}
  horizontal: {kp: 0.003, ki: 0.015, kd: 0.001}
  cycling: {kp: 0.02, ki: 0.01, kd: 0.0}
tune:
  evaluations: 40           # CMA-ES candidate evaluations (profile=paper: 300)
  episodes_per_evaluation: 2
  episode_s: 90.0
  sigma0: 1.0               # initial step in log10-gain space
  workers: 2                # parallel evaluation processes
  log10_gain_bounds: {low: -6.0, high: 1.0}
