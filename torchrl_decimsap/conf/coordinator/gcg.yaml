# Coordinator: the Goal-coordination game (M messages, softmax temperature 1/30, learning rate alpha; SPEC.md section 4).
defaults:
  - base_coordinator
  - _self_

strategy: gcg
messages: 30
temperature: 0.03333333333333333  # 1/30
alpha: 0.1
keep_unvisited: false
schedule: minibatch  # the authors' per-PPO-minibatch update: it reproduces the paper (docs/RESULTS.md)
