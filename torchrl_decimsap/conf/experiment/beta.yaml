# @package _global_
# The reward scale of individual goals (paper appendix "effect of beta", on its 3-landmark layout): gcg with
# beta 1, 2, 4, 8, 3 seeds, 18 M env steps. Run: python -m torchrl_decimsap.train -m experiment=beta
defaults:
  - override /env: landmarks3
  - override /coordinator: gcg
  - override /hydra/launcher: local

total_frames: 18000000
logger:
  group: beta

hydra:
  sweep:
    dir: multirun/beta  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      beta: 1,2,4,8
