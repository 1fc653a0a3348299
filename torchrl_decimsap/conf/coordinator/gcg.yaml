# Coordinator: the Goal-coordination game (M messages, softmax temperature 1/30, learning rate alpha; SPEC.md section 4).
defaults:
  - base_gcg
  - _self_

strategy: gcg
messages: 30
temperature: 0.03333333333333333  # 1/30
alpha: 0.1
keep_unvisited: false
schedule: split  # epochs x groups updates per batch over random groups of its finished episodes (SPEC 9): it reproduces the paper (docs/RESULTS.md)
groups: null     # null: the learner's minibatches per epoch (4 with the default PPO, 6 with *_paper)
epochs: null     # null: the learner's epochs (4 with the default PPO, 30 with *_paper)
initial_value: 0.0  # every cell's value at the start; beyond the paper: 1 with keep_unvisited=true is optimistic (a game that keeps exploring)
