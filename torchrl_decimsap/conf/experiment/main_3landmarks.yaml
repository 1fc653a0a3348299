# @package _global_
# Main comparison on 3 landmarks (paper appendix "effect of environmental complexity"): independent, 50 %-aligned,
# centralized and gcg, beta 2, 3 seeds each, to the authors' 18 M env steps.
# Run: python -m torchrl_decimsap.train -m experiment=main_3landmarks
defaults:
  - override /env: landmarks3
  - override /hydra/launcher: local

beta: 2.0
total_frames: 18000000
logger:
  group: main_3landmarks

hydra:
  sweep:
    dir: multirun/main_3landmarks  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,aligned,centralized,gcg
