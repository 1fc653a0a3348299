# Algorithm: MAPPO, centralized critic on all observations, goals and the other agents' actions (dataclass defaults otherwise).
defaults:
  - base_algorithm
  - _self_

name: mappo
