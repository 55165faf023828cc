# PID baseline, gains tuned by CMA-ES (`fesrl tune controller=pid scenario=<name>`).
# vertical/horizontal: PID on angle error (deg); horizontal splits the signed output, + biceps, - triceps.
# cycling: PID on cadence error (RPM) times the crank-angle muscle-selection pattern (de Sousa et al. 2016).
name: pid
kind: pid                   # how it is built, checked and prepared (fesrl.runner.controllers.KINDS)
gains: null                 # a pid_gains.yaml written by `fesrl tune`; null: the shipped default_gains below
derivative_filter_s: null   # low-pass (s) on the measurement the derivative acts on; null: scenario default (arm 0, cycling 0.1)
# Shipped gains: CMA-ES tuned on person=nominal with fatigue on, each by `fesrl run controller=pid scenario=<name> seed=0`
# (the default tuning budget below, from fesrl.control.tuning.START_GAINS), rounded to 4 digits; the README gives their
# test RMSEs. The one copy: fesrl.control.pid.shipped_gains reads these for the Python API.
default_gains:
  vertical: {kp: 0.009934, ki: 0.03845, kd: 0.001732}
  horizontal: {kp: 0.006384, ki: 0.0596, kd: 0.002009}
  cycling: {kp: 0.002992, ki: 0.04025, kd: 8.609e-06}
tune:
  evaluations: 150          # CMA-ES candidate evaluations (profile=paper: 300)
  episodes_per_evaluation: 4
  episode_s: 90.0
  sigma0: 1.0               # initial step in log10-gain space
  workers: 2                # parallel evaluation processes
  tv_weight: 0.0            # stimulation-change penalty on the fitness, in SAC's reward terms (fesrl.control.tuning);
                            # the PID's RMSE-vs-TV front sweeps it like scenario.env.stimulation_change_weight
  log10_gain_bounds: {low: -6.0, high: 1.0}
  start_gains: null         # {kp, ki, kd} to start the search from; null: fesrl.control.tuning.START_GAINS
