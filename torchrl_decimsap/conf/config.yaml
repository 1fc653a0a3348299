# Root of the Hydra app `python -m torchrl_decimsap.train`.
# base_config is the TrainConfig schema (torchrl_decimsap/hydra_config.py): a key it lacks fails at composition.
# Examples: `coordinator=gcg beta=4`, `env=landmarks6 algorithm=mappo_paper seed=3`, `-m seed=0,1,2`.
defaults:
  - base_config
  - env: landmarks3
  - coordinator: gcg
  - model: mlp
  - sampler: uniform
  - logger: csv
  - algorithm: ippo  # after model and env: the *_paper presets also set model.hidden and env.num_envs
  - _self_  # before the experiment: a preset's values (its hydra.sweep.dir and subdir too) override the root's
  - optional experiment: null

beta: 2.0
seed: 0

hydra:
  callbacks:
    prepare_runs:  # validates every value and picks a resumed run's directory before any directory is made
      _target_: torchrl_decimsap.hydra_callbacks.PrepareRuns
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${coordinator.strategy}_${env.layout}_b${beta}_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${coordinator.strategy}_s${seed}
  job:
    chdir: false
