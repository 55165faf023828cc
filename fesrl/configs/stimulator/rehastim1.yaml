# HASOMED RehaStim 1 over ScienceMode 1 (115200 8N2, RTS/CTS). It has NO device watchdog: fesrl sends the stop on
# every exit path (normal end, exception, Ctrl-C, SIGTERM). Calibrate current_min_ma/current_max_ma on the person.
# The settings shared with the RehaStim 2 are in _rehastim_base.yaml; current_max_ma: device max 126 mA, 2 mA steps.
defaults:
  - _rehastim_base
  - _self_
name: rehastim1
