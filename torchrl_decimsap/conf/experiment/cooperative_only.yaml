# @package _global_
# Cooperative goals only (paper appendix "cooperative goals only"): 6 landmarks, 15 goals; independent,
# centralized and gcg. Run: python -m torchrl_decimsap.train -m experiment=cooperative_only
defaults:
  - override /env: landmarks6
  - override /hydra/launcher: local

env:
  goal_set: cooperative
total_frames: 40000000
logger:
  group: cooperative_only

hydra:
  sweep:
    dir: multirun/cooperative_only  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,centralized,gcg
      seed: 0,1,2
