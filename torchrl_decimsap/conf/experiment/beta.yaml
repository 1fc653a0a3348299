# @package _global_
# The reward scale of individual goals (paper appendix "effect of beta"): gcg with beta 1, 2, 4, 8.
# Run: python -m torchrl_decimsap.train -m experiment=beta
defaults:
  - override /env: landmarks6
  - override /coordinator: gcg
  - override /hydra/launcher: local

total_frames: 40000000
logger:
  group: beta

hydra:
  sweep:
    dir: multirun/beta  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      beta: 1,2,4,8
      seed: 0,1,2
