# @package _global_
# Learning-progress goal sampling instead of uniform (paper appendix "learning progress"; eps 0.4, w 500):
# independent, centralized and gcg, 3 landmarks, 3 seeds, 15 M env steps.
# Run: python -m torchrl_decimsap.train -m experiment=learning_progress
defaults:
  - override /env: landmarks3
  - override /sampler: learning_progress
  - override /hydra/launcher: local

total_frames: 15000000
logger:
  group: learning_progress

hydra:
  sweep:
    dir: multirun/learning_progress  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,centralized,gcg
