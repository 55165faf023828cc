# Shipped gains: CMA-ES tuned on person=nominal with fatigue on by `fesrl run controller=pid scenario=cycling seed=0`
# (the default tuning budget, from fesrl.control.pid_tuning.START_GAINS), rounded to 4 digits; the README gives their test
# RMSEs. fesrl.control.pid.shipped_gains reads this file for the Python API.
shipped_gains: {kp: 0.002992, ki: 0.04025, kd: 8.609e-06}
# The cadence ripples within each crank turn (the legs push in turn): 0.1 s keeps an unfiltered derivative from
# amplifying the 20 Hz sample-to-sample jitter (the tuned Kd is ~0). The arm has none: the filter's lag costs phase
# margin that the 10 Hz loop lacks (docs/notes.md, "PID"); on hardware with a noisy angle, set one and re-tune.
derivative_filter_s: 0.1
