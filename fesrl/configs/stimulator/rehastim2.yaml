# HASOMED RehaStim 2 over ScienceMode 2 (460800 8E1). Its watchdog stops stimulation 1200 ms after the last valid
# packet; fesrl keeps it alive while stimulating and also stops on every exit path. Calibrate the currents.
# The settings shared with the RehaStim 1 are in _rehastim_base.yaml; current_max_ma: device max 130 mA, 1 mA steps.
defaults:
  - _rehastim_base
  - _self_
name: rehastim2
