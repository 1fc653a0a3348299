# @package _global_
# Recurrent policies (paper appendix "recurrent policies"): GRU actor and critic, 3 landmarks.
# Run: python -m torchrl_decimsap.train -m experiment=recurrent
defaults:
  - override /env: landmarks3
  - override /model: gru
  - override /hydra/launcher: local

total_frames: 15000000
logger:
  group: recurrent

hydra:
  sweep:
    dir: multirun/recurrent  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,centralized,gcg
      seed: 0,1,2
