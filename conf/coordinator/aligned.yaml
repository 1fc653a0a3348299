# Coordinator: aligned (centralized with the probability p that gives 50 % measured alignment, else independent; SPEC.md section 4).
defaults:
  - base_coordinator
  - _self_

strategy: aligned
target_alignment: 0.5
