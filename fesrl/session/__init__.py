"""The operator's session of ``scenario=real`` (docs/safety.md, "The operator's session").

``console``: the operator's keys (a terminal, or a scripted operator over a pipe) and the go-ahead before every
stimulating stage. ``thresholds``: the motor-threshold and tolerance ramp per channel. ``stages``: the session's
plant, asking the go-ahead, resting and showing the stimulation budget before each stage. ``imu_check``: the BNO055s'
calibration status. ``subject``: the subject record (an id, no personal data) in ``session.json``, the MCAPs and
``metrics.json``.
"""
