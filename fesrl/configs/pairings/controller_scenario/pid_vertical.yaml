# Shipped gains: CMA-ES tuned on person=nominal with fatigue on by `fesrl run controller=pid scenario=vertical seed=0`
# (the default tuning budget, from fesrl.control.pid_tuning.START_GAINS; re-tuned for the plant's 20 ms activation
# spans), rounded to 4 digits; the README gives their test RMSEs. fesrl.control.pid.shipped_gains reads this file for
# the Python API.
shipped_gains: {kp: 0.0078, ki: 0.045, kd: 0.0018}
