# Coordinator: independent (0 % aligned: every agent draws its goal from its own sampler; SPEC.md section 4).
defaults:
  - base_independent
  - _self_

strategy: independent
