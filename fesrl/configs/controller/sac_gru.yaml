# SAC with a GRU state representation and hindsight relabelling (Wannawas et al.).
# controller.agent.<name>: fesrl.control.sac_gru_config.SACGRUConfig's fields, with its defaults (the paper's agent);
# a scenario's own values: pairings/controller_scenario/sac_gru_<scenario>.yaml (cycling).
defaults:
  - /schema/controller@_here_: sac
  - _self_
name: sac_gru
checkpoint: null            # eval: a checkpoint written by `fesrl train` (checkpoints/latest.pt)
train:
  episodes: 40              # training episodes (quick profile: `fesrl run` in ~6 min; profile=paper: 200)
  checkpoint_every: 5       # episodes between checkpoints (always one at the end)
  person: null              # population: each training episode on a freshly drawn person of person=population's
                            # ranges (scenario=real: around the identified strength and threshold); null: `person`
