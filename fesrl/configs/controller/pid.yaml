# PID baseline, gains tuned by CMA-ES (`fesrl tune controller=pid scenario=<name>`).
# vertical/horizontal: PID on angle error (deg); horizontal splits the signed output, + biceps, - triceps.
# cycling: PID on cadence error (RPM) times the crank-angle muscle-selection pattern (de Sousa et al. 2016).
name: pid
gains: null                 # a pid_gains.yaml written by `fesrl tune`; null: the shipped default_gains below
derivative_filter_s: null   # low-pass (s) on the measurement the derivative acts on; null: scenario default (arm 0, cycling 0.1)
# Shipped gains: CMA-ES tuned with fatigue on (seed 0, 148 evaluations x 4 random 90 s episodes, half started rested),
# each produced by `fesrl run scenario=<name>` (the default tuning budget below; the search starts from fesrl.control.tuning.START_GAINS, not from these). Test RMSE of these gains: vertical ramp
# 0.51 deg, square_70_20 9.54 deg; horizontal_6min 2.07 deg; cadence_steps 5.76 RPM.
# Caveat: the vertical gains limit-cycle (+-8 deg) on a rested arm holding 70 deg (square_70_20), where the plant
# gain is 2-3x its fatigued value; mean-RMSE tuning on random trajectories does not see it often enough.
# Keep in sync with fesrl.control.pid.DEFAULT_GAINS (tests/unit/test_pid_defaults.py).
default_gains:
  vertical: {kp: 0.01005, ki: 0.04437, kd: 0.0009873}
  horizontal: {kp: 0.006622, ki: 0.0789, kd: 0.002614}
  cycling: {kp: 0.005086, ki: 0.04038, kd: 7.268e-06}
tune:
  evaluations: 150          # CMA-ES candidate evaluations (profile=paper: 300)
  episodes_per_evaluation: 4
  episode_s: 90.0
  sigma0: 1.0               # initial step in log10-gain space
  workers: 2                # parallel evaluation processes
  log10_gain_bounds: {low: -6.0, high: 1.0}
  start_gains: null         # {kp, ki, kd} to start the search from; null: fesrl.control.tuning.START_GAINS
