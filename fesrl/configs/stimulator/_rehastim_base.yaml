# Settings both HASOMED RehaStim devices share (rehastim1.yaml and rehastim2.yaml include this file first and set
# their name and device limits). Not a stimulator by itself: choose stimulator=rehastim1 or rehastim2.
defaults:
  - /schema/stimulator@_here_: rehastim
  - _self_
name: ???                    # set by rehastim1.yaml / rehastim2.yaml
port: /dev/ttyUSB0           # a device, a pty (see `fesrl emulate`), or socket://host:port
channels: [1]                # device channel (1-8) of each scenario channel, ascending
current_min_ma: [10.0]       # motor threshold per channel (mA): the current of the smallest non-zero intensity
current_max_ma: [40.0]       # current at intensity 1 per channel (mA); never exceeded (device maximum: rehastim1/2.yaml)
pulse_width_us: [300]        # per channel (us), 20-500
frequency_hz: 50.0           # stimulation frequency (Hz), on the device's 0.5 ms grid
ack_timeout_s: 0.1           # each command's acknowledgement must arrive within this (s; a RehaStim answers in a few
                             # ms); ack_timeout_s x (1 + 3 stop attempts) must be at most deadman_s (docs/safety.md)
max_intensity: 1.0           # safety gate: normalised ceiling per channel, in (0, 1]
max_slew_per_s: 2.0          # safety gate: largest intensity change per s (null: none)
max_slew_ma_per_s: null      # safety gate: largest current change per s per channel (mA/s; null: none); the tighter
                             # of the two holds (2.0/s over the default 10-40 mA range is 60 mA/s)
off_below: 0.02              # an intensity under this is off, 0 mA (docs/safety.md "Limits")
modulation: charge           # current | pulse_width (at current_max_ma) | charge (both): the finest steps, and the
                             # best-measured on both devices (docs/device_model.md)
max_session_s: 1800.0        # stimulation time (s with any channel above 0 mA) after which stimulation ends
deadman_s: 0.45              # stop stimulation when the control loop sent no update for this long (s), at most 1
max_charge_per_phase_uc: 30.0  # per-channel ceiling on current_max_ma x pulse_width_us / 1000 (uC; docs/safety.md)
allow_high_charge: false     # true: explicit override to set max_charge_per_phase_uc above 30 uC
emulator:                    # `fesrl emulate`: the emulated person behind this device (fesrl.emulator.command.PersonConfig)
  person: nominal            # a person preset (nominal, population): its arm, recruitment curves and sensing (IMU
                             # noise and drift, delay, efficacy drift; fesrl/emulator/person.py), as in a simulated
                             # session; the delivered pulses (mA, us) act on its own reference channel
                             # (person.stimulus: 10-40 mA at 300 us), not on current_min_ma..current_max_ma above
  person_seed: 1000          # person=population: person.seed of `person=population person.seed=K` (the same person)
  channel: 1                 # device channel on the biceps
  duration_s: null           # serve this long (s), or until SIGINT/SIGTERM
