# A person's PID is tuned on, and ships with, the vertical arm model's settings.
defaults:
  - pid_vertical
