# @package _global_
# Experiment preset: a placeholder that changes nothing; it shows the shape of a preset.
# Use: `python -m torchrl_decimsap.train experiment=default`. A preset reproducing a paper figure would
# pick group choices with `override` and set root or group keys, e.g.:
#
#   defaults:
#     - override /env: landmarks6
#     - override /coordinator: gcg
#     - override /algorithm: ippo_paper
#   beta: 4.0
#   total_frames: 20000000
#   logger:
#     group: fig3_gcg
defaults:
  - _self_
