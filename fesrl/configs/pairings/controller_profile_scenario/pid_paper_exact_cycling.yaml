# profile=paper_exact: the cycling PID with de Sousa et al.'s (2016) published gains (Kp = 1.0 /(rad/s),
# Ki = 0.45 /rad, Kd = 0: docs/reference/cycling.md), in RPM (1 RPM = 0.10472 rad/s).
shipped_gains: {kp: 0.10472, ki: 0.047124, kd: 0.0}
