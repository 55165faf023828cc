# Evaluation trajectories: null = the scenario's test trajectories; or a CSV file with columns time_s,target.
trajectory: null
