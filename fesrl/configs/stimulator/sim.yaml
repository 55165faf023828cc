# Simulated stimulation: the safety gate's limits apply exactly as on hardware.
name: sim
max_intensity: 1.0           # normalised ceiling per channel, in (0, 1]
max_slew_per_s: null         # largest intensity change per s, or null
