# The calibrated simulated person (fesrl.plants.person.Person documents each field). The calibration targets, the
# literature behind them and how each value below was chosen: docs/simulated_person.md; `python scripts/physiology_card.py`
# measures them. Override any value on the command line, e.g. person.fatigue.model=3cc or person.arm.reachable_fraction=0.25.
name: nominal
activation_time_constant_s: 0.26  # T_a of FES activation (cocofest veltink1992)
fatigue:
  model: riener             # riener | 3cc | none
  drive: pool               # the recruited pool's activation drives fatigue (not the whole muscle's)
  riener:                   # Riener & Veltink fitness model; time constants in s
    mu_min: 0.2             # Riener et al. 1996
    t_fat_s: 70.0           # Riener's 30 s halves the force at intensity 0.8 in 43 s, faster than FES studies' 1-3 min
    t_rec_s: 117.0          # Riener's recovery/fatigue ratio (50 s / 30 s) kept
  three_compartment:        # 3CC-r rates per s (Xia & Frey-Law 2008; rest recovery r: Looft et al. 2018)
    rate_scale: 0.5         # on F and R: the published elbow rates halve the force at 0.8 in 49 s
    elbow_flexors: {fatigue_rate: 0.01703, recovery_rate: 0.00494, rest_recovery_factor: 4.68}
    elbow_extensors: {fatigue_rate: 0.01559, recovery_rate: 0.00125, rest_recovery_factor: 25.52}
    knee_extensors: {fatigue_rate: 0.00825, recovery_rate: 0.00076, rest_recovery_factor: 14.85}
    generic: {fatigue_rate: 0.00970, recovery_rate: 0.00091, rest_recovery_factor: 15.0}
arm:                        # myoelbow_1dof6muscles (myo-sim), both arm scenarios
  recruitment: {threshold: 0.0, saturation: 1.0, shape: linear}  # intensity 0 = the motor threshold current
  reachable_fraction: 0.3   # of each biceps/triceps muscle's F0 that full surface FES recruits
  flexor_passive_scale: 0.15   # biceps group's passive force: the relaxed forearm hangs near full extension
  extensor_passive_scale: 1.5  # triceps group's: stiffens the flexed elbow, so angle rises gradually with intensity
  forearm_mass_kg: 1.534315 # forearm and hand (the model's own)
legs:                       # the 18-muscle cycling legs
  recruitment: {threshold: 0.1, saturation: 1.0, shape: linear}
  reachable_fraction: 1.0
sensing:                    # between the arm and the controller (fesrl.plants.sensing); all 0: none
  angle_noise_deg: 0.0      # RMS white noise on the IMU elbow angle (deg)
  bias_drift_deg_per_sqrt_s: 0.0  # random-walk bias of the angle (deg per sqrt(s))
  delay_s: 0.0              # time before a stimulation command acts (s)
  gain_drift_per_min: 0.0   # stimulation efficacy change per minute of an episode (fraction)
stimulus:                   # the channel the recruitment curves above are stated on (fesrl.physiology.strength_duration)
  current_min_ma: 10.0      # intensity 0 (mA, at pulse_width_us): the stimulator group's default range
  current_max_ma: 40.0      # intensity 1 (mA)
  pulse_width_us: 300.0     # us
  chronaxie_us: 460.0       # motor axons' strength-duration time constant, 459 +/- 126 us (Mogyoros et al. 1996)
