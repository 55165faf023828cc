# @package hydra.launcher
# SLURM sweeps: `fesrl run -m scenario=vertical,horizontal,cycling seed=0,1,2,3,4 hydra/launcher=submitit_slurm
# hydra.launcher.partition=<yours>` (plugin hydra-submitit-launcher, extra `sweep`). One array task per job, each a
# single process on cpus_per_task cores; set the sweep directory on a file system the nodes share.
# Self-contained (`_target_` and every field of the plugin's SlurmQueueConf), so it works with or without Hydra
# validating it against the plugin's schema of the same name.
# The fields a user sets: partition, timeout_min, mem_gb, cpus_per_task (and setup, account where needed).
# A cancelled or preempted job (scancel: SIGTERM, then SIGKILL after the cluster's KillWait) keeps its last
# checkpoint; `fesrl train resume=<job dir>` (also with -m and this launcher) continues it. Tested against a real
# one-node SLURM: tests/system/test_slurm.py, docs/reference/slurm.md.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's pickles and job logs (fesrl report skips it)
partition: null         # sbatch --partition; null: the cluster's default partition
timeout_min: 120        # wall time per job, min: fesrl run takes 5-10 min on a free core (profile=paper: ~1 h)
cpus_per_task: 2        # sbatch --cpus-per-task: the PID tuning runs 2 CMA-ES evaluation workers
mem_gb: 4               # memory per job, GB (a run peaks well under 2 GB)
gpus_per_node: null     # fesrl trains on the CPU
tasks_per_node: 1
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null           # sbatch --account, where the cluster bills by project
signal_delay_s: 120
max_num_timeout: 0      # no resubmission on timeout (resume=<run dir> continues a SAC run by hand)
additional_parameters: {}   # other sbatch options, e.g. {mail-user: me@lab.org, mail-type: END}
array_parallelism: 256  # array tasks at once
setup: null             # shell lines before srun, e.g. ["source ~/venvs/fesrl/bin/activate"]
