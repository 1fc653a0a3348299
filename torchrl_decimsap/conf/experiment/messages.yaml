# @package _global_
# Message size (paper appendix "effect of message size", 6 landmarks): gcg with M = 21 (as many messages as
# goals), 30 and 40, beta 2, 3 seeds, 42.6 M env steps. Run: python -m torchrl_decimsap.train -m experiment=messages
defaults:
  - override /env: landmarks6
  - override /coordinator: gcg
  - override /hydra/launcher: local

beta: 2.0
total_frames: 42600000
logger:
  group: messages

hydra:
  sweep:
    dir: multirun/messages  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator.messages: 21,30,40
