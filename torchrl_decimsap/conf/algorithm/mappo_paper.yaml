# @package _global_
# Algorithm: mappo with the authors' PPO settings (60k frames per batch, 30 epochs, adaptive KL 0.2 -> 0.01).
# Global package because it also sets env.num_envs: frames_per_batch must be a multiple of it (60000 % 256 != 0).
defaults:
  - base_algorithm@algorithm  # the schema, placed at algorithm (this file is global)
  - _self_

algorithm:
  name: mappo
  frames_per_batch: 60000
  minibatch_size: 10000
  epochs: 30
  lr: 0.0003
  gamma: 0.99
  gae_lambda: 0.9
  clip_epsilon: 0.3
  entropy_coeff: 0.0
  kl_coeff: 0.2
  kl_target: 0.01

env:
  num_envs: 60

model:  # 2 hidden layers of 256 (SPEC 5)
  hidden: 256
  layers: 2

# PPO on 2 x 256 networks is arithmetic-bound and the worker idles 97 % of the time: 2 threads each run 1.7x
# faster end to end on 2 cores (docs/BENCHMARKS.md, 2026-12-13); the default configs keep 1
threads: 2
