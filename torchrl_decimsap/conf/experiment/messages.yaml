# @package _global_
# Message-space size (paper appendix "effect of message size"): gcg with M = 21, 30, 40 on 6 landmarks.
# Run: python -m torchrl_decimsap.train -m experiment=messages
defaults:
  - override /env: landmarks6
  - override /coordinator: gcg
  - override /hydra/launcher: local

total_frames: 40000000
logger:
  group: messages

hydra:
  sweep:
    dir: multirun/messages  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator.messages: 21,30,40
      seed: 0,1,2
