# Simulated stimulation: the safety gate's limits apply exactly as on hardware: stimulator.max_intensity (normalised
# ceiling per channel, in (0, 1], default 1), stimulator.max_slew_per_s (largest change per s, default null: none)
# and stimulator.off_below (an intensity under it is off, default 0.02); then the device model turns the intensity
# into pulses (mA, us) as a device would (fesrl.config_schema.SimStimulatorConfig, docs/device_model.md).
defaults:
  - /schema/stimulator@_here_: sim
  - _self_
name: sim
device: null          # ideal | rehastim1 | rehastim2; null: ideal in the simulated scenarios, rehastim1 with scenario=real
modulation: charge    # current | pulse_width | charge: the hardware default (on the ideal device charge is current)
current_min_ma: null  # every channel's range (mA, mA, us); null: the person's reference channel (person.stimulus,
current_max_ma: null  # 10-40 mA at 300 us for the presets)
pulse_width_us: null
