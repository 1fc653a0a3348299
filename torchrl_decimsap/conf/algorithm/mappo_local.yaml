# Algorithm: MAPPO variant, critic on the agent's own observation and action plus all goals (dataclass defaults otherwise).
defaults:
  - base_algorithm
  - _self_

name: mappo_local
