# @package _global_
# Learning-progress goal sampling instead of uniform (paper appendix "learning progress"; eps 0.4, w 500).
# Run: python -m torchrl_decimsap.train -m experiment=learning_progress
defaults:
  - override /env: landmarks6
  - override /sampler: learning_progress
  - override /hydra/launcher: local

total_frames: 40000000
logger:
  group: learning_progress

hydra:
  sweep:
    dir: multirun/learning_progress  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,centralized,gcg
      seed: 0,1,2
