# Goal sampler: uniform over the goal set (the paper's default).
defaults:
  - base_sampler
  - _self_

name: uniform
