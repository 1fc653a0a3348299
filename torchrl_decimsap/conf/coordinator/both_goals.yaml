# Coordinator: both_goals (independent draws; every agent also observes the other agents' goals; SPEC.md section 4).
defaults:
  - base_both_goals
  - _self_

strategy: both_goals
