# Evaluation trajectories: task.trajectory=null (the default) runs the scenario's test trajectories; or a CSV file
# with columns time_s,target (fesrl.config_schema.TaskConfig).
defaults:
  - /schema/task@_here_: base
  - _self_
