# Goal sampler: learning progress (|LP| over windows of 500 episodes, eps 0.4 uniform; the authors' values).
defaults:
  - base_sampler
  - _self_

name: learning_progress
eps: 0.4
window: 500
