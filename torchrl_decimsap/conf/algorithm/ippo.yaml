# Algorithm: independent PPO, critic on the agent's own observation (dataclass defaults otherwise).
defaults:
  - base_algorithm
  - _self_

name: ippo
