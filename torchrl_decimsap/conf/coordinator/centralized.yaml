# Coordinator: centralized (100 % aligned: one goal per episode, from a random agent's sampler, given to all; SPEC.md section 4).
defaults:
  - base_centralized
  - _self_

strategy: centralized
