# @package _global_
# The paper's agent and reward as printed (Wannawas et al.), on the quick profile's budgets, to set beside the
# defaults (README "Paper claims"): no stimulation-change cost here; the agent, and the cycling PID with de Sousa et
# al.'s (2016) published gains, in pairings/controller_profile/*_paper_exact.yaml and
# pairings/controller_profile_scenario/pid_paper_exact_cycling.yaml.
profile_name: paper_exact
scenario:
  env:
    stimulation_change_weight: 0.0
