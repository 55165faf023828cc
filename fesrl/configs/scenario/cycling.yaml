# FES cycling: 18-muscle legs on a crank with a trainer load; 6 channels (rect_fem, glut_max, hamstrings; right, left).
# scenario.env's other settings and their defaults: fesrl.config_schema.EnvConfig; the SAC settings cycling needs:
# pairings/controller_scenario/sac_gru_cycling.yaml.
defaults:
  - /schema/scenario@_here_: cycling
  - _self_
name: cycling
env:
  control_period_s: 0.05     # 20 Hz: 15 deg of crank per step at 50 RPM
  crank_load_nm_s_rad: 0.5   # viscous trainer load (about 2 N m at 40 RPM): the paper's crank is frictionless, but
                             # unloaded the cadence runs away, so intensity could not set it (docs/notes.md)
test_trajectories: [cadence_steps]
