# Simulated stimulation: the safety gate's limits apply exactly as on hardware: stimulator.max_intensity (normalised
# ceiling per channel, in (0, 1], default 1) and stimulator.max_slew_per_s (largest change per s, default null: none),
# fesrl.config_schema.StimulatorConfig.
defaults:
  - /schema/stimulator@_here_: sim
  - _self_
name: sim
