# @package _global_
# The main comparison on 3 landmarks (paper appendix "3-landmarks environment"): independent, 50 %-aligned,
# centralized and gcg, beta 2, 3 seeds. Run: python -m torchrl_decimsap.train -m experiment=main_3landmarks
defaults:
  - override /env: landmarks3
  - override /hydra/launcher: local

beta: 2.0
total_frames: 15000000
logger:
  group: main_3landmarks

hydra:
  sweep:
    dir: multirun/main_3landmarks  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,aligned,centralized,gcg
      seed: 0,1,2
