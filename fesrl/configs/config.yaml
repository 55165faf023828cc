# fesrl experiment config. Groups hold only what differs; `fesrl <command> --help` lists them.
defaults:
  - scenario: vertical
  - controller: sac_gru
  - stimulator: sim
  - person: nominal
  - task: default
  - profile: quick
  - _self_

seed: 0            # one seed fixes everything: trajectories, initial states, CMA-ES, networks
progress: true     # tqdm bars (off automatically when not a TTY)
resume: null       # train: a previous run directory to continue from

hydra:
  run:
    dir: outputs/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}_${scenario.name}_${controller.name}
  sweep:
    dir: outputs/multirun/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${scenario.name}_${controller.name}_seed${seed}
  job:
    chdir: false
command: run     # set by the `fesrl <command>` entry point
