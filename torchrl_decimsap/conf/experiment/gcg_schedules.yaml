# @package _global_
# gcg's matrix-update schedules (SPEC 4): per batch with decay (the paper's rule), per batch keeping unvisited
# cells, and the split schedule of the authors' code (with and without keeping), on 3 landmarks at beta 2 and 4,
# 3 seeds each. Run: python -m torchrl_decimsap.train -m experiment=gcg_schedules
defaults:
  - override /env: landmarks3
  - override /coordinator: gcg
  - override /hydra/launcher: local

total_frames: 3000000
eval_every: 10
logger:
  group: gcg_schedules

hydra:
  sweep:
    dir: multirun/gcg_schedules  # stable: the same command with resume=true continues the sweep
  sweeper:
    params:
      coordinator.schedule: batch,split
      coordinator.keep_unvisited: false,true
      beta: 2,4
      seed: 0,1,2
