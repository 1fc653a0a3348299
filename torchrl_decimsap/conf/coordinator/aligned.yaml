# Coordinator: aligned (centralized with probability p, else independent; SPEC.md section 4).
# Give coordinator.p (a probability) or coordinator.target_alignment (the measured alignment wanted);
# with neither, the paper's 50 %-aligned baseline (target_alignment 0.5, p = 0.538 with 3 landmarks).
defaults:
  - base_aligned
  - _self_

strategy: aligned
