# @package _global_
# The paper's full settings: long tuning/training budgets (hours on 2 cores): pairings/controller_profile/*_paper.yaml.
profile_name: paper
