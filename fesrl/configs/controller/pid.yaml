# PID baseline, gains tuned by CMA-ES (`fesrl tune controller=pid scenario=<name>`).
# vertical/horizontal: PID on angle error (deg); horizontal splits the signed output, + biceps, - triceps.
# cycling: PID on cadence error (RPM) times the crank-angle muscle-selection pattern (de Sousa et al. 2016).
# The shipped gains and derivative filter of each scenario: pairings/controller_scenario/pid_<scenario>.yaml.
defaults:
  - /schema/controller@_here_: pid
  - _self_
name: pid
gains: null                 # a pid_gains.yaml written by `fesrl tune`; null: the scenario's shipped_gains
derivative_filter_s: 0.0    # low-pass (s) on the measurement the derivative acts on (cycling's pairing: 0.1)
target_lead_s: 0.0          # track the target this far ahead (s): one of scenario.env.target_preview_s; 0: the target now
tune:
  evaluations: 150          # CMA-ES candidate evaluations (profile=paper: 300)
  episodes_per_evaluation: 4
  episode_s: 90.0
  sigma0: 1.0               # initial step in log10-gain space
  workers: 2                # parallel evaluation processes
  tv_weight: 0.0            # stimulation-change penalty on the fitness, in SAC's reward terms (fesrl.control.pid_tuning);
                            # the PID's RMSE-vs-TV front sweeps it like scenario.env.stimulation_change_weight
  log10_gain_bounds: {low: -6.0, high: 1.0}
  start_gains: null         # {kp, ki, kd} to start the search from; null: fesrl.control.pid_tuning.START_GAINS
