# @package _global_
# Populations (paper Algorithm 1 with a population): gcg on 3 landmarks, beta 2, populations of 2, 4
# and 8 members (a pair drawn per episode of every world), 3 seeds. Beside it, centralized and independent at
# P = 4: python -m torchrl_decimsap.train -m experiment=population coordinator=centralized,independent population=4 \
#   hydra.sweep.dir=multirun/population_baselines
# Run: python -m torchrl_decimsap.train -m experiment=population
defaults:
  - override /env: landmarks3
  - override /coordinator: gcg
  - override /hydra/launcher: local

total_frames: 30000000  # a member of 8 plays a quarter of the episodes a member of 2 plays
logger:
  group: population

hydra:
  sweep:
    dir: multirun/population  # stable: the same command with resume=true continues the sweep
    subdir: ${hydra.job.num}_${coordinator.strategy}_p${population}_s${seed}
  sweeper:
    params:  # the first key varies slowest: seed-major, so a cut-off sweep holds whole seeds of every size
      seed: 0,1,2
      population: 2,4,8
