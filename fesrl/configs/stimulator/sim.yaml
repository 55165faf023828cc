# Simulated stimulation: the safety gate's limits apply exactly as on hardware: stimulator.max_intensity (normalised
# ceiling per channel, in (0, 1], default 1), stimulator.max_slew_per_s (largest change per s, default null: none)
# and stimulator.off_below (an intensity under it is off, default 0.02),
# fesrl.config_schema.StimulatorConfig.
defaults:
  - /schema/stimulator@_here_: sim
  - _self_
name: sim
