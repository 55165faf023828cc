# PID baseline, gains tuned by CMA-ES (`fesrl tune controller=pid scenario=<name>`).
# vertical/horizontal: PID on angle error (deg); horizontal splits the signed output, + biceps, - triceps.
# cycling: PID on cadence error (RPM) times the crank-angle muscle-selection pattern (de Sousa et al. 2016).
name: pid
gains: null                 # a pid_gains.yaml written by `fesrl tune`; null: the shipped default_gains below
derivative_filter_s: 0.1    # low-pass on the measurement that the derivative acts on, s
default_gains:              # PLACEHOLDER_GAINS
  vertical: {kp: 0.01, ki: 0.05, kd: 0.002}
  horizontal: {kp: 0.01, ki: 0.05, kd: 0.002}
  cycling: {kp: 0.02, ki: 0.01, kd: 0.0}
tune:
  evaluations: 40           # CMA-ES candidate evaluations (profile=paper: 300)
  episodes_per_evaluation: 2
  episode_s: 90.0
  sigma0: 1.0               # initial step in log10-gain space
  workers: 2                # parallel evaluation processes
  log10_gain_bounds: {low: -6.0, high: 1.0}
