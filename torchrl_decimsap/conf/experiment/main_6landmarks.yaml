# @package _global_
# Main comparison (paper section 5.2-5.3, fig. 3; SPEC 8): 6 landmarks, beta 2, independent, 50 %-aligned,
# centralized and gcg, 3 seeds each. Run: python -m torchrl_decimsap.train -m experiment=main_6landmarks
defaults:
  - override /env: landmarks6
  - override /hydra/launcher: local

beta: 2.0
total_frames: 40000000
logger:
  group: main_6landmarks

hydra:
  sweep:
    dir: multirun/main_6landmarks  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator: independent,aligned,centralized,gcg
      seed: 0,1,2
