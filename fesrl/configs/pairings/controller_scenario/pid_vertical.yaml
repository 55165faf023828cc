# Shipped gains: CMA-ES tuned on person=nominal with fatigue on by `fesrl run controller=pid scenario=vertical seed=0`
# (the default tuning budget, from fesrl.control.pid_tuning.START_GAINS), rounded to 4 digits; the README gives their test
# RMSEs. fesrl.control.pid.shipped_gains reads this file for the Python API.
shipped_gains: {kp: 0.009934, ki: 0.03845, kd: 0.001732}
