# fesrl experiment config. The schema of every group (types, ranges, shared defaults): fesrl/config_schema.py.
# Groups hold only what differs; `fesrl <command> --help` lists them. The pairings hold what a controller needs for
# one scenario or profile (the PID's shipped gains, cycling's SAC settings, the paper's budgets): each file is named
# after the choices it applies to, and an absent file means no change.
defaults:
  - base_config
  - scenario: vertical
  - controller: sac_gru
  - stimulator: sim
  - person: nominal
  - task: default
  - profile: quick
  - optional pairings/controller_scenario@controller: ${controller}_${scenario}
  - optional pairings/controller_profile@controller: ${controller}_${profile}
  - optional pairings/controller_profile_scenario@controller: ${controller}_${profile}_${scenario}
  - _self_

hydra:
  run:
    dir: outputs/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}_${scenario.name}_${controller.name}
  sweep:
    dir: outputs/multirun/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${scenario.name}_${controller.name}_seed${seed}
  job:
    chdir: false
