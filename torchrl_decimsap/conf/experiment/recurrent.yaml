# @package _global_
# Recurrent policies (paper appendix "recurrent policies"): GRU actor and critic trained over sequences,
# independent, centralized and gcg, 3 landmarks, 3 seeds, 15 M env steps.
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
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,centralized,gcg
