# SAC with a GRU state representation and hindsight relabelling (Wannawas et al.).
name: sac_gru
kind: sac                   # how it is built, checked and prepared (fesrl.runner.controllers.KINDS)
checkpoint: null            # eval: a checkpoint written by `fesrl train` (checkpoints/latest.pt)
train:
  episodes: 40              # training episodes (quick profile: `fesrl run` in ~6 min; profile=paper: 200)
  checkpoint_every: 5       # episodes between checkpoints (always one at the end)
  person: null              # population: each training episode on a freshly drawn person of person=population's
                            # ranges (scenario=real: around the identified strength and threshold); null: `person`
agent:                      # fesrl.control.sac_gru_config.SACGRUConfig
  hidden_sizes: [256, 256]
  lr: 3.0e-4
  alpha_lr: 3.0e-4
  initial_alpha: 0.1
  gamma: 0.99
  tau: 0.005
  batch_size: 256
  updates_per_episode: 300
  buffer_capacity_steps: 200000
  gru_hidden: 20
  gru_epochs: 5
  gru_lr: 1.0e-3
  gru_bptt_steps: 50
  gru_batch_episodes: 16
  use_gru: true
  # These default to the scenario's `agent:` block (cycling sets them), else to the paper's agent.
  her: ${oc.select:scenario.agent.her,true}  # hindsight copies (target := value reached); false: ablation
  target_entropy_per_channel: ${oc.select:scenario.agent.target_entropy_per_channel,-1.0}  # nats per channel
  observation_input: ${oc.select:scenario.agent.observation_input,false}  # policy/critics also see s[t]
  error_input: ${oc.select:scenario.agent.error_input,false}  # ... and tanh((target - measured) / 8)
  gru_episodes_per_epoch: ${oc.select:scenario.agent.gru_episodes_per_epoch,null}  # null: every stored episode
  action_pattern: ${oc.select:scenario.agent.action_pattern,null}  # cycling_selection: the PID's muscle windows
  action_pattern_lookahead_s: 0.025  # the pattern is read this far ahead along the crank (s)
  warmup_episodes: 2
