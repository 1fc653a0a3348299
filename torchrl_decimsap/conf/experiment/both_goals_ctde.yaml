# @package _global_
# Both goals observed, and CTDE critics (paper section 5.2, appendices "both goals" and "CTDE"):
# {independent, both_goals} x {ippo, mappo, mappo_local}, 3 landmarks, 3 seeds, 15 M env steps.
# Run: python -m torchrl_decimsap.train -m experiment=both_goals_ctde
defaults:
  - override /env: landmarks3
  - override /hydra/launcher: local

total_frames: 15000000
logger:
  group: both_goals_ctde

hydra:
  sweep:
    dir: multirun/both_goals_ctde  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,both_goals
      algorithm: ippo,mappo,mappo_local
