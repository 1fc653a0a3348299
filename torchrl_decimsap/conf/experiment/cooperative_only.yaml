# @package _global_
# Cooperative goals only (paper appendix "only cooperative goals"; SPEC 8: gcg alignment about 1.0 by 35 M env
# steps): the 15 cooperative goals of 6 landmarks, independent, centralized and gcg, 3 seeds, 35 M env steps.
# Run: python -m torchrl_decimsap.train -m experiment=cooperative_only
defaults:
  - override /env: landmarks6
  - override /hydra/launcher: local

env:
  goal_set: cooperative
total_frames: 35000000
logger:
  group: cooperative_only

hydra:
  sweep:
    dir: multirun/cooperative_only  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,centralized,gcg
