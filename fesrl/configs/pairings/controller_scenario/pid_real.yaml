# A person's PID is tuned on, and ships with, the vertical arm model's settings.
defaults:
  - pid_vertical
target_lead_s: 0.3           # the error against the target 0.3 s ahead (one of scenario=real's previews),
                             # tuned by CMA-ES with it (docs/sim_to_real.md "The target preview")
