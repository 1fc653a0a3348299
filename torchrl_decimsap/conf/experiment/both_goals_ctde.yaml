# @package _global_
# Is it the noisy reward or the wasted episodes? (paper section 5.2, appendices "both goals" and "CTDE"):
# independent goals with both goals observed, and with CTDE critics, against plain independent learners.
# Run: python -m torchrl_decimsap.train -m experiment=both_goals_ctde
defaults:
  - override /env: landmarks6
  - override /hydra/launcher: local

total_frames: 40000000
logger:
  group: both_goals_ctde

hydra:
  sweep:
    dir: multirun/both_goals_ctde  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,both_goals
      algorithm: ippo,mappo,mappo_local
      seed: 0,1,2
