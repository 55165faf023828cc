# A population of simulated persons: `person=population person.seed=K` draws person K from the ranges below
# (fesrl.plants.population), on top of the nominal person's values. Where each range comes from: docs/population.md.
# The 10 held-out persons of every population evaluation: seeds 1000-1009 (fesrl.plants.population.HELD_OUT_SEEDS).
defaults:
  - nominal
  - _self_
name: population
seed: 1000
population:                                   # dotted path in the person: {low, high, log: draw in log space}
  arm.reachable_fraction: {low: 0.22, high: 0.6, log: true}        # strength: 0.73x-2x the nominal 0.3 (docs)
  legs.reachable_fraction: {low: 0.5, high: 1.0, log: true}
  arm.recruitment.threshold: {low: 0.0, high: 0.2}                 # motor threshold above the calibrated minimum
  arm.recruitment.saturation: {low: 0.75, high: 1.0}               # full recruitment below the calibrated maximum
  legs.recruitment.threshold: {low: 0.05, high: 0.2}
  fatigue.riener.t_fat_s: {low: 35.0, high: 140.0, log: true}      # fatigue 0.5x-2x as fast as nominal (70 s)
  fatigue.riener.t_rec_s: {low: 58.5, high: 234.0, log: true}      # recovery 0.5x-2x (nominal 117 s)
  fatigue.three_compartment.rate_scale: {low: 0.25, high: 1.0, log: true}  # 3CC-r rates 0.5x-2x (nominal 0.5)
  arm.flexor_passive_scale: {low: 0.1, high: 0.225, log: true}     # passive stiffness 0.67x-1.5x
  arm.extensor_passive_scale: {low: 1.0, high: 2.25, log: true}
  arm.forearm_mass_kg: {low: 1.2, high: 2.0}                       # forearm + hand of a 55-90 kg adult
  activation_time_constant_s: {low: 0.15, high: 0.4}               # T_a around the nominal 0.26 s
  sensing.angle_noise_deg: {low: 0.5, high: 2.0}                   # IMU angle noise, RMS
  sensing.bias_drift_deg_per_sqrt_s: {low: 0.0, high: 0.06}        # up to ~1.5 deg of drift in 10 min
  sensing.delay_s: {low: 0.0, high: 0.04}                          # 0-2 ticks of the 50 Hz hardware loop (s)
  sensing.gain_drift_per_min: {low: -0.02, high: 0.02}             # up to +-12% by the end of a 6-min test
  stimulus.chronaxie_us: {low: 333.0, high: 585.0}                # 459 +/- 126 us (Mogyoros et al. 1996)
