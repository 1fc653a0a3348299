# @package _global_
# Main comparison (paper section 5.2-5.3, fig. 3; SPEC 8): 6 landmarks, beta 2, independent, 50 %-aligned,
# centralized and gcg, 5 seeds each, to the paper's 42.6 M env steps (2,601 batches of 16,384).
# Run: python -m torchrl_decimsap.train -m experiment=main_6landmarks
# The gcg row at beta 8 (the authors' config file for these runs): add
#   coordinator=gcg beta=8 hydra.sweep.dir=multirun/main_6landmarks_b8
defaults:
  - override /env: landmarks6
  - override /hydra/launcher: local

beta: 2.0
total_frames: 42600000
logger:
  group: main_6landmarks

hydra:
  sweep:
    dir: multirun/main_6landmarks  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2,3,4
      coordinator: independent,aligned,centralized,gcg
