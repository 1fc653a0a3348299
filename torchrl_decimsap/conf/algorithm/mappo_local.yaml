# Algorithm: MAPPO variant, critic on the agent's own observation plus all goals, not its own action (dataclass defaults otherwise).
defaults:
  - base_algorithm
  - _self_

name: mappo_local
