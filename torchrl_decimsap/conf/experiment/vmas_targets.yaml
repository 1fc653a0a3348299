# @package _global_
# A study beyond the paper (issue 34): do autotelic agents align their goals in a second world, and does the
# Goal-coordination game get them there? The paper's goals on 3 fixed targets of a VMAS scenario
# (conf/env/vmas_targets.yaml): independent, centralized and gcg, beta 2, 3 seeds each, 8 M env steps per run.
# Run: python -m torchrl_decimsap.train -m experiment=vmas_targets   (needs the worlds extra: vmas)
defaults:
  - override /env: vmas_targets
  - override /hydra/launcher: local

beta: 2.0
total_frames: 8000000
eval_every: 10
logger:
  group: vmas_targets

hydra:
  sweep:
    dir: multirun/vmas_targets  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:  # seed-major, so a cut-off sweep holds whole seeds of every method
      seed: 0,1,2
      coordinator: independent,centralized,gcg
